"""Reading residual datasets back and splitting them (the one split that training and Table I share)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pyarrow.parquet as pq
import pytest

from ttrobot.errors import DataError
from ttrobot.estimation.dataset import load_residual_data, split_data
from ttrobot.rng import make_rng

from .synthetic import small_cfg, true_residual, write_synthetic


def test_targets_are_the_residual_of_the_prior(cfg, tmp_path):
    path = write_synthetic(cfg, tmp_path / "r.parquet", 40, seed=1, n_not_crossed=3)
    d = load_residual_data(path, cfg)
    assert d.rows == 40 and len(d.row_index) == 37
    assert d.excluded["not_crossed"] == 3
    for k in range(0, 37, 9):
        p0, v0 = d.X[k, 0:3], d.X[k, 3:6]
        # the file stores p_k + delta with delta known: reading back gives delta to rounding (1e-12 m, s)
        np.testing.assert_allclose(d.Y[k], true_residual(p0, v0), rtol=0, atol=1e-12)
    np.testing.assert_allclose(d.ps[:, 1] - d.pk[:, 1], d.Y[:, 0], rtol=0, atol=0)


def test_split_is_disjoint_sized_and_seeded(cfg):
    c = small_cfg(cfg)
    s1 = split_data(400, c, make_rng(5))
    s2 = split_data(400, c, make_rng(5))
    s3 = split_data(400, c, make_rng(6))
    all_idx = np.concatenate([s1.train, s1.val, s1.test])
    assert sorted(all_idx.tolist()) == list(range(400))
    assert len(s1.test) == c.estimation.test_throws
    assert len(s1.val) == round(c.estimation.val_fraction * (400 - c.estimation.test_throws))
    assert all(np.array_equal(a, b) for a, b in zip((s1.train, s1.val, s1.test), (s2.train, s2.val, s2.test)))
    assert not np.array_equal(s1.test, s3.test)


def test_split_refuses_too_few_rows(cfg):
    with pytest.raises(DataError, match="collect more throws"):
        split_data(cfg.estimation.test_throws + 5, cfg, make_rng(0))


def test_missing_damaged_foreign_files_are_refused(cfg, tmp_path):
    with pytest.raises(DataError, match="does not exist"):
        load_residual_data(tmp_path / "nope.parquet", cfg)
    bad = tmp_path / "bad.parquet"
    bad.write_bytes(b"PAR1 this is not parquet")
    with pytest.raises(DataError, match="not a readable Parquet"):
        load_residual_data(bad, cfg)
    good = write_synthetic(cfg, tmp_path / "r.parquet", 10, seed=0)
    other = dataclasses.replace(cfg, air=dataclasses.replace(cfg.air, c_air_n_s_m=0.002))
    with pytest.raises(DataError, match="another|collected under world config"):
        load_residual_data(good, other)
    table = pq.read_table(good)
    pq.write_table(table.replace_schema_metadata({"ttrobot.kind": "strike"}), tmp_path / "s.parquet")
    with pytest.raises(DataError, match="not a residual dataset"):
        load_residual_data(tmp_path / "s.parquet", cfg)
    pq.write_table(table.drop(["ts_s"]), tmp_path / "m.parquet")
    with pytest.raises(DataError, match="lacks columns"):
        load_residual_data(tmp_path / "m.parquet", cfg)
