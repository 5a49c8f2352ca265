"""Fig. 5 of the paper: planning times of OMPL's planners over the same random targets, and the execution check.

``run`` draws random reachable targets in the strike window (the paddle at p_s with the pre-strike
orientation, IK from the ready pose) and plans to each from the ready pose with every geometric
planner the installed OMPL bindings expose, and TRRT, BiTRRT, PDST and EST through the C shim of
``planning/ompl_extra.py`` (OMPL 1.5.2's, Debian's, by default), each run seeded; the report says which
OMPL each planner's code comes from. Two modes:

* ``first``: every planner stops at its first solution (optimising planners are told that any
  solution satisfies the objective) -- the planning time of the box plot;
* ``budget``: the optimising planners (RRT*, PRM, PRM*, BIT*, ...) with their default objective,
  which keeps improving the path until the time limit: their time is the limit by construction,
  so this mode reports success and path length, not speed.

``run_execution`` then executes the contact-ready plan for each target in PyBullet (computed-torque
tracking from ``control/tracking.py``) and measures the paddle's error when the trajectory ends,
the settling time, limit violations and contacts of the arm with the table, net or pedestal.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ttrobot.config import Config
from ttrobot.errors import InputError
from ttrobot.experiments.stats import ci_text
from ttrobot.files import atomic_open, atomic_path, write_text
from ttrobot.planning import ompl_extra
from ttrobot.planning.contact_ready import ContactReadyPlanner, PlanResult
from ttrobot.planning.hands import Hand
from ttrobot.planning.kinematics import IKSolution, rotation_angle
from ttrobot.planning.planner import (
    OPTIMIZING,
    JointPlanner,
    available_planners,
    path_length,
    unavailable_paper_planners,
)
from ttrobot.rng import make_rng

# Exposed by the bindings but unusable in one mode, with the reason (measured with 2.0.1).
EXCLUDED_IN_BUDGET_MODE = {
    "SORRTstar": "never returns once it has a solution and is asked to keep optimising: solve(0.05 s) still ran "
                 "after 100 s, even on an obstacle-free 6-D problem (its first-solution runs do return)",
}


# Settings other than OMPL's defaults, with why (OMPL setters without "set"; see JointPlanner's params).
PLANNER_PARAMS: dict[str, dict[str, float]] = {
    # FMT and BFMT are batch planners: they draw and check all their samples (OMPL's default 1000) and connect them
    # before they answer, ~0.4 s here, beyond the 50 ms limit (0 of 40 solved). 25 samples fit it with room for a
    # loaded machine (40 of 40 each at load 7.5, FMT p50 7 ms / max 12 ms, BFMT 13 / 20 ms; with 50 samples BFMT fell
    # to 85% at load 13, with 150 to 0%), and still solve a problem whose straight motion is blocked (the test's
    # detour: 5 of 5 seeds each).
    "FMT": {"NumSamples": 25},
    "BFMT": {"NumSamples": 25},
}

# What we saw of some planners while building this figure (OMPL 2.0.1, this problem), for the report.
NOTES = {
    "BITstar": "processes the straight start-goal edge first; that edge is collision-free for every target from the "
               "ready pose, so it answers after one edge check: faster than RRT-Connect here (the paper did not include it)",
    "FMT": "a batch planner: with OMPL's default 1000 samples it checks ~35,000 configurations before answering, "
           "~0.4 s here, beyond the limit (0% solved); run with 25 samples (PLANNER_PARAMS), which fit it",
    "BFMT": "as FMT (bidirectional): 0% with 1000 samples, run with 25",
    "AORRTC": "cannot succeed on these targets with OMPL 2.0.1: when start and goal connect directly (every target "
              "here), AOXRRTConnect builds a path whose states are all the goal (length 0), and AORRTC then stops "
              "with 'Zero-length path found. May have a common start/goal' (AORRTC.cpp:210) and Invalid goal. The "
              "same happens through the bindings alone on an obstacle-free 6-D problem: OMPL's bug "
              "https://github.com/ompl/ompl/issues/1420 (open; fix proposed in ompl/ompl#1471, not released)",
}


@dataclass(frozen=True)
class PlannerRun:
    planner: str
    mode: str
    target: int
    status: str
    setup_s: float
    solve_s: float
    simplify_s: float
    total_s: float
    first_solution_s: float | None
    raw_waypoints: int
    waypoints: int
    raw_length_rad: float
    path_length_rad: float
    states_checked: int
    cpu_s: float = float("nan")
    """CPU time of the planning thread over the whole plan call; ``total_s`` is wall time, which includes waiting
    for a core on a loaded machine (OMPL's time limit is wall time). PRM and PRM* also check for a solution in a
    second thread (cheap beside growing the roadmap), which this does not count; the process's CPU time would count
    numpy's BLAS threads spinning after each call instead."""


@dataclass(frozen=True)
class ExecutionRun:
    target: int
    kind: str
    """The contact-ready outcome (``ok``, ``too_late``, ...); only ``ok`` plans are executed."""
    duration_s: float
    position_error_m: float
    """Blade centre to p_s when the trajectory ends."""
    orientation_error_deg: float
    settle_s: float
    """From the trajectory's end until the paddle stays within ``control.track_settle_m`` of p_s (0: already)."""
    max_tracking_error_rad: float
    peak_torque_fraction: float
    """Largest |torque| / peak torque over all joints and steps."""
    violations: int
    arm_contacts: int
    ik_s: float
    plan_s: float
    timing_s: float


@dataclass
class PlannersResult:
    seed: int
    time_limit_s: float
    targets_m: np.ndarray
    q_goals_rad: np.ndarray
    draws: int
    """Uniform window points drawn to get the reachable targets."""
    runs: list[PlannerRun]
    planners: list[str]
    unavailable: dict[str, str]
    excluded: dict[str, str]
    executions: list[ExecutionRun] = field(default_factory=list)
    ompl: dict[str, str] = field(default_factory=dict)
    """Each planner's OMPL: its version and where its compiled code comes from (:func:`ompl_sources`)."""


def ompl_sources(names: list[str]) -> dict[str, str]:
    """For each planner, the OMPL version its code runs from and how it is reached, e.g. ``2.0.1 (ompl wheel, bindings)``.

    The wheel's bindings serve every planner they expose; the C shim (:mod:`ttrobot.planning.ompl_extra`) serves
    the four they do not, from the OMPL it was built against (Debian's 1.5.2 by default).
    """
    from ompl import geometric as og  # noqa: PLC0415

    wheel = f"{ompl_extra.wheel_version()} (ompl wheel, Python bindings)"
    shim = ompl_extra.unavailable_reason() is None and ompl_extra.shim()
    out = {}
    for n in names:
        if hasattr(og, n) or n not in ompl_extra.EXTRA_PLANNERS or not shim:
            out[n] = wheel
        else:
            out[n] = f"{shim.ompl_version} ({shim.origin})"
    return out


def reachable_targets(cfg: Config, rng: np.random.Generator, n: int, crp: ContactReadyPlanner) -> tuple[np.ndarray, np.ndarray, int]:
    """``n`` uniform points of the strike window that the IK reaches collision-free from the ready pose.

    Returns the points (n, 3), their IK goals (n, 6) and how many points were drawn in all.
    """
    sw = cfg.strike_window
    q_ready = np.asarray(cfg.agent.ready_q_rad, float)
    P: list[np.ndarray] = []
    Q: list[np.ndarray] = []
    draws = 0
    while len(P) < n:
        draws += 1
        if draws > 100 * n + 1000:
            raise InputError(f"fewer than {n} of {draws} strike-window points are reachable; check [strike_window] and [arm]")
        p = np.array([sw.plane_x_m, rng.uniform(sw.y_min_m, sw.y_max_m), rng.uniform(sw.z_min_m, sw.z_max_m)])
        sol = crp.ik(p, q_ready)
        if isinstance(sol, IKSolution):
            P.append(p)
            Q.append(sol.q_rad)
    return np.array(P), np.array(Q), draws


_WARM_UP = 5


@dataclass(frozen=True)
class _JobContext:
    cfg: Config
    q_ready: np.ndarray
    Qg: np.ndarray
    seeds: np.ndarray
    limit_s: float


_TARGETS_PER_TASK = 250
"""Targets of one (planner, mode) per task: a planner's 1000 targets in four tasks, so the two workers share the slow
planners' work to the end rather than one worker finishing the last whole planner alone."""


def _plan_jobs(ctx: _JobContext, jobs: list[tuple[str, str, int, int]]) -> list[PlannerRun]:
    """Plan to targets ``lo`` .. ``hi - 1`` with each (planner, mode, lo, hi) of ``jobs`` (a worker's task).

    Each target's plan has its own seed, so a run is the same whichever task (and worker) makes it."""
    cfg = ctx.cfg
    crp = ContactReadyPlanner(cfg)
    runs: list[PlannerRun] = []
    for name, mode, lo, hi in jobs:
        jp = JointPlanner(crp.collision, crp.kin.lower_rad, crp.kin.upper_rad, name, range_rad=cfg.planning.range_rad,
                          stop_at_first=(mode == "first"), quiet=True, params=PLANNER_PARAMS.get(name))
        for i in range(lo, min(lo + _WARM_UP, hi)):  # a fresh planner's first plans pay for cold caches: untimed
            jp.plan(ctx.q_ready, ctx.Qg[i], ctx.limit_s, int(ctx.seeds[i]), goal_checked=True)
        for i in range(lo, hi):
            c0 = time.thread_time()
            out = jp.plan(ctx.q_ready, ctx.Qg[i], ctx.limit_s, int(ctx.seeds[i]), goal_checked=True)
            cpu = time.thread_time() - c0
            runs.append(PlannerRun(
                name, mode, i, out.status, out.setup_s, out.solve_s, out.simplify_s, out.total_s, out.first_solution_s,
                out.raw_waypoints, len(out.path_rad), out.raw_length_rad, path_length(out.path_rad), out.states_checked,
                cpu,
            ))
    return runs


def run(
    cfg: Config,
    rng: np.random.Generator,
    targets: int = 1000,
    *,
    planners: list[str] | None = None,
    time_limit_s: float | None = None,
    budget_mode: bool = True,
    budget_targets: int | None = None,
    executions: int = 0,
    show_progress: bool = True,
    seed: int = 0,
    workers: int = 1,
    backend: str = "local",
    ray_address: str | None = None,
) -> PlannersResult:
    """Plan to the same ``targets`` random reachable targets with each planner (and execute ``executions`` of them).

    ``budget_targets``: the budget mode plans to the first that many targets only (None: all). Its planners run until
    the time limit by construction, so each of its runs costs the whole limit while it measures only success within the
    limit and path length, which need fewer samples than the first mode's time distribution (its p99).
    """
    from ttrobot.data.parallel import make_backend, run_tasks

    crp = ContactReadyPlanner(cfg)
    P, Qg, draws = reachable_targets(cfg, rng, targets, crp)
    seeds = rng.integers(1, 2**31 - 2, size=targets)
    names = planners or list(available_planners())
    limit = cfg.planning.planning_time_s if time_limit_s is None else time_limit_s
    q_ready = np.asarray(cfg.agent.ready_q_rad, float)
    n_budget = targets if budget_targets is None else max(1, min(targets, budget_targets))
    modes = [(n, "first", targets) for n in names]
    if budget_mode:
        modes += [(n, "budget", n_budget) for n in names if n in OPTIMIZING and n not in EXCLUDED_IN_BUDGET_MODE]
    jobs = [(n, mode, lo, min(lo + _TARGETS_PER_TASK, k)) for n, mode, k in modes for lo in range(0, k, _TARGETS_PER_TASK)]
    ctx = _JobContext(cfg, q_ready, Qg, seeds, limit)
    # a task per planner, mode and slice of the targets: every planner plans to the same targets with the same seeds,
    # so the result does not depend on the number of workers (the wall times do, a little)
    be = make_backend(workers, backend, ray_address)
    per_job = run_tasks(_plan_jobs, ctx, jobs, description="planning", chunk=1, show_progress=show_progress, backend=be)
    runs: list[PlannerRun] = list(per_job)
    excluded = {n: r for n, r in EXCLUDED_IN_BUDGET_MODE.items() if n in names and budget_mode}
    res = PlannersResult(seed, limit, P, Qg, draws, runs, names, unavailable_paper_planners(), excluded,
                         ompl=ompl_sources(names))
    if executions > 0:
        res.executions = run_execution(cfg, P[:executions], show_progress=show_progress, backend=be)
    return res


def run_execution(
    cfg: Config, targets_m: np.ndarray, *, show_progress: bool = True, workers: int = 1, backend: Any = None,
    ray_address: str | None = None,
) -> list[ExecutionRun]:
    """Plan from the ready pose to each target and execute it in PyBullet; measure how well the paddle gets there.

    Each target's execution is a run of the one loop (:func:`ttrobot.episode.play`) with no ball in play
    (``EpisodeRunner(..., ball=False)``): it starts from the ready pose at rest (set up with ``ArmHandle.reset``
    before the move; the move itself is torques only), tracks the trajectory (:class:`ttrobot.episode.FollowTrajectory`)
    and holds its end for ``control.track_hold_s``. The time budget given to the planner is the latest ball arrival
    after launch ever seen (0.65 s), so that only plans the arm cannot make in time come back late. The executions run
    in batches over the workers (each plan is seeded by the config, each execution starts at rest: the same runs
    whatever the number of workers).
    """
    from ttrobot.data.parallel import run_tasks

    items = list(enumerate(np.asarray(targets_m, float)))
    return run_tasks(_execute_batch, cfg, items, workers=workers, description="executing", chunk=10,
                     show_progress=show_progress, backend=backend, ray_address=ray_address)


_EXEC_WORKER: dict[str, Any] = {}


def _execute_batch(cfg: Config, batch: list[tuple[int, np.ndarray]]) -> list[ExecutionRun]:
    """Executions of one batch in this process's world (built on first use, and again for another config)."""
    from ttrobot.sim.world import World

    if _EXEC_WORKER.get("key") != cfg.hash():
        if "world" in _EXEC_WORKER:
            _EXEC_WORKER["world"].close()
        _EXEC_WORKER.update(key=cfg.hash(), world=World(cfg, with_arm=True), crp=ContactReadyPlanner(cfg))
    world, crp = _EXEC_WORKER["world"], _EXEC_WORKER["crp"]
    q_ready = np.asarray(cfg.agent.ready_q_rad, float)
    out: list[ExecutionRun] = []
    for i, p in batch:
        plan = crp.plan(q_ready, p, _LATEST_ARRIVAL_S, hand=Hand.FOREHAND)  # Fig. 5 is the paper's one pre-strike pose
        if not isinstance(plan, PlanResult):
            nan = float("nan")
            out.append(ExecutionRun(i, plan.kind, nan, nan, nan, nan, nan, nan, 0, 0, plan.times.ik_s, plan.times.plan_s,
                                    plan.times.timing_s))
            continue
        out.append(_execute(cfg, world, crp, plan, p, i))
    return out


# Plane crossings after launch over the launcher's ranges (measured for issue 2: 0.43-0.65 s).
_LATEST_ARRIVAL_S = 0.65
_EARLIEST_ARRIVAL_S = 0.43


def _execute(cfg: Config, world: Any, crp: ContactReadyPlanner, plan: PlanResult, p: np.ndarray, i: int) -> ExecutionRun:
    """One execution through the one loop (:func:`ttrobot.episode.play`), with no ball in play."""
    from ttrobot.episode import EpisodeRunner, FollowTrajectory, play

    traj = plan.trajectory
    runner = EpisodeRunner(cfg, world, i, q_start_rad=traj.q_start, target_pL_m=None, ball=False)
    arm = runner.arm
    follow = FollowTrajectory(cfg, world, traj)
    t_end = traj.duration_s  # the run's clock starts at 0 with the trajectory
    t_stop = t_end + cfg.control.track_hold_s
    end_err: tuple[float, float] | None = None
    last_out = -math.inf
    max_track = 0.0
    peak = 0.0

    def watch(r: EpisodeRunner) -> None:
        nonlocal end_err, last_out, max_track, peak
        t = r.world.t
        peak = max(peak, float(np.max(np.abs(arm.applied_torque) / arm.max_torque)))
        q_d = traj.sample(t)[0]
        max_track = max(max_track, float(np.max(np.abs(q_d - arm.state().q_rad))))
        p_now, R_now = arm.paddle_pose()
        err = float(np.linalg.norm(p_now - p))
        if end_err is None and t >= t_end:
            end_err = (err, math.degrees(rotation_angle(R_now, crp.R_pre)))
        if err > cfg.control.track_settle_m:
            last_out = t

    play(runner, follow, traj.q_start, on_step=watch, stop=lambda r: r.world.t >= t_stop)
    assert end_err is not None
    settle = max(0.0, last_out - t_end) if math.isfinite(last_out) else 0.0
    contacts = sum(1 for c in world.contacts if c.kind.startswith("arm-"))
    return ExecutionRun(i, "ok", traj.duration_s, end_err[0], end_err[1], settle, max_track, peak, len(arm.violations),
                        contacts, plan.times.ik_s, plan.times.plan_s, plan.times.timing_s)


# ----------------------------------------------------------------------------------- summaries
def _pct(x: np.ndarray, q: float) -> float:
    return float(np.percentile(x, q)) if len(x) else float("nan")


def summary(res: PlannersResult) -> list[dict[str, Any]]:
    """One row per (planner, mode): success rate, planning-time percentiles (ms), path lengths."""
    rows = []
    for name in res.planners:
        for mode in ("first", "budget"):
            rs = [r for r in res.runs if r.planner == name and r.mode == mode]
            if not rs:
                continue
            ok = [r for r in rs if r.status == "exact"]
            t = np.array([r.total_s for r in ok]) * 1e3
            c = np.array([r.cpu_s for r in ok]) * 1e3
            rows.append({
                "planner": name, "ompl": res.ompl.get(name, "").split(" ")[0], "mode": mode, "runs": len(rs),
                "success_rate": len(ok) / len(rs),
                "p50_ms": _pct(t, 50), "p99_ms": _pct(t, 99), "mean_ms": float(t.mean()) if len(t) else float("nan"),
                "min_ms": _pct(t, 0), "max_ms": _pct(t, 100), "cpu_p50_ms": _pct(c, 50), "cpu_p99_ms": _pct(c, 99),
                "raw_length_rad_mean": float(np.mean([r.raw_length_rad for r in ok])) if ok else float("nan"),
                "path_length_rad_mean": float(np.mean([r.path_length_rad for r in ok])) if ok else float("nan"),
                "waypoints_mean": float(np.mean([r.waypoints for r in ok])) if ok else float("nan"),
            })
    return rows


def execution_summary(ex: list[ExecutionRun], cfg: Config) -> dict[str, Any]:
    ok = [e for e in ex if e.kind == "ok"]
    kinds: dict[str, int] = {}
    for e in ex:
        kinds[e.kind] = kinds.get(e.kind, 0) + 1
    if not ok:
        return {"executions": len(ex), "outcomes": kinds}
    # the time the arm has for the earliest ball: it knows p_s after the second camera frame and the
    # charged decision time, and must be there the arrival margin early
    earliest_budget = _EARLIEST_ARRIVAL_S - 1.0 / cfg.camera.rate_hz - cfg.agent.decision_budget_s - cfg.planning.arrival_margin_s
    pe = np.array([e.position_error_m for e in ok]) * 1e3
    oe = np.array([e.orientation_error_deg for e in ok])
    st = np.array([e.settle_s for e in ok])
    return {
        "executions": len(ex), "outcomes": kinds,
        "position_error_mm_p50": _pct(pe, 50), "position_error_mm_max": _pct(pe, 100),
        "orientation_error_deg_p50": _pct(oe, 50), "orientation_error_deg_max": _pct(oe, 100),
        "within_5mm_2deg": float(np.mean((pe <= 5.0) & (oe <= 2.0))),
        "settle_s_p50": _pct(st, 50), "settle_s_max": _pct(st, 100),
        "duration_s_p50": _pct(np.array([e.duration_s for e in ok]), 50),
        "duration_s_max": _pct(np.array([e.duration_s for e in ok]), 100),
        "budget_for_earliest_ball_s": earliest_budget,
        "too_slow_for_earliest_ball": sum(1 for e in ok if e.duration_s > earliest_budget),
        "max_tracking_error_rad": float(max(e.max_tracking_error_rad for e in ok)),
        "peak_torque_fraction": float(max(e.peak_torque_fraction for e in ok)),
        "executions_with_violations": sum(1 for e in ok if e.violations),
        "executions_with_arm_contacts": sum(1 for e in ok if e.arm_contacts),
    }


def write(res: PlannersResult, out: Path, cfg: Config) -> list[Path]:
    """CSV of every run, summary CSV/JSON, the box plot (PNG) and a short report.md in ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    written = []
    path = out / "planner_runs.csv"
    with atomic_open(path, newline="") as f:
        w = csv.writer(f)
        w.writerow(["planner", "mode", "target", "p_x_m", "p_y_m", "p_z_m", "status", "setup_s", "solve_s", "simplify_s", "total_s",
                    "first_solution_s", "raw_waypoints", "waypoints", "raw_length_rad", "path_length_rad", "states_checked",
                    "cpu_s"])
        for r in res.runs:
            p = res.targets_m[r.target]
            w.writerow([r.planner, r.mode, r.target, f"{p[0]:.6f}", f"{p[1]:.6f}", f"{p[2]:.6f}", r.status,
                        f"{r.setup_s:.6e}", f"{r.solve_s:.6e}",
                        f"{r.simplify_s:.6e}", f"{r.total_s:.6e}", "" if r.first_solution_s is None else f"{r.first_solution_s:.6e}",
                        r.raw_waypoints, r.waypoints, f"{r.raw_length_rad:.6f}", f"{r.path_length_rad:.6f}", r.states_checked,
                        f"{r.cpu_s:.6e}"])
    written.append(path)
    rows = summary(res)
    path = out / "planner_summary.csv"
    with atomic_open(path, newline="") as f:
        dw = csv.DictWriter(f, fieldnames=list(rows[0]))
        dw.writeheader()
        dw.writerows(rows)
    written.append(path)
    ex_sum = execution_summary(res.executions, cfg) if res.executions else {}
    if res.executions:
        path = out / "executions.csv"
        with atomic_open(path, newline="") as f:
            ew = csv.DictWriter(f, fieldnames=list(asdict(res.executions[0])))
            ew.writeheader()
            ew.writerows(asdict(e) for e in res.executions)
        written.append(path)
    path = out / "planners.json"
    write_text(path, json.dumps({
        "seed": res.seed, "time_limit_s": res.time_limit_s, "targets": len(res.targets_m), "draws": res.draws,
        "planners": res.planners, "ompl": res.ompl, "not_available": res.unavailable, "excluded": res.excluded,
        "planner_params": {n: v for n, v in PLANNER_PARAMS.items() if n in res.planners},
        "summary": rows, "execution": ex_sum, "config_hash": cfg.hash(),
    }, indent=2, default=float) + "\n")
    written.append(path)
    written.append(_box_plot(res, out / "fig5_planning_times.png"))
    written.append(_report(res, rows, ex_sum, out / "report.md"))
    write_text(out / "config.json", json.dumps(cfg.to_dict(), indent=2) + "\n")
    return written


def _box_plot(res: PlannersResult, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = res.planners
    data = [np.array([r.total_s for r in res.runs if r.planner == n and r.mode == "first" and r.status == "exact"]) * 1e3
            for n in names]
    rates = [float(np.mean([r.status == "exact" for r in res.runs if r.planner == n and r.mode == "first"])) for n in names]
    fig, ax = plt.subplots(figsize=(max(6.0, 0.75 * len(names) + 2), 4.8))
    drawn = [k for k, d in enumerate(data) if len(d)]
    # the paper's whiskers span the minimum and the maximum
    ax.boxplot([data[k] for k in drawn], positions=[k + 1 for k in drawn], whis=(0, 100), showfliers=False)
    for k, d in enumerate(data):
        if not len(d):
            timed_out = any(r.status == "timeout" for r in res.runs if r.planner == names[k] and r.mode == "first")
            ax.text(k + 1, 0.5, "no solution\nwithin the limit" if timed_out else "the planner failed\n(see the report)",
                    transform=ax.get_xaxis_transform(), ha="center", va="center", fontsize=7, rotation=90, color="0.4")
    versions = [res.ompl.get(n, "").split(" ")[0] for n in names]
    ax.set_xticks(range(1, len(names) + 1), [f"{n} ({v})\n{r:.0%}" if v else f"{n}\n{r:.0%}"
                                             for n, r, v in zip(names, rates, versions)], rotation=45, ha="right",
                  fontsize=8)
    ax.set_xlim(0.4, len(names) + 0.6)
    ax.set_yscale("log")
    ax.set_ylabel("planning time to first solution (ms, log)")
    n_t = len(res.targets_m)
    ax.set_title(f"Fig. 5: {n_t} random reachable targets, ready pose to p_s; limit {res.time_limit_s * 1e3:.0f} ms; "
                 "OMPL version and success rate under each name", fontsize=9)
    ax.grid(True, axis="y", alpha=0.3)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=130)
    plt.close(fig)
    return path


def _report(res: PlannersResult, rows: list[dict[str, Any]], ex: dict[str, Any], path: Path) -> Path:
    lines = ["# Fig. 5: planning times of OMPL's planners", ""]
    lines.append(f"{len(res.targets_m)} random reachable targets in the strike window ({res.draws} drawn), from the ready "
                 f"pose, time limit {res.time_limit_s * 1e3:.0f} ms, seed {res.seed}. Times are wall time of OMPL's "
                 "set-up, solve and our shortcutting, collision checks included (the whole `JointPlanner.plan` call). "
                 "`first`: every planner stops at its first solution; `budget`: optimising planners keep improving "
                 "until the limit (their time is the limit). CPU: the planning thread's CPU time over the same call (PRM's "
                 "second thread, which checks for a solution, not counted); wall time also counts waiting for a core "
                 "on a loaded machine, and the time limit is wall time.")
    budget_runs = {r["runs"] for r in rows if r["mode"] == "budget"}
    if budget_runs and budget_runs != {len(res.targets_m)}:
        lines.append("")
        lines.append(f"The budget mode plans to the first {', '.join(map(str, sorted(budget_runs)))} of the targets: each of "
                     "its runs costs the whole limit by construction and it measures a success rate and a path length, not "
                     "a time distribution; the success column gives the rate's exact 95% interval (Clopper-Pearson).")
    lines += ["", "| planner | OMPL | mode | runs | success | p50 ms | p99 ms | mean ms | max ms | CPU p50 / p99 ms | "
              "path rad (raw -> simplified) |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    def num(x: float) -> str:
        return "-" if not math.isfinite(x) else f"{x:.2f}"

    for r in rows:
        ok = round(r["success_rate"] * r["runs"])
        rate = f"{r['success_rate']:.1%}" + (f" {ci_text(ok, r['runs'])}" if r["mode"] == "budget" else "")
        lines.append(f"| {r['planner']} | {r['ompl']} | {r['mode']} | {r['runs']} | {rate} | {num(r['p50_ms'])} | {num(r['p99_ms'])} | "
                     f"{num(r['mean_ms'])} | {num(r['max_ms'])} | {num(r['cpu_p50_ms'])} / {num(r['cpu_p99_ms'])} | "
                     f"{num(r['raw_length_rad_mean'])} -> {num(r['path_length_rad_mean'])} |")
    sources = sorted(set(res.ompl.values()))
    if sources:
        lines += ["", "Where each planner's code comes from (OMPL's own C++ in every case):"]
        lines += [f"- OMPL {src}: {', '.join(n for n in res.planners if res.ompl.get(n) == src)}" for src in sources]
    lines += ["", "Not available from Python:"]
    lines += [f"- {n}: {why}" for n, why in res.unavailable.items()] or ["- none"]
    if res.excluded:
        lines += ["", "Excluded from the budget mode:"] + [f"- {n}: {why}" for n, why in res.excluded.items()]
    params = {n: v for n, v in PLANNER_PARAMS.items() if n in res.planners}
    if params:
        lines += ["", "Settings other than OMPL's defaults:"] + [
            f"- {n}: " + ", ".join(f"set{k}({v:g})" for k, v in kv.items()) for n, kv in params.items()]
    notes = {n: t for n, t in NOTES.items() if n in res.planners}
    if notes:
        lines += ["", "Notes:"] + [f"- {n}: {t}" for n, t in notes.items()]
    if ex:
        lines += ["", "## Execution in PyBullet (computed-torque tracking)", "", "```", json.dumps(ex, indent=2, default=float), "```"]
    write_text(path, "\n".join(lines) + "\n")
    return path


def cli(args: argparse.Namespace, cfg: Config) -> int:
    from ttrobot.data.parallel import pool_options  # noqa: PLC0415

    executions = args.targets if getattr(args, "executions", None) is None else args.executions
    budget = getattr(args, "budget_targets", None)
    res = run(cfg, make_rng(args.seed), args.targets, time_limit_s=getattr(args, "time_limit", None),
              executions=min(executions, args.targets), seed=args.seed, budget_targets=budget, **pool_options(args))
    for p in write(res, args.out, cfg):
        print(f"wrote {p}")
    for r in summary(res):
        print(f"{r['planner']:>16s} {r['ompl']:<6s} {r['mode']:<6s} success {r['success_rate']:6.1%}  p50 {r['p50_ms']:8.2f} ms  "
              f"p99 {r['p99_ms']:8.2f} ms  (CPU p50 {r['cpu_p50_ms']:7.2f} p99 {r['cpu_p99_ms']:7.2f} ms)")
    if res.executions:
        print(json.dumps(execution_summary(res.executions, cfg), indent=2, default=float))
    return 0
