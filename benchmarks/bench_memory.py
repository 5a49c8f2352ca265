"""Memory over many episodes in one process: prints the resident set size at the start, along the way and at the end.

Run: .venv/bin/python benchmarks/bench_memory.py [--episodes 10000] [--models models]
Needs trained models (``ttrobot reproduce`` or the train commands). One Player (one world, one
agent) plays every episode, as an evaluation worker does.
"""

from __future__ import annotations

import argparse
import gc
import os
import time
from pathlib import Path

from ttrobot.agent import Player
from ttrobot.config import load_config
from ttrobot.rng import throw_seeds


def rss_mib() -> float:
    with open("/proc/self/statm") as f:
        pages = int(f.read().split()[1])
    return pages * os.sysconf("SC_PAGE_SIZE") / 2**20


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--episodes", type=int, default=10000)
    ap.add_argument("--models", type=Path, default=Path("models"))
    a = ap.parse_args()
    cfg = load_config()
    player = Player(cfg, a.models)
    seeds = throw_seeds(99, a.episodes)
    player.play(seeds[0])  # warm-up: first-use allocations are not a leak
    gc.collect()
    start = rss_mib()
    print(f"start: {start:.1f} MiB after one warm-up episode")
    t0 = time.perf_counter()
    every = max(1, a.episodes // 10)
    for i, s in enumerate(seeds, 1):
        player.play(s)
        if i % every == 0:
            print(f"  {i:6d} episodes: {rss_mib():.1f} MiB  ({(time.perf_counter() - t0) / i * 1e3:.0f} ms/episode)", flush=True)
    gc.collect()
    end = rss_mib()
    print(f"end: {end:.1f} MiB after {a.episodes} episodes; growth {end - start:+.1f} MiB "
          f"({(end - start) * 1024 / a.episodes:+.2f} KiB per episode)")
    player.close()


if __name__ == "__main__":
    main()
