"""Simulator throughput: simulated seconds per wall second and throws per second, ball only vs with the arm.

Run: .venv/bin/python benchmarks/bench_sim.py [--throws N]
One process, one core. Each throw is a full `run_throw` (launch to end) in a reused world.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from ttrobot.config import load_config
from ttrobot.rng import make_rng, throw_seeds
from ttrobot.sim.throw import run_throw
from ttrobot.sim.world import World


def bench(with_arm: bool, n: int, stop_after_crossing: bool = False) -> tuple[float, float, float]:
    cfg = load_config()
    seeds = throw_seeds(123, n)
    per_throw = []
    sim_s = 0.0
    with World(cfg, with_arm=with_arm) as w:
        run_throw(cfg, make_rng(0), w)  # warm-up
        t_all = time.perf_counter()
        for s in seeds:
            t0 = time.perf_counter()
            run_throw(cfg, make_rng(s), w, stop_after_crossing=stop_after_crossing)
            per_throw.append(time.perf_counter() - t0)
            sim_s += w.t
        wall = time.perf_counter() - t_all
    ms = np.array(per_throw) * 1e3
    return n / wall, sim_s / wall, float(np.percentile(ms, 50)), float(np.percentile(ms, 99))  # type: ignore[return-value]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--throws", type=int, default=300)
    n = ap.parse_args().throws
    print(f"{'case':38s} {'throws/s':>9s} {'sim s / wall s':>15s} {'p50 ms':>8s} {'p99 ms':>8s}")
    for name, arm, stop in (
        ("ball only, launch to end", False, False),
        ("ball only, launch to plane crossing", False, True),
        ("arm present (parked), launch to end", True, False),
    ):
        tps, rt, p50, p99 = bench(arm, n, stop)
        print(f"{name:38s} {tps:9.1f} {rt:15.1f} {p50:8.2f} {p99:8.2f}")


if __name__ == "__main__":
    main()
