"""Table II on a small synthetic data set: every model, the same split, sensible metrics, the files."""

from __future__ import annotations

import math
from pathlib import Path

from ttrobot.config import Config
from ttrobot.experiments.table2 import PAPER_TABLE2, run, write


def test_table2_runs_every_model(small_cfg: Config, strike_data: Path, tmp_path: Path) -> None:
    res = run(small_cfg, strike_data, seed=0)
    assert [r["model"] for r in res.rows] == list(PAPER_TABLE2)
    assert res.n_train + res.n_test == 300
    for r in res.rows:
        assert math.isnan(r["r2"][0])  # omega4 is held at 0 in the synthetic data: no variance to explain
        # pitch and yaw are smooth functions of the inputs: any of these models explains most of them
        assert r["r2"][1] > 0.5 and r["r2"][2] > 0.5, r
    rf = {r["model"]: r for r in res.rows}
    assert rf["Random Forest (160 estimators)"]["mse"][2] <= rf["Decision Tree"]["mse"][2]
    write(res, tmp_path)
    assert (tmp_path / "table2.csv").is_file() and "The paper's Table II" in (tmp_path / "table2.md").read_text()
