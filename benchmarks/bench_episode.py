"""Episode cost: a full agent episode against PyBullet alone stepping the same scene for the same simulated time.

Run: .venv/bin/python benchmarks/bench_episode.py [--episodes 60] [--models models] [--profile]

Needs trained models (``make run`` or ``ttrobot reproduce``). One process, one core. For each seed,
side by side: (1) ``Player.play(seed)``, the whole episode (camera, agent, motor commands, drag,
contacts, scoring); (2) the same world with the same ball launched and the arm holding its ready pose,
stepped with bare ``pybullet.stepSimulation`` for as many steps as the episode took. The ratio of the
two is the per-step overhead of our Python on top of the physics (aim: <= 2).
"""

from __future__ import annotations

import argparse
import cProfile
import os
import pstats
import time
from pathlib import Path

import numpy as np
import pybullet as pb

from ttrobot.agent import Player
from ttrobot.config import load_config
from ttrobot.rng import episode_streams, throw_seeds
from ttrobot.sim.launcher import Launcher


def bare_steps(player: Player, seed: int, n_steps: int) -> tuple[float, float]:
    """Wall and CPU time (s) of ``n_steps`` bare physics steps of the same scene and ball."""
    w = player.world
    assert w.arm is not None
    p0, v0, w0 = Launcher(player.cfg).sample(episode_streams(seed)[0])
    q = np.asarray(player.cfg.agent.ready_q_rad, float)
    w.arm.reset(q)
    w.arm.hold(q)
    w.launch_ball(p0, v0, w0)
    c = w.client
    t0, c0 = time.perf_counter(), time.thread_time()
    for _ in range(n_steps):
        pb.stepSimulation(physicsClientId=c)
    return time.perf_counter() - t0, time.thread_time() - c0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--episodes", type=int, default=60)
    ap.add_argument("--models", type=Path, default=Path("models"))
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--profile", action="store_true", help="also print the top of a cProfile of the episodes")
    ap.add_argument("--estimator", choices=["paper", "tracking"], default=None,
                    help="the agent's striking point estimator (default: the config's [agent] estimator)")
    a = ap.parse_args()
    cfg = load_config()
    player = Player(cfg, a.models, estimator=a.estimator)
    seeds = throw_seeds(a.seed, a.episodes)
    player.play(seeds[0])  # warm-up (first-use allocations, OMPL's first load)
    ep_ms, bare_ms, steps, ratio, ratio_cpu, ep_cpu_ms, bare_cpu_ms = [], [], [], [], [], [], []
    prof = cProfile.Profile() if a.profile else None
    for s in seeds:
        if prof is not None:
            prof.enable()
        t0, c0 = time.perf_counter(), time.thread_time()
        player.play(s)
        dt_ep, cpu_ep = time.perf_counter() - t0, time.thread_time() - c0
        if prof is not None:
            prof.disable()
        n = player.world.step_count
        dt_bare, cpu_bare = bare_steps(player, s, n)
        ep_ms.append(1e3 * dt_ep)
        bare_ms.append(1e3 * dt_bare)
        ep_cpu_ms.append(1e3 * cpu_ep)
        bare_cpu_ms.append(1e3 * cpu_bare)
        steps.append(n)
        ratio.append(dt_ep / dt_bare)
        ratio_cpu.append(cpu_ep / cpu_bare)
    player.close()
    e, b, r, st = np.array(ep_ms), np.array(bare_ms), np.array(ratio), np.array(steps)
    us_e, us_b = 1e3 * e / st, 1e3 * b / st
    ec, bc, rc = np.array(ep_cpu_ms), np.array(bare_cpu_ms), np.array(ratio_cpu)
    print(f"{a.episodes} episodes, default world, {player.estimator_name} estimator, one process; "
          f"median {np.median(st):.0f} physics steps per episode; "
          f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    print("wall time (perf_counter) and, beside it, this thread's CPU time (thread_time: without the waits of a shared machine)")
    ucpu_e, ucpu_b = 1e3 * ec / st, 1e3 * bc / st
    print(f"{'':34s} {'wall p50':>9s} {'wall p99':>9s} {'cpu p50':>9s} {'cpu p99':>9s}")

    def row(name: str, w: np.ndarray, c: np.ndarray, fmt: str = "9.1f") -> None:
        print(f"{name:34s} {np.percentile(w, 50):{fmt}} {np.percentile(w, 99):{fmt}} {np.percentile(c, 50):{fmt}} "
              f"{np.percentile(c, 99):{fmt}}")

    row("agent episode (ms)", e, ec)
    row("bare stepSimulation, same (ms)", b, bc)
    row("agent episode per step (us)", us_e, ucpu_e)
    row("bare step (us)", us_b, ucpu_b)
    row("ratio episode / bare", r, rc, "9.2f")
    print(f"ratio of totals: wall {e.sum() / b.sum():.2f}, cpu {ec.sum() / bc.sum():.2f}")
    if prof is not None:
        pstats.Stats(prof).sort_stats("tottime").print_stats(25)


if __name__ == "__main__":
    main()
