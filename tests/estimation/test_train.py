"""Training the residual MLP: deterministic for a seed, learns the residual, writes a loadable model and card."""

from __future__ import annotations

import argparse
import dataclasses
import json

import numpy as np
import pytest

from ttrobot.errors import ModelError
from ttrobot.estimation.dataset import load_residual_data, split_data
from ttrobot.estimation.estimator import StrikePointEstimator
from ttrobot.estimation.model import CARD_FILE
from ttrobot.estimation.train import cli_train, evaluate_test, train_residual
from ttrobot.rng import make_rng

from .synthetic import small_cfg, write_synthetic


@pytest.fixture(scope="module")
def data_path(tmp_path_factory, cfg):
    return write_synthetic(cfg, tmp_path_factory.mktemp("d") / "r.parquet", 400, seed=2, n_not_crossed=4)


def _train(c, data_path, seed):
    d = load_residual_data(data_path, c)
    rng = make_rng(seed)
    split = split_data(len(d.row_index), c, rng)
    return d, split, train_residual(c, d, split, rng)


def test_training_is_deterministic_for_a_seed(cfg, data_path):
    c = small_cfg(cfg)
    _, _, a = _train(c, data_path, 7)
    _, _, b = _train(c, data_path, 7)
    _, _, other = _train(c, data_path, 8)
    for k, v in a.model.tensors().items():
        np.testing.assert_array_equal(v, b.model.tensors()[k], err_msg=k)  # bit for bit: same seed, threads, batch
    assert a.hidden_width == b.hidden_width
    assert not np.array_equal(a.model.W1, other.model.W1) or a.hidden_width != other.hidden_width


def test_the_widths_trained_over_two_workers_are_the_same_networks(cfg, data_path):
    c = small_cfg(cfg)
    d = load_residual_data(data_path, c)
    rng1, rng2 = make_rng(7), make_rng(7)
    split = split_data(len(d.row_index), c, rng1)
    split_data(len(d.row_index), c, rng2)
    one = train_residual(c, d, split, rng1, workers=1)
    two = train_residual(c, d, split, rng2, workers=2)
    assert [w["hidden_width"] for w in two.widths] == list(c.estimation.hidden_widths)  # reported in the config's order
    assert [w["val_mse_normalised"] for w in one.widths] == [w["val_mse_normalised"] for w in two.widths]
    assert one.hidden_width == two.hidden_width
    for k, v in one.model.tensors().items():
        np.testing.assert_array_equal(v, two.model.tensors()[k], err_msg=k)


def test_training_learns_the_residual_and_keeps_the_best_width(cfg, data_path):
    c = small_cfg(cfg, lbfgs_iterations=200)
    d, split, res = _train(c, data_path, 0)
    assert [w["hidden_width"] for w in res.widths] == list(c.estimation.hidden_widths)
    best = min(res.widths, key=lambda w: w["val_mse_normalised"])
    assert res.hidden_width == best["hidden_width"] == res.model.hidden_width
    m = evaluate_test(res.model, d, split)["all"]
    prior_mae_z = float(np.mean(np.abs(d.Y[split.test, 1])))
    # the made-up residual is affine in the inputs: a few hundred throws bring the error to a small share of delta
    assert m["mae_delta_z_m"] < 0.05 * prior_mae_z
    assert m["mae_delta_t_s"] < 0.002  # 2 ms: the bar for t_s
    assert m["r2_delta_z_m"] > 0.99


def test_cli_writes_weights_and_card_the_estimator_loads(cfg, data_path, tmp_path):
    c = small_cfg(cfg)
    out = tmp_path / "model"
    assert cli_train(argparse.Namespace(data=data_path, out=out, seed=0), c) == 0
    card = json.loads((out / CARD_FILE).read_text())
    assert card["world_hash"] == c.world_hash()
    assert card["dataset"]["rows"] == 400 and card["dataset"]["seed"] == 2
    assert card["split"]["test"] == c.estimation.test_throws
    assert card["hidden_width"] in c.estimation.hidden_widths
    for key in ("mae_delta_y_m", "mae_delta_z_m", "r2_delta_z_m", "mae_delta_t_s"):
        assert key in card["metrics_test"]["all"]
    assert card["package_version"]
    est = StrikePointEstimator.load(out, c)
    assert est.mlp is not None and est.mlp.hidden_width == card["hidden_width"]
    other = dataclasses.replace(c, ball=dataclasses.replace(c.ball, mass_kg=0.003))
    with pytest.raises(ModelError, match="another config|made for world config"):
        StrikePointEstimator.load(out, other)
