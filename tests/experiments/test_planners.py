"""The Fig. 5 experiment end to end on a handful of targets: runs, files, determinism of the targets."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from ttrobot.config import Config
from ttrobot.experiments.planners import run, summary, write


def test_fig5_writes_every_run_and_its_summary(cfg: Config, tmp_path: Path) -> None:
    res = run(cfg, np.random.default_rng(4), targets=3, planners=["RRTConnect", "PRM"], time_limit_s=0.3,
              executions=1, show_progress=False)
    # first mode for both, budget mode for the optimising one (PRM)
    assert len(res.runs) == 3 * 3
    assert {(r.planner, r.mode) for r in res.runs} == {("RRTConnect", "first"), ("PRM", "first"), ("PRM", "budget")}
    assert all(r.status == "exact" for r in res.runs if r.mode == "first")
    files = write(res, tmp_path, cfg)
    assert {p.name for p in files} >= {"planner_runs.csv", "planner_summary.csv", "planners.json", "executions.csv",
                                       "fig5_planning_times.png", "report.md"}
    with (tmp_path / "planner_runs.csv").open() as f:
        assert len(list(csv.DictReader(f))) == len(res.runs)
    meta = json.loads((tmp_path / "planners.json").read_text())
    assert set(meta["not_available"]) <= {"TRRT", "BiTRRT", "PDST", "EST"}
    assert meta["execution"]["within_5mm_2deg"] == 1.0
    rows = {(r["planner"], r["mode"]): r for r in summary(res)}
    assert rows[("RRTConnect", "first")]["success_rate"] == 1.0
    # the same seed draws the same targets
    again = run(cfg, np.random.default_rng(4), targets=3, planners=["RRTConnect"], show_progress=False)
    np.testing.assert_array_equal(again.targets_m, res.targets_m)
