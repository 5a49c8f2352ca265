"""Table I: every model on the same split, the prior as a row, the paper's numbers beside ours, honest notes."""

from __future__ import annotations

import argparse

import numpy as np
import pytest

from tests.estimation.synthetic import small_cfg, write_synthetic
from ttrobot.errors import ModelError
from ttrobot.estimation.train import cli_train
from ttrobot.experiments.table1 import PAPER_TABLE_I, cli, run, to_csv, to_markdown
from ttrobot.rng import make_rng


@pytest.fixture(scope="module")
def setup(tmp_path_factory, cfg):
    c = small_cfg(cfg)
    path = write_synthetic(c, tmp_path_factory.mktemp("t1") / "r.parquet", 300, seed=4)
    return c, path


def test_rows_metrics_and_paper_columns(setup):
    c, path = setup
    res = run(c, path, make_rng(0))
    names = [r["model"] for r in res.rows]
    assert names[0].startswith("Physics prior alone")
    assert names[-1].startswith("Residual MLP (ours, width")
    assert len(names) == 8  # prior, SVR, tree, 3 forests, KNN, MLP
    assert res.test_throws == c.estimation.test_throws
    prior = res.rows[0]
    assert prior["paper_mae_z"] is None
    assert res.rows[1]["paper_mae_z"] == PAPER_TABLE_I["SVR"][4]
    # the prior alone predicts delta = 0: its MAE is the mean |delta| of the test throws
    assert prior["mae_z"] > 0.01
    for r in res.rows[1:]:
        assert r["mae_z"] < prior["mae_z"]  # every learned model beats doing nothing on a learnable residual
        assert r["r2_z"] is not None and r["r2_z"] <= 1.0
    md = to_markdown(res)
    assert md.count("\n| ") == 2 * (1 + len(res.rows))  # two tables: header + one line per model each
    csv = to_csv(res)
    assert csv.splitlines()[0].startswith("model,mse_y,mae_y,r2_y")
    assert len(csv.strip().splitlines()) == 1 + len(res.rows)


def test_same_seed_same_table(setup):
    c, path = setup
    a = run(c, path, make_rng(1))
    b = run(c, path, make_rng(1))
    assert [r["mae_z"] for r in a.rows] == [r["mae_z"] for r in b.rows]


def test_r2_is_na_when_the_target_does_not_vary(cfg, tmp_path):
    # delta_y of the synthetic data is 0.002 * vy: with vy fixed it is constant, and R2 (y) is undefined
    import dataclasses

    c = small_cfg(cfg)
    c = dataclasses.replace(c, launcher=dataclasses.replace(c.launcher, vy_m_s=(0.1, 0.1)))
    path = write_synthetic(c, tmp_path / "flat.parquet", 200, seed=0)
    res = run(c, path, make_rng(0))
    assert all(r["r2_y"] is None for r in res.rows)
    assert "n/a" in to_markdown(res)
    assert all(np.isfinite(r["mae_y"]) for r in res.rows)


def test_loaded_model_must_match_the_split(setup, tmp_path):
    c, path = setup
    model = tmp_path / "m"
    cli_train(argparse.Namespace(data=path, out=model, seed=0), c)
    trained = run(c, path, make_rng(0))
    loaded = run(c, path, make_rng(0), model_dir=model)
    # the same MLP either way (trained here from the same seed, or loaded), and the same baselines
    assert [r["mae_z"] for r in trained.rows] == [r["mae_z"] for r in loaded.rows]
    with pytest.raises(ModelError, match="tested on other throws"):
        run(c, path, make_rng(5), model_dir=model)


def test_cli_writes_csv_markdown_json(setup, tmp_path):
    c, path = setup
    out = tmp_path / "out"
    assert cli(argparse.Namespace(data=path, out=out, seed=0, model=None), c) == 0
    for f in ("table1.csv", "table1.md", "table1.json"):
        assert (out / f).stat().st_size > 0
