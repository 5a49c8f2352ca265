"""The striking velocity planner: ONNX equals scikit-learn, bad targets and other configs are refused."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from ttrobot.config import Config
from ttrobot.errors import InputError, ModelError
from ttrobot.strike.planner import CARD_FILE, ONNX_FILE, SKOPS_FILE, NoStrikePlan, StrikeVelocityPlanner, load_sklearn_forest

V0 = np.array([-5.8, 0.1, 0.2])
PS = np.array([0.4, 0.7, 0.22])


def test_onnx_equals_sklearn(small_cfg: Config, planner_dir: Path) -> None:
    planner = StrikeVelocityPlanner.load(planner_dir, small_cfg)
    forest = load_sklearn_forest(planner_dir, small_cfg)
    rng = np.random.default_rng(1)
    X = np.column_stack([rng.uniform(-6, -5.5, 400), rng.uniform(-0.35, 0.35, 400), rng.uniform(-0.1, 0.35, 400),
                         np.full(400, 0.4), rng.uniform(0.3, 1.23, 400), rng.uniform(0.12, 0.31, 400),
                         rng.uniform(1.4, 2.6, 400), rng.uniform(0.1, 1.4, 400)])
    # scikit-learn compares float32 inputs with its thresholds as ONNX does; the outputs differ only by
    # float32 rounding of a mean of leaf values (relative 6e-8 of a few rad/s): 1e-5 rad/s is ample and
    # still fails on any branch taken differently (leaf values differ by ~0.1 rad/s)
    X32 = X.astype(np.float32)
    assert np.max(np.abs(planner.predict(X32) - forest.predict(X32))) < 1e-5
    # plan() is the same forest on one row
    w = planner.plan(X[0, :3], X[0, 3:6], X[0, 6:8])
    assert np.max(np.abs(w - forest.predict(X32[:1])[0])) < 1e-5


def test_plan_learns_the_synthetic_mapping(small_cfg: Config, planner_dir: Path) -> None:
    planner = StrikeVelocityPlanner.load(planner_dir, small_cfg)
    near, far = planner.plan(V0, PS, [1.5, 0.7]), planner.plan(V0, PS, [2.5, 0.7])
    assert far[1] < near[1]  # a longer ball needs a faster (more negative) J5, as the data say
    left, right = planner.plan(V0, PS, [2.0, 0.2]), planner.plan(V0, PS, [2.0, 1.3])
    assert left[2] > right[2]


@pytest.mark.parametrize("target", [[1.0, 0.7], [1.35, 0.7], [3.0, 0.7], [2.0, -0.1], [2.0, 1.6], [np.nan, 0.5], [2.0]],
                         ids=["own-half", "on-net", "beyond-end", "left-of-table", "right-of-table", "nan", "short"])
def test_bad_targets_refused(small_cfg: Config, planner_dir: Path, target: list[float]) -> None:
    planner = StrikeVelocityPlanner.load(planner_dir, small_cfg)
    with pytest.raises(InputError, match="landing target"):
        planner.plan(V0, PS, target)
    out = planner.try_plan(V0, PS, target)
    assert isinstance(out, NoStrikePlan) and out.reason == "bad_target"


def test_bad_v0_refused(small_cfg: Config, planner_dir: Path) -> None:
    planner = StrikeVelocityPlanner.load(planner_dir, small_cfg)
    with pytest.raises(InputError, match="v0"):
        planner.plan([np.nan, 0, 0], PS, [2.0, 0.7])
    assert isinstance(planner.try_plan([np.nan, 0, 0], PS, [2.0, 0.7]), NoStrikePlan)


def test_model_for_another_config_refused(small_cfg: Config, planner_dir: Path) -> None:
    other_world = dataclasses.replace(small_cfg, table=dataclasses.replace(small_cfg.table, restitution=0.8))
    with pytest.raises(ModelError, match="another world"):
        StrikeVelocityPlanner.load(planner_dir, other_world)
    other_swing = dataclasses.replace(small_cfg, control=dataclasses.replace(small_cfg.control, strike_lead_s=0.05))
    with pytest.raises(ModelError, match="hitting-controller"):
        StrikeVelocityPlanner.load(planner_dir, other_swing)


def test_missing_or_damaged_files_refused(small_cfg: Config, planner_dir: Path, tmp_path: Path) -> None:
    with pytest.raises(ModelError, match="ttrobot train strike"):
        StrikeVelocityPlanner.load(tmp_path / "nothing", small_cfg)
    d = tmp_path / "damaged"
    shutil.copytree(planner_dir, d)
    data = bytearray((d / ONNX_FILE).read_bytes())
    data[len(data) // 2] ^= 0xFF
    (d / ONNX_FILE).write_bytes(bytes(data))
    with pytest.raises(ModelError, match="damaged"):
        StrikeVelocityPlanner.load(d, small_cfg)
    (d / CARD_FILE).write_text("{not json", encoding="utf-8")
    with pytest.raises(ModelError, match="damaged"):
        StrikeVelocityPlanner.load(d, small_cfg)


def test_card_records_config_data_metrics(small_cfg: Config, planner_dir: Path, strike_data: Path) -> None:
    card = json.loads((planner_dir / CARD_FILE).read_text())
    assert card["world_hash"] == small_cfg.world_hash()
    assert card["n_estimators"] == small_cfg.strike.n_estimators
    assert card["dataset"]["path"] == str(strike_data)
    assert len(card["metrics"]["test_r2"]) == 3
    assert card["version"]
    assert (planner_dir / SKOPS_FILE).is_file()


def test_skops_file_must_hold_a_forest(small_cfg: Config, planner_dir: Path, tmp_path: Path) -> None:
    import skops.io as sio
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler

    d = tmp_path / "evil"
    shutil.copytree(planner_dir, d)
    sio.dump(make_pipeline(StandardScaler()), d / SKOPS_FILE)
    card = json.loads((d / CARD_FILE).read_text())
    card["files"][SKOPS_FILE] = hashlib.sha256((d / SKOPS_FILE).read_bytes()).hexdigest()  # a card that vouches for it
    (d / CARD_FILE).write_text(json.dumps(card))
    with pytest.raises(ModelError, match="not a random forest"):
        load_sklearn_forest(d, small_cfg)
