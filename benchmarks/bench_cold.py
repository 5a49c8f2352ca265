"""The decision's parts with hot caches and after the simulator has stepped: what play's own memory traffic costs them.

    python benchmarks/bench_cold.py [--episodes 100] [--models models] [--steps 0 10 100] [--config C.toml]

Plays ``--episodes`` whole-table episodes with :class:`ttrobot.agent.Player` and records every stage A guided search
(the ball and the target it was given) and every stage C search from stage A's action (its arguments and stage A's
entry). It then runs each recorded call again, three times, after ``N`` bare physics steps of the same world for
each ``N`` of ``--steps`` (0: back to back, the caches hot), and prints the CPU time's (``time.thread_time``)
p50 / p90 / p99 per part and ``N``. In play the parts run between the simulator's steps: their cost there lies
between the hot figure and the stepped ones. A robot whose world is not simulated on the controller's core pays the
hot figure.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--models", default="models")
    ap.add_argument("--config", default=None)
    ap.add_argument("--steps", type=int, nargs="+", default=[0, 10, 100])
    ap.add_argument("--seed0", type=int, default=20_000)
    args = ap.parse_args()

    from ttrobot.agent import Player
    from ttrobot.config import load_config, with_launcher
    from ttrobot.strike.aim import AimPlanner

    cfg = with_launcher(load_config(args.config), "whole_table")
    player = Player(cfg, Path(args.models))
    aimer = player.agent.aimer
    if not isinstance(aimer, AimPlanner) or aimer.guide is None:
        raise SystemExit(f"{args.models} has no aim planner with a guide: train one (`make run`) or pass --models")
    stage_a: list[tuple[np.ndarray, np.ndarray]] = []
    stage_c: list[tuple[tuple[Any, ...], dict[str, Any], dict[Any, Any]]] = []
    guided, try_aim = AimPlanner.guided, AimPlanner.try_aim

    def record_a(self: AimPlanner, ctx: np.ndarray, target: np.ndarray) -> Any:
        stage_a.append((ctx.copy(), target.copy()))
        return guided(self, ctx, target)

    def record_c(self: AimPlanner, *a: Any, **kw: Any) -> Any:
        if a[3:4] and a[3] is not None and self._chosen:  # stage C from stage A's entry (an offset held)
            stage_c.append((a, kw, {k: tuple(x.copy() for x in v) for k, v in self._chosen.items()}))
        return try_aim(self, *a, **kw)

    AimPlanner.guided, AimPlanner.try_aim = record_a, record_c  # type: ignore[method-assign]
    for seed in range(args.seed0, args.seed0 + args.episodes):
        player.play(seed)
    AimPlanner.guided, AimPlanner.try_aim = guided, try_aim  # type: ignore[method-assign]

    world = player.world

    def timed(call: Any, reset: Any, n_steps: int) -> float:
        ts = []
        for _ in range(3):
            reset()
            for _ in range(n_steps):
                world.step()
            t0 = time.thread_time_ns()
            call()
            ts.append(time.thread_time_ns() - t0)
        return float(np.median(ts)) / 1e3

    parts: dict[str, list[tuple[Any, Any]]] = {
        "stage A guided search": [(lambda c=c, t=t: aimer.guided(c, t), lambda: None) for c, t in stage_a],
        "stage C search": [(lambda a=a, kw=kw: aimer.try_aim(*a, **kw),
                            lambda ch=ch: (aimer._chosen.clear(), aimer._chosen.update(ch), setattr(aimer, "_v_in_key", None)))
                           for a, kw, ch in stage_c],
    }
    print(f"{args.episodes} episodes (whole table, models {args.models}): {len(stage_a)} stage A searches, "
          f"{len(stage_c)} stage C searches; CPU us, p50 / p90 / p99")
    print(f"{'part':<24}" + "".join(f"{f'after {n} steps':>22}" for n in args.steps))
    for name, calls in parts.items():
        for call, reset in calls[:3]:  # every compiled kernel loaded before the first timing
            reset()
            call()
        row = []
        for n in args.steps:
            x = np.array([timed(call, reset, n) for call, reset in calls])
            p50, p90, p99 = np.percentile(x, [50, 90, 99])
            row.append(f"{p50:6.0f} / {p90:4.0f} / {p99:4.0f}")
        print(f"{name:<24}" + "".join(f"{r:>22}" for r in row))


if __name__ == "__main__":
    main()
