"""Fig. 8: inference times of the residual predictor and the striking velocity planner, as box plots, and beside
them (beyond the paper's figure) the contact-ready module's IK and planning.

Each model is called the way the control loop calls it (one throw at a time, from its two camera
samples or its (v0, p_s, p_L)), on inputs made from launcher throws; IK and planning go from the
ready pose to the pre-strike pose at each estimated p_s (planning: the agent's RRT-Connect with the
straight motion first, collision checks and shortcut). The times are wall-clock ``perf_counter``
differences of single calls, measured side by side in one run.
"""

from __future__ import annotations

import argparse
import csv
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from ttrobot.config import Config
from ttrobot.files import atomic_open, atomic_path, write_text
from ttrobot.physics.projectile import drag_state
from ttrobot.rng import make_rng
from ttrobot.sim.camera import Sample
from ttrobot.sim.launcher import Launcher

PAPER_MS: dict[str, dict[str, float | None]] = {
    "residual predictor": {"median": 4.3, "max": 10.0},
    "striking velocity planner": {"median": 4.2, "max": 6.0},
    "IK (contact-ready)": {"median": None, "max": None},  # the paper's Fig. 8 times only its two learned models
    "planning (contact-ready)": {"median": None, "max": None},
}


def _inputs(cfg: Config, n: int, seed: int) -> tuple[list[list[Sample]], np.ndarray, np.ndarray]:
    """Pairs of camera samples (noise-free: the sim's flight is exact) and the matching strike inputs."""
    from ttrobot.strike.targets import target_region  # noqa: PLC0415

    rng = make_rng(seed)
    launcher = Launcher(cfg)
    dt = 1.0 / cfg.camera.rate_hz
    k = cfg.air.c_air_n_s_m / cfg.ball.mass_kg
    samples, v0s = [], []
    for _ in range(n):
        p0, v0, _ = launcher.sample(rng)
        p1, _ = drag_state(p0, v0, dt, cfg.sim.gravity_m_s2, k)
        samples.append([Sample(0.0, p0), Sample(dt, p1)])
        v0s.append((p1 - p0) / dt)
    targets = target_region(cfg).sample(rng, n)
    return samples, np.array(v0s), targets


def run(cfg: Config, models_dir: Path, calls: int, seed: int = 0) -> dict[str, Any]:
    """Time ``calls`` single inferences of each model; returns the times (ms) and their summary."""
    from ttrobot.agent import AIM_DIR, RESIDUAL_DIR, STRIKE_DIR, check_models  # noqa: PLC0415
    from ttrobot.errors import Refusal  # noqa: PLC0415
    from ttrobot.estimation.estimator import StrikePointEstimator  # noqa: PLC0415
    from ttrobot.strike.planner import StrikeVelocityPlanner  # noqa: PLC0415

    check_models(cfg, models_dir)
    est = StrikePointEstimator.load(models_dir / RESIDUAL_DIR, cfg)
    svp = StrikeVelocityPlanner.load(models_dir / STRIKE_DIR, cfg)
    samples, v0s, targets = _inputs(cfg, min(calls, 2000), seed)
    m = len(samples)
    t_res, t_svp, p_s = [], [], []
    for i in range(calls):
        s = samples[i % m]
        w0 = time.perf_counter()
        e = est.estimate(s)
        t_res.append(time.perf_counter() - w0)
        if i < m:
            p_s.append(np.asarray(getattr(e, "p_s_m", np.full(3, np.nan)), float))
    p_s_arr = np.array(p_s)
    ok = np.all(np.isfinite(p_s_arr), axis=1)
    idx = np.flatnonzero(ok)
    for i in range(calls):
        j = idx[i % len(idx)]
        w0 = time.perf_counter()
        svp.try_plan(v0s[j], p_s_arr[j], targets[j])
        t_svp.append(time.perf_counter() - w0)
    t_ik, t_plan = _contact_ready_times(cfg, p_s_arr[idx], calls)
    ms = {"residual predictor": 1e3 * np.array(t_res), "striking velocity planner": 1e3 * np.array(t_svp),
          "IK (contact-ready)": 1e3 * t_ik, "planning (contact-ready)": 1e3 * t_plan}
    if (models_dir / AIM_DIR / "card.json").is_file():
        from ttrobot.strike.aim import AimPlanner  # noqa: PLC0415

        aim = AimPlanner.load(models_dir / AIM_DIR, cfg)
        t_a, t_c = [], []
        for i in range(calls):
            j = idx[i % len(idx)]
            p0 = np.asarray(samples[j][0].p_m, float)  # the first camera sample: where the aim's prior flies from
            w0 = time.perf_counter()
            a = aim.aims(v0s[j], p_s_arr[j], targets[j], p0_m=p0)
            first = next(a) if not isinstance(a, Refusal) else None  # stage A: the best action (one IK try's worth)
            w1 = time.perf_counter()
            aim.try_plan(v0s[j], p_s_arr[j], targets[j], offset=None if first is None else first.offset, p0_m=p0)
            t_a.append(w1 - w0)
            t_c.append(time.perf_counter() - w1)
        ms["aim search (stage A)"] = 1e3 * np.array(t_a)
        ms["aim omega (stage C)"] = 1e3 * np.array(t_c)
    summary = {
        name: {"calls": len(v), "p50_ms": float(np.percentile(v, 50)), "p99_ms": float(np.percentile(v, 99)),
               "max_ms": float(v.max()), "paper_median_ms": PAPER_MS.get(name, {}).get("median")}
        for name, v in ms.items()
    }
    return {"ms": ms, "summary": summary}


def _contact_ready_times(cfg: Config, p_s: np.ndarray, calls: int) -> tuple[np.ndarray, np.ndarray]:
    """Wall times (s) of ``calls`` IK solves and plans from the ready pose to the estimated points ``p_s`` (k, 3)."""
    from ttrobot.planning.contact_ready import ContactReadyPlanner  # noqa: PLC0415
    from ttrobot.planning.kinematics import IKSolution  # noqa: PLC0415

    crp = ContactReadyPlanner(cfg)
    q_ready = np.asarray(cfg.agent.ready_q_rad, float)
    t_ik, t_plan = [], []
    for i in range(calls):
        p = p_s[i % len(p_s)]
        w0 = time.perf_counter()
        sol = crp.ik(p, q_ready)
        t_ik.append(time.perf_counter() - w0)
        if isinstance(sol, IKSolution):  # (a p_s outside the arm's reach has no plan to time)
            w0 = time.perf_counter()
            crp.joint_planner.plan(q_ready, sol.q_rad, cfg.planning.planning_time_s, cfg.planning.ompl_seed, goal_checked=True)
            t_plan.append(time.perf_counter() - w0)
    return np.array(t_ik), np.array(t_plan)


def write(result: dict[str, Any], out: Path) -> None:
    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    out.mkdir(parents=True, exist_ok=True)
    names = list(result["ms"])
    fig, ax = plt.subplots(figsize=(9, 4))
    ax.boxplot([result["ms"][n] * 1e3 for n in names], whis=(0, 100), showfliers=False)
    ax.set_xticks(range(1, len(names) + 1), names)
    ax.set_yscale("log")  # the four span two orders of magnitude
    ax.set_ylabel("time per call (µs, log)")
    ax.set_title("Fig. 8: inference times, and the contact-ready module's IK and planning (whiskers: min-max)")
    for i, n in enumerate(names, start=1):
        s = result["summary"][n]
        paper = PAPER_MS.get(n, {}).get("median")
        ax.annotate(f"p50 {s['p50_ms'] * 1e3:.1f} µs" + ("" if paper is None else f"\npaper {paper} ms"),
                    (i, s["p50_ms"] * 1e3), xytext=(8, 8), textcoords="offset points", fontsize=8)
    fig.tight_layout()
    with atomic_path(out / "fig8_inference_times.png") as tmp:
        fig.savefig(tmp, dpi=130)
    plt.close(fig)
    with atomic_open(out / "fig8_inference_times.csv", newline="") as f:
        w = csv.writer(f)
        w.writerow(["model", "call", "time_ms"])
        for n in names:
            for i, v in enumerate(result["ms"][n]):
                w.writerow([n, i, f"{v:.6f}"])
    write_text(out / "fig8_summary.json", json.dumps(result["summary"], indent=2) + "\n")


def cli(args: argparse.Namespace, cfg: Config) -> int:
    res = run(cfg, Path(args.models), args.calls)
    write(res, Path(args.out))
    for n, s in res["summary"].items():
        paper = "" if s["paper_median_ms"] is None else f"   (paper: median {s['paper_median_ms']} ms)"
        print(f"{n:28s} p50 {s['p50_ms'] * 1e3:8.1f} µs   p99 {s['p99_ms'] * 1e3:8.1f} µs{paper}")
    print(f"wrote {args.out}/fig8_inference_times.png, .csv, fig8_summary.json")
    return 0
