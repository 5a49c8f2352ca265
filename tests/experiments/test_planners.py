"""The Fig. 5 experiment end to end on a handful of targets: runs, files, determinism of the targets."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from ttrobot.config import Config
from ttrobot.experiments.planners import ompl_sources, run, summary, write
from ttrobot.planning import ompl_extra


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
    # the planning thread's CPU time over each call: positive, and within the call's wall time (plus 0.5 ms for the
    # call's entry and exit outside total_s: tens of µs measured)
    assert all(0 < r.cpu_s <= r.total_s + 5e-4 for r in res.runs)
    # the same seed draws the same targets
    again = run(cfg, np.random.default_rng(4), targets=3, planners=["RRTConnect"], show_progress=False)
    np.testing.assert_array_equal(again.targets_m, res.targets_m)


def test_fig5_says_which_ompl_each_planner_comes_from(cfg: Config, tmp_path: Path) -> None:
    """The bindings' planners are the wheel's OMPL; the shim's (here EST, when built) the OMPL the shim was built against."""
    wheel = ompl_extra.wheel_version()
    shim = ompl_extra.unavailable_reason() is None
    names = ["RRTConnect", "EST"] if shim else ["RRTConnect"]
    res = run(cfg, np.random.default_rng(5), targets=2, planners=names, time_limit_s=0.3, show_progress=False)
    assert res.ompl == ompl_sources(names)
    assert res.ompl["RRTConnect"].startswith(f"{wheel} (ompl wheel")
    write(res, tmp_path, cfg)
    report = (tmp_path / "report.md").read_text()
    rows = {r["planner"]: r for r in summary(res)}
    assert rows["RRTConnect"]["ompl"] == wheel
    assert f"| RRTConnect | {wheel} | first |" in report
    if shim:
        version = ompl_extra.ompl_version()
        assert rows["EST"]["ompl"] == version and res.ompl["EST"].startswith(f"{version} (")
        assert f"| EST | {version} | first |" in report and ompl_extra.shim().origin in report
        assert rows["EST"]["success_rate"] == 1.0  # two easy targets from the ready pose, 0.3 s each
    meta = json.loads((tmp_path / "planners.json").read_text())
    assert meta["ompl"] == res.ompl


def test_fig5_budget_mode_plans_to_the_first_targets_only_and_says_so(cfg: Config, tmp_path: Path) -> None:
    res = run(cfg, np.random.default_rng(4), targets=3, planners=["RRTConnect", "PRM"], time_limit_s=0.05,
              budget_targets=2, show_progress=False)
    runs = {(r.planner, r.mode): sorted(x.target for x in res.runs if (x.planner, x.mode) == (r.planner, r.mode))
            for r in res.runs}
    assert runs == {("RRTConnect", "first"): [0, 1, 2], ("PRM", "first"): [0, 1, 2], ("PRM", "budget"): [0, 1]}
    write(res, tmp_path, cfg)
    report = (tmp_path / "report.md").read_text()
    assert "The budget mode plans to the first 2 of the targets" in report
    assert "| PRM | " in report and "% [" in report  # the budget rate's interval


def test_fig5_runs_do_not_depend_on_the_task_split(cfg: Config, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """A planner's targets cut into several tasks plan the same paths as one task (each target has its own seed)."""
    from ttrobot.experiments import planners

    one = run(cfg, np.random.default_rng(9), targets=4, planners=["RRTConnect"], show_progress=False)
    monkeypatch.setattr(planners, "_TARGETS_PER_TASK", 1)
    cut = run(cfg, np.random.default_rng(9), targets=4, planners=["RRTConnect"], show_progress=False)
    assert [(r.target, r.status, r.raw_waypoints, r.path_length_rad) for r in one.runs] == \
        [(r.target, r.status, r.raw_waypoints, r.path_length_rad) for r in cut.runs]
