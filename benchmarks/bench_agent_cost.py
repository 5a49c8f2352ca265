"""The agent's own CPU per episode (our own harness): its estimator calls, the wait's ``_can_wait``, the corrections, the
decision's two stages and the whole ``control``, side by side with another source tree.

    python benchmarks/bench_agent_cost.py [--episodes 90] [--models /work/main/models] [--before /path/to/old/src]
                                          [--rounds 3] [--seed 900]

Plays full episodes of the default world with :class:`ttrobot.agent.Player` and times (``time.thread_time``: this
thread's CPU, without the waits of a shared machine) every call of the agent's methods named above, summed per
episode; then the estimator's calls one by one: a throw's first estimate (the robust start: its first call with enough
samples), the later ones, and the one each decision was made on. With ``--before SRC`` the episodes are played in
rounds alternating between that tree and this one, each round a fresh process per tree on the same seeds (so both see
the same machine load).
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

PARTS = (("estimate", "estimator calls (all)"), ("can_wait", "  _can_wait (wait's samples)"),
         ("correct", "  corrections (their estimate in)"), ("decide", "stage A (_decide)"), ("aim", "stage C (_aim)"),
         ("control", "agent.control, all"), ("episode", "episode (physics too)"))


def _child(args: argparse.Namespace) -> None:
    from ttrobot.agent import Player
    from ttrobot.config import load_config
    from ttrobot.rng import throw_seeds

    player = Player(load_config(None), Path(args.models))
    agent = player.agent
    acc: dict[str, float] = {}

    def timed(obj: Any, name: str, key: str) -> None:
        f = getattr(obj, name)

        def g(*a: Any, **k: Any) -> Any:
            c0 = time.thread_time()
            try:
                return f(*a, **k)
            finally:
                acc[key] = acc.get(key, 0.0) + time.thread_time() - c0
        setattr(obj, name, g)

    calls: dict[str, list[float]] = {"first": [], "later": [], "decision": []}
    est_f, need = agent.estimator.estimate, int(getattr(getattr(agent.estimator, "s", None), "min_samples", 2))
    seen = {"first": False, "last": 0.0}

    def estimate(samples: Any, *a: Any, **k: Any) -> Any:
        c0 = time.thread_time()
        try:
            return est_f(samples, *a, **k)
        finally:
            dt = time.thread_time() - c0
            acc["estimate"] = acc.get("estimate", 0.0) + dt
            if len(samples) >= need:
                calls["later" if seen["first"] else "first"].append(1e3 * dt)
                seen["first"], seen["last"] = True, 1e3 * dt
    agent.estimator.estimate = estimate  # type: ignore[method-assign]
    decide = agent._decide

    def decided(*a: Any, **k: Any) -> Any:
        calls["decision"].append(seen["last"])
        return decide(*a, **k)
    agent._decide = decided  # type: ignore[method-assign]
    for name, key in (("_can_wait", "can_wait"), ("_correct", "correct"), ("control", "control"), ("_decide", "decide"),
                      ("_aim", "aim")):
        timed(agent, name, key)
    seeds = throw_seeds(args.seed0, args.episodes)
    player.play(seeds[0])  # first-use costs outside the figures
    for v in calls.values():
        v.clear()
    rows = []
    for s in seeds:
        acc.clear()
        seen["first"] = False
        c0 = time.thread_time()
        player.play(s)
        rows.append({**{k: 1e3 * v for k, v in acc.items()}, "episode": 1e3 * (time.thread_time() - c0),
                     "steps": player.world.step_count})
    player.close()
    print(json.dumps({"episodes": rows, "calls": calls}))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=90)
    ap.add_argument("--models", default="models")
    ap.add_argument("--before", type=Path, default=None, help="a src folder of the version to compare with")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--seed", type=int, default=900)
    ap.add_argument("--seed0", type=int, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.seed0 is not None:
        _child(args)
        return
    variants: list[tuple[str, Path | None]] = ([("before", args.before)] if args.before else []) + [("after", None)]
    rows: dict[str, list[dict[str, float]]] = {v: [] for v, _ in variants}
    calls: dict[str, dict[str, list[float]]] = {v: {"first": [], "later": [], "decision": []} for v, _ in variants}
    per = max(1, args.episodes // args.rounds)
    load = [os.getloadavg()[0]]
    for r in range(args.rounds):
        for name, src in (variants if r % 2 == 0 else variants[::-1]):  # alternate who goes first
            env = dict(os.environ)
            if src is not None:
                env["PYTHONPATH"] = str(src) + os.pathsep + env.get("PYTHONPATH", "")
            cmd = [sys.executable, __file__, "--episodes", str(per), "--models", args.models, "--seed0", str(args.seed + r)]
            out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True).stdout
            got = json.loads(out.strip().splitlines()[-1])
            rows[name] += got["episodes"]
            for key, v in got["calls"].items():
                calls[name][key] += v
        load.append(os.getloadavg()[0])
    print(f"{per * args.rounds} episodes per tree (default world, models {args.models}), load average "
          f"{min(load):.1f}-{max(load):.1f} on {os.cpu_count()} cores; CPU ms per episode, median / mean / p99")
    print(f"{'':36s}" + "".join(f"{n:>24s}" for n, _ in variants))
    for key, label in PARTS:
        cells = []
        for name, _ in variants:
            v = np.array([x.get(key, 0.0) for x in rows[name]])
            cells.append(f"{np.median(v):6.2f} /{v.mean():6.2f} /{np.percentile(v, 99):6.2f}")
        print(f"{label:36s}" + "".join(f"{c:>24s}" for c in cells))
    cells = []
    for name, _ in variants:
        us = np.array([1e3 * x.get("control", 0.0) / x["steps"] for x in rows[name]])
        cells.append(f"{np.median(us):6.2f} /{us.mean():6.2f} /{np.percentile(us, 99):6.2f}")
    print(f"{'agent.control per physics step (us)':36s}" + "".join(f"{c:>24s}" for c in cells))
    print("one estimator call (ms of CPU), p50 / p99 / max (calls with enough samples to estimate)")
    for key, label in (("first", "  a throw's first (the start)"), ("later", "  the later ones"),
                       ("decision", "  the one a decision was made on")):
        cells = []
        for name, _ in variants:
            v = np.array(calls[name][key] or [np.nan])
            cells.append(f"{np.median(v):5.3f} /{np.percentile(v, 99):6.3f} /{v.max():6.3f}")
        print(f"{label:36s}" + "".join(f"{c:>24s}" for c in cells))


if __name__ == "__main__":
    main()
