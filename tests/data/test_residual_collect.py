"""`ttrobot collect residual`: Parquet with units and metadata, the same file with 1 or 2 workers."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pyarrow.parquet as pq
import pytest

from ttrobot.cli import main
from ttrobot.data.residual import collect, write_table
from ttrobot.estimation.dataset import COLUMNS, load_residual_data


@pytest.fixture(scope="module")
def small(cfg):
    # batches of 2 throws: 6 throws are 3 worlds, shared out differently by 1 and 2 workers
    return dataclasses.replace(cfg, estimation=dataclasses.replace(cfg.estimation, collect_batch_throws=2))


def test_one_and_two_workers_write_the_same_file(small, tmp_path):
    a, b = tmp_path / "w1.parquet", tmp_path / "w2.parquet"
    write_table(collect(small, 6, 11, workers=1, show_progress=False), a)
    write_table(collect(small, 6, 11, workers=2, show_progress=False), b)
    assert a.read_bytes() == b.read_bytes()
    other = tmp_path / "s12.parquet"
    write_table(collect(small, 6, 12, workers=1, show_progress=False), other)
    assert other.read_bytes() != a.read_bytes()  # the seed matters


def test_columns_units_labels_and_metadata(small, tmp_path):
    path = tmp_path / "r.parquet"
    write_table(collect(small, 6, 3, workers=1, show_progress=False), path)
    t = pq.read_table(path)
    assert t.column_names == list(COLUMNS)
    meta = {k.decode(): v.decode() for k, v in t.schema.metadata.items()}
    assert meta["ttrobot.seed"] == "3" and meta["ttrobot.world_hash"] == small.world_hash()
    assert json.loads(meta["ttrobot.config"])["estimation"]["collect_batch_throws"] == 2
    assert json.loads(meta["ttrobot.columns"]) == COLUMNS
    d = t.to_pydict()
    assert all(d["crossed"]) and set(d["end_reason"]) == {"crossed_plane"}
    dt = 1.0 / small.camera.rate_hz
    np.testing.assert_allclose(d["t0_s"], 0.0, atol=1e-12)  # the first sample is the launch (camera clock starts there)
    np.testing.assert_allclose(np.subtract(d["t1_s"], d["t0_s"]), dt, atol=1e-9)  # one 240 Hz frame; 1e-9 s: step rounding
    np.testing.assert_allclose(d["ps_x_m"], small.strike_window.plane_x_m, atol=1e-12)  # label on the plane
    # the first sample is the launch: it equals the launcher's ground truth (no camera noise by default)
    np.testing.assert_allclose(d["p0_x_m"], d["true_p0_x_m"], atol=1e-12)
    assert all(0.3 < t_ < 0.8 for t_ in d["ts_s"])  # crossing times of launcher throws: 0.43-0.65 s (measured)


def test_throws_that_miss_the_plane_are_kept_flagged_and_not_trained_on(cfg, tmp_path):
    # the launcher throws away from the robot: nothing reaches x = a
    away = dataclasses.replace(cfg.launcher, vx_m_s=(1.0, 1.5))
    c = dataclasses.replace(cfg, launcher=away, sim=dataclasses.replace(cfg.sim, max_episode_s=0.5))
    path = tmp_path / "away.parquet"
    write_table(collect(c, 3, 0, workers=1, show_progress=False), path)
    d = pq.read_table(path).to_pydict()
    assert d["crossed"] == [False] * 3
    assert all(np.isnan(d["ps_y_m"])) and all(np.isnan(d["ts_s"]))
    data = load_residual_data(path, c)
    assert len(data.row_index) == 0 and data.excluded["not_crossed"] == 3


def test_cli_collects_and_refuses_a_bad_path(tmp_path, capsys):
    out = tmp_path / "cli.parquet"
    assert main(["collect", "residual", "--throws", "2", "--seed", "0", "--out", str(out)]) == 0
    assert pq.read_table(out).num_rows == 2
    assert "throws/s" in capsys.readouterr().out
    assert main(["collect", "residual", "--throws", "2", "--out", str(tmp_path / "x.csv")]) == 2
