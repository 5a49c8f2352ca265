"""Gymnasium env throughput: env steps per second (one physics step each), side by side with run_episode's loop.

Run: .venv/bin/python benchmarks/bench_env.py [--episodes N] [--models models]
One process. Three rows on the same throw seeds: the env with zero torques (a limp arm: the cost of the
env's own stepping), the env driven by the paper's agent as a scripted policy, and `evaluate`'s
`Player.play` (run_episode) with the same agent. Per-episode wall times: median and p99.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from ttrobot.config import load_config
from ttrobot.rng import throw_seeds


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--episodes", type=int, default=30)
    ap.add_argument("--models", type=Path, default=Path("models"))
    a = ap.parse_args()
    from ttrobot.agent import Player
    from ttrobot.envs.scripted import AgentPolicy
    from ttrobot.envs.table_tennis import TableTennisEnv

    cfg = load_config()
    seeds = throw_seeds(99, a.episodes)
    env = TableTennisEnv(cfg)
    player = Player(cfg, a.models)
    policy = AgentPolicy(player.agent, env.max_torque_n_m)
    rows = []
    for name in ("env, zero torques", "env, scripted agent", "run_episode (evaluate)"):
        walls, steps = [], 0
        for s in seeds:
            t0 = time.perf_counter()
            if name.startswith("run_episode"):
                res = player.play(s)
                steps += int(round(res.duration_s * cfg.sim.physics_hz))
            else:
                obs, _ = env.reset(seed=s)
                if "agent" in name:
                    policy.reset(obs)
                done = False
                while not done:
                    act = policy(obs) if "agent" in name else np.zeros(6)
                    obs, _, term, trunc, _ = env.step(act)
                    steps += 1
                    done = term or trunc
            walls.append(time.perf_counter() - t0)
        w = np.asarray(walls)
        rows.append((name, steps / w.sum(), 1e3 * np.median(w), 1e3 * np.percentile(w, 99)))
    env.close()
    player.close()
    print(f"{'loop':<26s} {'steps/s':>9s} {'episode p50 ms':>15s} {'p99 ms':>9s}   ({a.episodes} episodes)")
    for name, sps, p50, p99 in rows:
        print(f"{name:<26s} {sps:9.0f} {p50:15.1f} {p99:9.1f}")


if __name__ == "__main__":
    main()
