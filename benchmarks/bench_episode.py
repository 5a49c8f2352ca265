"""Episode cost: a full agent episode against PyBullet alone stepping the same scene for the same simulated time.

Run: .venv/bin/python benchmarks/bench_episode.py [--episodes 60] [--models results/quick/models] [--profile]

Needs trained models (``make run`` or ``ttrobot reproduce``). One process, one core. For each seed,
side by side: (1) ``Player.play(seed)``, the whole episode (camera, agent, motor commands, drag,
contacts, scoring); (2) the same world with the same ball launched and the arm holding its ready pose,
stepped with bare ``pybullet.stepSimulation`` for as many steps as the episode took. The ratio of the
two is the per-step overhead of our Python on top of the physics (aim: <= 2).
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import time
from pathlib import Path

import numpy as np
import pybullet as pb

from ttrobot.agent import Player
from ttrobot.config import load_config
from ttrobot.rng import episode_streams, throw_seeds
from ttrobot.sim.launcher import Launcher


def bare_steps(player: Player, seed: int, n_steps: int) -> float:
    """Wall time (s) of ``n_steps`` bare physics steps of the same scene and ball."""
    w = player.world
    assert w.arm is not None
    p0, v0 = Launcher(player.cfg.launcher).sample(episode_streams(seed)[0])
    q = np.asarray(player.cfg.agent.ready_q_rad, float)
    w.arm.reset(q)
    w.arm.hold(q)
    w.launch_ball(p0, v0)
    c = w.client
    t0 = time.perf_counter()
    for _ in range(n_steps):
        pb.stepSimulation(physicsClientId=c)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--episodes", type=int, default=60)
    ap.add_argument("--models", type=Path, default=Path("results/quick/models"))
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--profile", action="store_true", help="also print the top of a cProfile of the episodes")
    a = ap.parse_args()
    cfg = load_config()
    player = Player(cfg, a.models)
    seeds = throw_seeds(a.seed, a.episodes)
    player.play(seeds[0])  # warm-up (first-use allocations, OMPL's first load)
    ep_ms, bare_ms, steps, ratio = [], [], [], []
    prof = cProfile.Profile() if a.profile else None
    for s in seeds:
        if prof is not None:
            prof.enable()
        t0 = time.perf_counter()
        player.play(s)
        dt_ep = time.perf_counter() - t0
        if prof is not None:
            prof.disable()
        n = player.world.step_count
        dt_bare = bare_steps(player, s, n)
        ep_ms.append(1e3 * dt_ep)
        bare_ms.append(1e3 * dt_bare)
        steps.append(n)
        ratio.append(dt_ep / dt_bare)
    player.close()
    e, b, r, st = np.array(ep_ms), np.array(bare_ms), np.array(ratio), np.array(steps)
    us_e, us_b = 1e3 * e / st, 1e3 * b / st
    print(f"{a.episodes} episodes, default world, one process; median {np.median(st):.0f} physics steps per episode")
    print(f"{'':34s} {'p50':>9s} {'p99':>9s}")
    print(f"{'agent episode (ms)':34s} {np.percentile(e, 50):9.1f} {np.percentile(e, 99):9.1f}")
    print(f"{'bare stepSimulation, same (ms)':34s} {np.percentile(b, 50):9.1f} {np.percentile(b, 99):9.1f}")
    print(f"{'agent episode per step (us)':34s} {np.percentile(us_e, 50):9.1f} {np.percentile(us_e, 99):9.1f}")
    print(f"{'bare step (us)':34s} {np.percentile(us_b, 50):9.1f} {np.percentile(us_b, 99):9.1f}")
    print(f"{'ratio episode / bare':34s} {np.percentile(r, 50):9.2f} {np.percentile(r, 99):9.2f}")
    print(f"ratio of totals: {e.sum() / b.sum():.2f}")
    if prof is not None:
        pstats.Stats(prof).sort_stats("tottime").print_stats(25)


if __name__ == "__main__":
    main()
