"""The whole-table launcher's CPU per throw, two source trees side by side, and whether they draw the same balls.

Run: .venv/bin/python benchmarks/bench_launch.py --before /tmp/old/src [--throws 2000] [--seeds 7 11] [--lab-throws 200]

Our own. For each seed (``np.random.default_rng(seed)``, one generator drawing ``--throws`` balls one after another, so a
single differing draw shifts every later one) and each config (``paper.toml``; ``lab.toml`` with ``[launcher] mode =
"whole_table"``), each tree draws the throws in a fresh process (PYTHONPATH = that ``src``), the two alternating who
goes first. Every throw's p0, v0 and w0 are compared bit for bit; each throw's ``Launcher.sample`` is timed by this
thread's CPU clock (``thread_time``, so the waits of a shared machine drop out), after one warm-up throw (numba's
cache load). ``--before`` defaults to none: this tree alone.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

LAB = Path(__file__).resolve().parents[1] / "src" / "ttrobot" / "configs" / "lab.toml"


def child(config: str, seed: int, n: int) -> dict[str, object]:
    """``n`` throws of one generator: their floats (hex) and CPU seconds each."""
    from ttrobot.config import load_config  # noqa: PLC0415  (the tree on PYTHONPATH)
    from ttrobot.sim.launcher import Launcher  # noqa: PLC0415

    cfg = load_config(None if config == "paper" else LAB)
    cfg = dataclasses.replace(cfg, launcher=dataclasses.replace(cfg.launcher, mode="whole_table"))
    launcher = Launcher(cfg)
    launcher.sample(np.random.default_rng(12345))  # warm-up: imports, numba's cache
    rng = np.random.default_rng(seed)
    hexes, cpu = [], []
    for _ in range(n):
        t0 = time.thread_time()
        p0, v0, w0 = launcher.sample(rng)
        cpu.append(time.thread_time() - t0)
        hexes.append([float(x).hex() for x in (*p0, *v0, *w0)])
    import ttrobot  # noqa: PLC0415

    return {"hex": hexes, "cpu": cpu, "src": str(Path(ttrobot.__file__).parents[1])}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--before", type=Path, default=None, help="a src folder of the version to compare with")
    ap.add_argument("--throws", type=int, default=2000, help="throws per seed in paper.toml")
    ap.add_argument("--lab-throws", type=int, default=200, help="throws per seed in lab.toml (whole table)")
    ap.add_argument("--seeds", type=int, nargs="+", default=[7, 11])
    ap.add_argument("--child", default=None, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child is not None:
        config, seed, n = a.child.split(",")
        print(json.dumps(child(config, int(seed), int(n))))
        return
    trees = {"after": None} if a.before is None else {"before": a.before, "after": None}
    load = [os.getloadavg()[0]]
    cpu: dict[tuple[str, str], list[float]] = {}
    same: dict[str, list[int]] = {}
    k = 0
    for config, n in (("paper", a.throws), ("lab", a.lab_throws)):
        for seed in a.seeds:
            got = {}
            names = list(trees) if k % 2 == 0 else list(trees)[::-1]  # alternate who goes first
            k += 1
            for name in names:
                env = dict(os.environ)
                if trees[name] is not None:
                    env["PYTHONPATH"] = str(trees[name]) + os.pathsep + env.get("PYTHONPATH", "")
                out = subprocess.run([sys.executable, __file__, "--child", f"{config},{seed},{n}"], env=env,
                                     capture_output=True, text=True, check=True).stdout.strip().splitlines()[-1]
                got[name] = json.loads(out)
                cpu.setdefault((config, name), []).extend(got[name]["cpu"])
            load.append(os.getloadavg()[0])
            if "before" in got:
                eq = sum(x == y for x, y in zip(got["before"]["hex"], got["after"]["hex"], strict=True))
                same.setdefault(config, [0, 0])
                same[config][0] += eq
                same[config][1] += n
                print(f"{config} seed {seed}: {eq}/{n} throws the same p0, v0, w0 bit for bit "
                      f"({got['before']['src']} vs {got['after']['src']})")
    print(f"seeds {a.seeds}; load average {min(load):.1f}-{max(load):.1f} on {os.cpu_count()} cores; "
          "CPU per throw (thread_time, ms), Launcher.sample: every draw, its solve and its checks")
    print(f"{'':8s}" + "".join(f"{nm + ' p50 / p99':>22s}" for nm in trees) + ("      p50 ratio" if a.before else ""))
    for config in ("paper", "lab"):
        cells, p50 = "", {}
        for nm in trees:
            x = np.asarray(cpu[(config, nm)]) * 1e3
            p50[nm] = float(np.median(x))
            cells += f"{f'{p50[nm]:.3f} / {np.percentile(x, 99):.3f}':>22s}"
        ratio = f"{p50['before'] / p50['after']:13.1f}x" if a.before else ""
        print(f"{config:8s}{cells}{ratio}")
    if same and any(e != n for e, n in same.values()):
        sys.exit(1)


if __name__ == "__main__":
    main()
