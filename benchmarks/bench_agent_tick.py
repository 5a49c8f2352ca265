"""The agent's own CPU per control tick, by stage (our own harness): ``Agent.control`` timed around each call, its heavy
calls (the decision, the corrections, stage C, the return's plan) apart, and the estimator's share of those apart.

    python benchmarks/bench_agent_tick.py [--episodes 30] [--models models] [--seed 7]

Plays full episodes of the default world with :class:`ttrobot.agent.Player` (one warm-up first) and times with
``time.thread_time`` (this thread's CPU). Per stage at the tick's start (``D swing``: the hitting controller swinging or
braking): the ticks, the CPU a tick less its heavy calls ("own"), the part of that in the controller's torques, and the
own CPU per physics step. Run it with another tree first on ``PYTHONPATH`` to compare (alternate the runs).
"""

from __future__ import annotations

import argparse
import time
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ttrobot import agent as agent_module
from ttrobot.agent import Agent, Player
from ttrobot.config import load_config
from ttrobot.control.hitting import HittingController
from ttrobot.control.tracking import TrajectoryTracker
from ttrobot.rng import throw_seeds

HEAVY = ("_maybe_decide", "_decide", "_correct", "_aim", "_go_back")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--episodes", type=int, default=30)
    ap.add_argument("--models", type=Path, default=Path("models"))
    ap.add_argument("--seed", type=int, default=7)
    a = ap.parse_args()
    tt = time.thread_time
    acc = {"heavy": 0.0, "torque": 0.0, "estimator": 0.0}
    part: dict[str, float] = defaultdict(float)
    depth = [0]

    def heavy(f: Callable[..., Any], name: str) -> Callable[..., Any]:
        def g(*args: Any, **kw: Any) -> Any:
            c0, e0 = tt(), acc["estimator"]
            depth[0] += 1
            try:
                return f(*args, **kw)
            finally:
                depth[0] -= 1
                c = tt() - c0
                part[name] += c - (acc["estimator"] - e0)
                if depth[0] == 0:
                    acc["heavy"] += c
        return g

    def counted(f: Callable[..., Any], key: str) -> Callable[..., Any]:
        def g(*args: Any, **kw: Any) -> Any:
            c0 = tt()
            try:
                return f(*args, **kw)
            finally:
                acc[key] += tt() - c0
        return g

    for n in HEAVY:
        setattr(Agent, n, heavy(getattr(Agent, n), n))
    agent_module._HANDLERS.update({k: getattr(Agent, v.__name__) for k, v in agent_module._HANDLERS.items()})
    Agent._can_wait = counted(Agent._can_wait, "estimator")  # type: ignore[method-assign]
    TrajectoryTracker.torque = counted(TrajectoryTracker.torque, "torque")  # type: ignore[method-assign]
    HittingController.torques = counted(HittingController.torques, "torque")  # type: ignore[method-assign]
    stats: dict[str, list[float]] = defaultdict(lambda: [0, 0.0, 0.0])
    control = Agent.control

    def timed_control(self: Agent, t_s: float, samples: Any, joints: Any) -> Any:
        st = str(self.stage_name)
        h0, q0, c0 = acc["heavy"], acc["torque"], tt()
        out = control(self, t_s, samples, joints)
        c = tt() - c0
        if st == "D" and self.hitting.phase in ("swing", "brake"):
            st = "D swing"
        x = stats[st]
        x[0] += 1
        x[1] += c - (acc["heavy"] - h0)
        x[2] += acc["torque"] - q0
        return out

    Agent.control = timed_control  # type: ignore[method-assign]
    player = Player(load_config(), a.models)
    player.agent.estimator.estimate = counted(player.agent.estimator.estimate, "estimator")  # type: ignore[method-assign]
    player.play(a.seed)  # warm-up
    stats.clear()
    part.clear()
    for k in acc:
        acc[k] = 0.0
    steps = 0
    for s in throw_seeds(a.seed, a.episodes):
        player.play(s)
        steps += player.world.step_count
    player.close()
    ticks = sum(int(v[0]) for v in stats.values())
    print(f"{a.episodes} episodes, {steps} physics steps, {ticks} ticks (CPU, thread_time; the timers' own ~0.8 us a tick in)")
    print(f"{'stage':10s}{'ticks':>7s}{'own us/tick':>13s}{'of it torques':>15s}{'own us/step':>13s}")
    for k, (n, own, tq) in sorted(stats.items()):
        print(f"{k:10s}{int(n):7d}{1e6 * own / n:13.2f}{1e6 * tq / n:15.2f}{1e6 * own / steps:13.2f}")
    own = sum(v[1] for v in stats.values())
    print(f"ticks' own: {1e6 * own / steps:.2f} us a step; heavy calls {1e6 * acc['heavy'] / steps:.2f}, of which the "
          f"estimator and _can_wait {1e6 * acc['estimator'] / steps:.2f}")
    print("heavy calls less the estimator, us a step (_maybe_decide includes _decide): "
          + ", ".join(f"{k} {1e6 * v / steps:.2f}" for k, v in part.items()))


if __name__ == "__main__":
    main()
