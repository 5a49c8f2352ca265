"""The agent's decision in play, part by part (thread CPU time), and side by side with another source tree.

    python benchmarks/bench_decision.py [--episodes 60] [--launcher ranges] [--models /tmp/fc5/models/paper]
                                        [--estimator tracking] [--before /path/to/old/src] [--rounds 3]

Plays full episodes with :class:`ttrobot.agent.Player` (the agent as ``evaluate`` runs it) and times, in each
episode, the decision's parts by wrapping the methods that make them: the estimate the decision used, stage A's
plan (the aim search, the IK tries, the straight motion or RRT-Connect, the timing; ``Agent._plan_with_aim``),
the IK calls inside it, and stage C's strike velocity (``try_plan``); plus the agent's own ``decision_total`` (wall)
and ``decision_total_cpu``. CPU time (``time.thread_time``) is the measuring thread's: on a machine shared with
other jobs the wall time also counts waiting for a core.

With ``--before SRC`` (a ``src`` folder of another version, e.g. ``git archive <commit> src | tar -x -C /tmp/old``),
the episodes are played in rounds alternating between that tree and this one, each round in a fresh process for
each (so both see the same machine load), and the table shows both side by side: medians and p99.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

PARTS = ("estimate", "plan_A", "aim_A", "ik_A", "strike_C", "decision_cpu", "decision_less_aim", "decision_wall")


def _child(args: argparse.Namespace) -> None:
    """Play the episodes and print one JSON line of per-episode part times (ms)."""
    from ttrobot.agent import Player
    from ttrobot.config import load_config, with_launcher
    from ttrobot.planning.contact_ready import ContactReadyPlanner

    cfg = with_launcher(load_config(args.config), args.launcher)
    player = Player(cfg, Path(args.models), estimator=args.estimator)
    agent = player.agent
    cur: dict[str, float] = {}
    state = {"in_plan": False, "last_estimate": 0.0}

    def timed(obj: Any, name: str, key: str | None, *, flag: str | None = None) -> None:
        f = getattr(obj, name)

        def g(*a: Any, **k: Any) -> Any:
            c0 = time.thread_time()
            if flag:
                state[flag] = True
            try:
                return f(*a, **k)
            finally:
                if flag:
                    state[flag] = False
                dt = 1e3 * (time.thread_time() - c0)
                if key == "estimate":
                    state["last_estimate"] = dt
                elif key == "ik_A":
                    if state["in_plan"]:
                        cur["ik_A"] = cur.get("ik_A", 0.0) + dt
                elif key is not None:
                    cur[key] = cur.get(key, 0.0) + dt
        setattr(obj, name, g)

    timed(agent.estimator, "estimate", "estimate")
    aimer = getattr(agent, "aimer", None) or (agent.strike_planner if getattr(agent.strike_planner, "aims", None) else None)
    if aimer is not None:  # the aim planner's share of stage A: its search and each orientation the agent draws from it
        aims = aimer.aims

        def aims_timed(*a: Any, **k: Any) -> Any:
            c0 = time.thread_time()
            out = aims(*a, **k)
            if state["in_plan"]:
                cur["aim_A"] = cur.get("aim_A", 0.0) + 1e3 * (time.thread_time() - c0)
            if not hasattr(out, "__next__"):
                return out

            def gen() -> Any:
                while True:
                    c1 = time.thread_time()
                    try:
                        x = next(out)
                    except StopIteration:
                        return
                    finally:
                        if state["in_plan"]:
                            cur["aim_A"] = cur.get("aim_A", 0.0) + 1e3 * (time.thread_time() - c1)
                    yield x
            return gen()
        aimer.aims = aims_timed
    timed(agent, "_plan_with_aim", "plan_A", flag="in_plan")
    timed(agent.strike_planner, "try_plan", "strike_C")
    timed(ContactReadyPlanner, "ik", "ik_A")
    decide = agent._decide

    def decide_wrapped(*a: Any, **k: Any) -> Any:
        out = decide(*a, **k)
        cur["estimate"] = float(state["last_estimate"])  # the estimate the decision was made from (made inside or before)
        return out
    agent._decide = decide_wrapped  # type: ignore[method-assign]
    rows = []
    for seed in range(args.seed0, args.seed0 + args.episodes):
        cur.clear()
        player.play(seed)
        tm = agent.record()["timings_ms"]
        if "decision_total_cpu" not in tm or "plan_A" not in cur:
            continue  # refused before planning: no decision to time
        rows.append({**cur, "decision_cpu": tm["decision_total_cpu"], "decision_wall": tm["decision_total"],
                     "decision_less_aim": tm["decision_total_cpu"] - cur.get("aim_A", 0.0) - cur.get("strike_C", 0.0)})
    player.close()
    print(json.dumps(rows))


def _run(src: Path | None, args: argparse.Namespace, seed0: int, n: int) -> list[dict[str, float]]:
    env = dict(os.environ)
    if src is not None:
        env["PYTHONPATH"] = str(src) + os.pathsep + env.get("PYTHONPATH", "")
    cmd = [sys.executable, __file__, "--child", "--episodes", str(n), "--seed0", str(seed0), "--launcher", args.launcher,
           "--models", args.models, "--estimator", args.estimator] + (["--config", args.config] if args.config else [])
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def _stat(rows: list[dict[str, float]], key: str) -> str:
    v = np.array([r.get(key, 0.0) for r in rows])
    return f"{np.percentile(v, 50):6.3f} / {np.percentile(v, 99):6.3f}" if len(v) else "   -   /   -   "


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=60)
    ap.add_argument("--launcher", default="ranges", choices=("ranges", "whole_table"))
    ap.add_argument("--models", default="models/paper")
    ap.add_argument("--estimator", default="tracking", choices=("paper", "tracking"))
    ap.add_argument("--config", default=None)
    ap.add_argument("--before", type=Path, default=None, help="a src folder of the version to compare with")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--seed0", type=int, default=10_000)
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        _child(args)
        return
    variants: list[tuple[str, Path | None]] = ([("before", args.before)] if args.before else []) + [("after", None)]
    rows: dict[str, list[dict[str, float]]] = {v: [] for v, _ in variants}
    load = [os.getloadavg()[0]]
    per = max(1, args.episodes // args.rounds)
    for r in range(args.rounds):
        for name, src in (variants if r % 2 == 0 else variants[::-1]):  # alternate who goes first
            rows[name] += _run(src, args, args.seed0 + r * per, per)
        load.append(os.getloadavg()[0])
    print(f"{per * args.rounds} episodes ({args.launcher}, {args.estimator} estimator, models {args.models}), "
          f"load average {min(load):.1f}-{max(load):.1f} on {os.cpu_count()} cores; ms, p50 / p99")
    head = f"{'part':<44s}" + "".join(f"{n:>20s}" for n, _ in variants)
    print(head)
    labels = {"estimate": "estimate the decision used (CPU)", "plan_A": "stage A plan: aim search, IK, motion (CPU)",
              "aim_A": "  of it the aim planner's search (CPU)", "ik_A": "  of it IK (CPU)",
              "strike_C": "stage C strike velocity (CPU)", "decision_cpu": "decision_total_cpu (the agent's)",
              "decision_less_aim": "  less the aim planner (A's search, C) (CPU)",
              "decision_wall": "decision_total, wall (the agent's)"}
    for k in PARTS:
        print(f"{labels[k]:<44s}" + "".join(f"{_stat(rows[n], k):>20s}" for n, _ in variants))
    print("decisions timed: " + ", ".join(f"{n} {len(rows[n])}" for n, _ in variants))


if __name__ == "__main__":
    main()
