"""Our own measurement of what stage A's guard counts: each unit's CPU time in play, and RRT-Connect's work per solve.

    python benchmarks/bench_stage_a.py [--config noisy2.toml] [--throws 300] [--seed 7] [--models models]
                                       [--solves 1000]

Stage A's guard (``Agent._spent``) charges counted work, not a clock: ``[agent] decision_base_cost_s`` per decision,
``decision_plan_cost_s`` per contact-ready plan, ``decision_aim_cost_s`` per aim search. This plays ``--throws``
episodes with :class:`ttrobot.agent.Player` (as ``evaluate`` does) and measures each unit's CPU time (the thread's,
``time.thread_time``) by wrapping the methods that make it: a plan (``Agent._cr_plan``: IK, straight motion or
OMPL, timing) with the blade's point (``Agent._blade``, one per plan at stage A), an aim search (``aims`` and the
faces drawn from it), the estimate the decision used; and each decision's CPU against its counts (plans, searches),
with the least-squares fit of the one on the others. Prints p50 / p90 / p99 of each, to choose the charges from.

With ``--solves N``: RRT-Connect (the agent's planner, the straight motion not tried first) between N pairs of
strike-window poses: configurations checked and CPU per solve, for ``[planning] max_states_checked``.
"""

from __future__ import annotations

import argparse
import os
import time
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np


def _row(name: str, values_s: list[float]) -> str:
    v = 1e3 * np.asarray(values_s, float)
    return (f"{name:<34s} n {len(v):5d}   p50 {np.percentile(v, 50):6.3f}   p90 {np.percentile(v, 90):6.3f}   "
            f"p99 {np.percentile(v, 99):6.3f}   max {v.max():6.3f} ms")


def units(args: argparse.Namespace) -> None:
    from ttrobot.agent import Agent, Player
    from ttrobot.config import load_config
    from ttrobot.rng import throw_seeds

    cfg = load_config(args.config)
    log: dict[str, list[Any]] = {"plan": [], "blade": [], "aim": [], "estimate": [], "decision": []}
    count = {"plans": 0, "aims": 0}
    cr_plan, decide, blade = Agent._cr_plan, Agent._decide, Agent._blade

    def timed_plan(self: Agent, *a: Any, **k: Any) -> Any:
        c = time.thread_time()
        out = cr_plan(self, *a, **k)
        log["plan"].append(time.thread_time() - c)
        count["plans"] += 1
        return out

    def timed_blade(self: Agent, *a: Any, **k: Any) -> Any:
        c = time.thread_time()
        out = blade(self, *a, **k)
        if self.stage_name == "A":
            log["blade"].append(time.thread_time() - c)
        return out

    def timed_decide(self: Agent, t_s: float, samples: Any, q: Any, est: Any = None, estimate_s: float = 0.0,
                     estimate_cpu_s: float = 0.0) -> None:
        count["plans"] = count["aims"] = 0
        c = time.thread_time()
        decide(self, t_s, samples, q, est, estimate_s, estimate_cpu_s)
        if estimate_cpu_s:
            log["estimate"].append(estimate_cpu_s)
        log["decision"].append((time.thread_time() - c + estimate_cpu_s, count["plans"], count["aims"]))

    Agent._cr_plan, Agent._decide, Agent._blade = timed_plan, timed_decide, timed_blade  # type: ignore[method-assign]
    player = Player(cfg, Path(args.models))
    aimer = player.agent.aimer
    if aimer is not None:
        search = aimer.aims

        def timed_aims(*a: Any, **k: Any) -> Any:
            c = time.thread_time()
            out = search(*a, **k)
            spent = [time.thread_time() - c]
            count["aims"] += 1
            if not hasattr(out, "__next__"):
                log["aim"].append(spent[0])
                return out

            def faces() -> Any:  # each face drawn: its refinement, counted in this search
                try:
                    while True:
                        c = time.thread_time()
                        try:
                            face = next(out)
                        finally:
                            spent[0] += time.thread_time() - c
                        yield face
                except StopIteration:
                    return
                finally:
                    log["aim"].append(spent[0])

            return faces()

        aimer.aims = timed_aims  # type: ignore[method-assign]
    try:
        for s in throw_seeds(args.seed, args.throws):
            player.play(int(s))
    finally:
        player.close()
    print(f"{args.throws} episodes of seed {args.seed} ({args.config or 'paper.toml'}), load average "
          f"{os.getloadavg()[0]:.2f} on {os.cpu_count()} cores; CPU time per unit of stage A:")
    print(_row("contact-ready plan", log["plan"]))
    print(_row("  its blade point", log["blade"]))
    print(_row("aim search (its faces drawn)", log["aim"]))
    print(_row("estimate (tracking: the decision's)", log["estimate"] or [0.0]))
    D = np.array(log["decision"], float)
    X = np.c_[np.ones(len(D)), D[:, 1], D[:, 2]]
    coef = np.linalg.lstsq(X, D[:, 0], rcond=None)[0] * 1e3
    print(f"decision CPU ~ {coef[0]:.2f} + {coef[1]:.2f} x plans + {coef[2]:.2f} x searches ms (least squares)")
    for p, a in sorted(Counter((int(p), int(a)) for _, p, a in D)):
        v = D[(D[:, 1] == p) & (D[:, 2] == a), 0]
        print(_row(f"  decisions of {p} plans, {a} searches", list(v)))


def solves(args: argparse.Namespace) -> None:
    from ttrobot.config import load_config
    from ttrobot.experiments.planners import reachable_targets
    from ttrobot.planning.contact_ready import ContactReadyPlanner
    from ttrobot.planning.planner import JointPlanner
    from ttrobot.rng import make_rng

    cfg = load_config(args.config)
    crp = ContactReadyPlanner(cfg)
    rng = make_rng(args.seed)
    _, Qg, _ = reachable_targets(cfg, rng, args.solves, crp)
    jp = JointPlanner(crp.collision, crp.kin.lower_rad, crp.kin.upper_rad, cfg.planning.planner,
                      range_rad=cfg.planning.range_rad, quiet=True)  # no cap, no straight motion first
    q_ready = np.asarray(cfg.agent.ready_q_rad, float)
    for q in Qg[:10]:  # warm-up
        jp.plan(q_ready, q, cfg.planning.planning_time_s, 1, goal_checked=True)
    states, cpu, ok = [], [], 0
    for i, q in enumerate(Qg):
        for q0 in (q_ready, Qg[(7 * i + 3) % len(Qg)]):  # from the ready pose, and from another window pose
            c = time.thread_time()
            out = jp.plan(q0, q, cfg.planning.planning_time_s, int(rng.integers(1, 2**30)), goal_checked=True)
            cpu.append(time.thread_time() - c)
            states.append(out.states_checked)
            ok += out.ok
    st = np.array(states)
    print(f"{jp.planner_name}, {len(st)} solves ({ok} found a path), configurations checked per solve: p50 "
          f"{np.percentile(st, 50):.0f}, p99 {np.percentile(st, 99):.0f}, max {st.max()}")
    print(_row("CPU per solve", cpu))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default=None)
    ap.add_argument("--models", default="models")
    ap.add_argument("--throws", type=int, default=300)
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--solves", type=int, default=0)
    args = ap.parse_args()
    if args.throws > 0:
        units(args)
    if args.solves > 0:
        solves(args)


if __name__ == "__main__":
    main()
