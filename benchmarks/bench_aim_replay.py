"""The aim planner's search on recorded decisions (our own harness): its CPU time, and whether another tree decides alike.

    python benchmarks/bench_aim_replay.py [--episodes 100] [--launcher whole_table] [--models /work/main/models]
                                          [--before /path/to/old/src] [--rounds 3]

Plays ``--episodes`` full episodes with :class:`ttrobot.agent.Player` (this tree) and records every call the agent
makes to its aim planner (stage A's ``aims`` with the actions it drew, stage C's ``try_aim``) with the answers. Then
replays the calls in order, in a fresh process per tree and round (alternating which goes first, so both see the
same machine load), timing each with ``time.thread_time``, and compares each answer with the recorded one: the
largest difference of a chosen action (yaw, tilt, omega) and of a predicted landing. Without ``--before`` only this
tree is replayed (its answers are then its own: differences 0).
"""

from __future__ import annotations

import argparse
import json
import os
import pickle
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np


def _record(args: argparse.Namespace, out: Path) -> None:
    from ttrobot.agent import Player
    from ttrobot.config import load_config, with_launcher

    player = Player(with_launcher(load_config(None), args.launcher), Path(args.models))
    ap = player.agent.aimer
    calls: list[dict[str, Any]] = []
    aims0, try0 = ap.aims, ap.try_aim

    def aims(*a: Any, **k: Any) -> Any:
        got = aims0(*a, **k)
        rec: dict[str, Any] = {"kind": "aims", "a": a, "k": k, "out": []}
        calls.append(rec)
        if not hasattr(got, "__next__"):
            return got

        def gen() -> Any:
            for x in got:
                rec["out"].append(x)
                yield x
        return gen()

    def try_aim(*a: Any, **k: Any) -> Any:
        got = try0(*a, **k)
        calls.append({"kind": "try_aim", "a": a, "k": k, "out": [got]})
        return got
    ap.aims, ap.try_aim = aims, try_aim
    for seed in range(args.seed0, args.seed0 + args.episodes):
        calls.append({"kind": "episode"})
        player.play(seed)
    player.close()
    out.write_bytes(pickle.dumps(calls))


def _replay(args: argparse.Namespace) -> None:
    from ttrobot.config import load_config, with_launcher
    from ttrobot.strike.aim import AimPlanner

    cfg = with_launcher(load_config(None), args.launcher)
    calls = pickle.loads(Path(args.calls).read_bytes())
    warm = AimPlanner.load(Path(args.models) / "aim", cfg)  # the compiled kernels loaded before timing
    for c in calls[:20]:  # stage A's and stage C's kernels (stage C's held-orientation IK among them)
        w = warm.aims(*c["a"], **c["k"]) if c["kind"] == "aims" else warm.try_aim(*c["a"], **c["k"]) \
            if c["kind"] == "try_aim" else None
        if w is not None and hasattr(w, "__next__"):
            next(w, None)
    ap = AimPlanner.load(Path(args.models) / "aim", cfg)
    per_ep: list[float] = []
    times: dict[str, list[float]] = {"aims": [], "try_aim": []}
    d_act, d_pred = 0.0, 0.0
    for c in calls:
        if c["kind"] == "episode":
            per_ep.append(0.0)
            continue
        c0 = time.thread_time()
        if c["kind"] == "aims":
            it = ap.aims(*c["a"], **c["k"])
            got = [next(it) for _ in c["out"]] if hasattr(it, "__next__") else []
        else:
            got = [ap.try_aim(*c["a"], **c["k"])]
        dt = 1e3 * (time.thread_time() - c0)
        per_ep[-1] += dt
        times[c["kind"]].append(dt)
        for x, y in zip(got, c["out"]):
            if hasattr(x, "yaw_rad") and hasattr(y, "yaw_rad"):
                d_act = max(d_act, abs(x.yaw_rad - y.yaw_rad), abs(x.tilt_rad - y.tilt_rad),
                            float(np.max(np.abs(x.omega_rad_s - y.omega_rad_s))))
                d_pred = max(d_pred, float(np.max(np.abs(x.predicted_pL_m - y.predicted_pL_m))))
            elif type(x) is not type(y):
                d_act = float("inf")
    print(json.dumps({"episode": [v for v in per_ep if v > 0.0], **times, "d_action": d_act, "d_pred_m": d_pred}))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--launcher", default="whole_table", choices=("ranges", "whole_table"))
    ap.add_argument("--models", default="models")
    ap.add_argument("--before", type=Path, default=None, help="a src folder of the version to compare with")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--seed0", type=int, default=30_000)
    ap.add_argument("--calls", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.calls:
        _replay(args)
        return
    with tempfile.TemporaryDirectory() as tmp:
        calls = Path(tmp) / "calls.pkl"
        _record(args, calls)
        variants: list[tuple[str, Path | None]] = ([("before", args.before)] if args.before else []) + [("after", None)]
        rows: dict[str, list[dict[str, Any]]] = {v: [] for v, _ in variants}
        load = [os.getloadavg()[0]]
        for r in range(args.rounds):
            for name, src in (variants if r % 2 == 0 else variants[::-1]):
                env = dict(os.environ)
                if src is not None:
                    env["PYTHONPATH"] = str(src) + os.pathsep + env.get("PYTHONPATH", "")
                cmd = [sys.executable, __file__, "--calls", str(calls), "--launcher", args.launcher, "--models", args.models]
                out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True).stdout
                rows[name].append(json.loads(out.strip().splitlines()[-1]))
            load.append(os.getloadavg()[0])
    print(f"{args.episodes} episodes ({args.launcher}, models {args.models}) recorded with this tree, replayed "
          f"{args.rounds} rounds per tree; load average {min(load):.1f}-{max(load):.1f} on {os.cpu_count()} cores; "
          "CPU ms, p50 / p99 over all rounds")
    print(f"{'':36s}" + "".join(f"{n:>20s}" for n, _ in variants))
    for key, label in (("episode", "aim planner per decision (A + C)"), ("aims", "stage A search (aims + its draws)"),
                       ("try_aim", "stage C (try_aim)")):
        cells = []
        for name, _ in variants:
            v = np.concatenate([np.asarray(r[key], float) for r in rows[name]])
            cells.append(f"{np.percentile(v, 50):6.3f} / {np.percentile(v, 99):6.3f}" if len(v) else "-")
        print(f"{label:36s}" + "".join(f"{c:>20s}" for c in cells))
    for name, _ in variants:
        print(f"{name}: largest difference from the recorded answers: action {max(r['d_action'] for r in rows[name]):.3g}, "
              f"predicted landing {max(r['d_pred_m'] for r in rows[name]):.3g} m")


if __name__ == "__main__":
    main()
