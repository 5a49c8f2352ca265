"""Latency of the contact-ready module over random reachable strike-window targets: IK, RRT-Connect, timing.

    python benchmarks/bench_planning.py [--targets 1000] [--seed 0] [--planner RRTConnect]

Prints p50 / p99 of each step (wall time, and the thread's CPU time beside it: on a machine shared
with other jobs the wall time includes waiting for a core), the success rate, and the cost of the
collision model's checks. Targets are the same as ``ttrobot experiment planners`` draws for a seed.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from ttrobot.config import load_config
from ttrobot.experiments.planners import reachable_targets
from ttrobot.planning.contact_ready import ContactReadyPlanner, PlanResult
from ttrobot.planning.planner import JointPlanner
from ttrobot.rng import make_rng


def _row(name: str, wall: np.ndarray, cpu: np.ndarray | None = None) -> str:
    w = np.asarray(wall) * 1e3
    out = f"{name:<34s} p50 {np.percentile(w, 50):8.3f} ms   p99 {np.percentile(w, 99):8.3f} ms   max {w.max():8.3f} ms"
    if cpu is not None:
        c = np.asarray(cpu) * 1e3
        out += f"   | cpu p50 {np.percentile(c, 50):7.3f} p99 {np.percentile(c, 99):7.3f} ms"
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--targets", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--planner", default=None)
    ap.add_argument("--torque", action="store_true",
                    help="also: the arm's own model's torque along every trajectory, for the configured acceleration limits and x1.25")
    args = ap.parse_args()
    cfg = load_config()
    crp = ContactReadyPlanner(cfg, planner=args.planner)
    rng = make_rng(args.seed)
    P, Qg, draws = reachable_targets(cfg, rng, args.targets, crp)
    seeds = rng.integers(1, 2**31 - 2, size=args.targets)
    q_ready = np.asarray(cfg.agent.ready_q_rad, float)
    print(f"{args.targets} reachable targets ({draws} drawn), planner {crp.joint_planner.planner_name}, "
          f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")

    # warm-up (imports, OMPL's first allocations)
    for p in P[:20]:
        crp.plan(q_ready, p, 1.0)

    ik_w, ik_c = [], []
    for p in P:
        t0, c0 = time.perf_counter(), time.thread_time()
        crp.ik(p, q_ready)
        ik_w.append(time.perf_counter() - t0)
        ik_c.append(time.thread_time() - c0)

    jp: JointPlanner = crp.joint_planner
    plan_w, plan_c, ok, states = [], [], 0, []
    for q_goal, s in zip(Qg, seeds):
        t0, c0 = time.perf_counter(), time.thread_time()
        out = jp.plan(q_ready, q_goal, cfg.planning.planning_time_s, int(s), goal_checked=True)
        plan_w.append(time.perf_counter() - t0)
        plan_c.append(time.thread_time() - c0)
        ok += out.ok
        states.append(out.states_checked)

    total, kinds, durations = [], {}, []
    step = {"ik": [], "plan": [], "timing": []}
    for p, s in zip(P, seeds):
        res = crp.plan(q_ready, p, 0.65, rng=np.random.default_rng(int(s)))
        kinds[res.kind] = kinds.get(res.kind, 0) + 1
        total.append(res.times.total_s)
        step["ik"].append(res.times.ik_s)
        step["plan"].append(res.times.plan_s)
        step["timing"].append(res.times.timing_s)
        if isinstance(res, PlanResult):
            durations.append(res.duration_s)

    print(_row("IK (analytic, collision-filtered)", np.array(ik_w), np.array(ik_c)))
    print(_row(f"{jp.planner_name} plan (checks + shortcut)", np.array(plan_w), np.array(plan_c)))
    print(f"{jp.planner_name} success rate {ok / len(Qg):.1%}; configurations checked per plan p50 {np.median(states):.0f}")
    print(_row("ContactReadyPlanner.plan: total", np.array(total)))
    for k, v in step.items():
        print(_row(f"  of which {k}", np.array(v)))
    print(f"outcomes (budget 0.65 s after launch, margin {cfg.planning.arrival_margin_s} s): {kinds}")
    if durations:
        d = np.array(durations)
        print(f"trajectory duration from the ready pose: p50 {np.median(d):.3f} s, max {d.max():.3f} s")

    # the collision model alone
    model = crp.collision
    one, batch = [], []
    for q in Qg[:300]:
        t0 = time.perf_counter()
        model.valid(q)
        one.append(time.perf_counter() - t0)
        Q = model.motion_states(q_ready, q)
        t0 = time.perf_counter()
        model.states_valid(Q)
        batch.append((time.perf_counter() - t0) / len(Q))
    print(_row("collision check, one configuration", np.array(one)))
    print(_row("collision check, per state of a motion", np.array(batch)))
    if args.torque:
        _torque_check(cfg, crp, Qg)


def _torque_check(cfg, crp: ContactReadyPlanner, Qg: np.ndarray) -> None:  # type: ignore[no-untyped-def]
    """Peak |tau| / tau_max per joint that inverse dynamics needs along the straight moves ready -> goal."""
    from ttrobot.planning.timing import time_parameterize
    from ttrobot.sim.world import World

    q_ready = np.asarray(cfg.agent.ready_q_rad, float)
    tau_max = cfg.arm.max_torque_n_m
    with World(cfg, with_arm=True) as w:
        arm = w.arm
        assert arm is not None
        for factor in (1.0, 1.25):
            a = crp.a_max * factor
            worst, durations = np.zeros(6), []
            for q_goal in Qg[:200]:
                tr = time_parameterize(np.array([q_ready, q_goal]), crp.v_max, a)
                durations.append(tr.duration_s)
                for t in np.linspace(0.0, tr.duration_s, 40):
                    q, qd, qdd = tr.sample(t)
                    worst = np.maximum(worst, np.abs(arm.inverse_dynamics(q, qd, qdd)) / tau_max)
            print(f"acceleration limits x{factor:.2f} {np.round(a, 1).tolist()} rad/s^2: peak |tau|/tau_max per joint "
                  f"{np.round(worst, 2).tolist()}, move duration max {max(durations):.3f} s")


if __name__ == "__main__":
    main()
