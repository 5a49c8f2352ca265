"""Benchmark: the tracking estimator's latency by number of samples, and the agent's decision and corrections in play.

    python benchmarks/bench_tracking.py [--throws 40] [--sigma-mm 2] [--models results/quick/models]

First p50 / p99 of one ``TrackingEstimator.estimate`` over 12, 24, 48 and 96 samples of simulated
throws (camera noise ``--sigma-mm``), beside the paper's two-sample estimate; then, in episodes with
the default agent, the wall time of the decision and of each correction against their budgets
(``[agent] decision_budget_s``, ``correction_budget_s``). The machine is shared: run on an idle
machine for the record, and read medians and p99 side by side from one run; the estimator's CPU time
(``time.process_time``, 10 ms ticks on some kernels) is printed beside its wall time, as a load-free reading.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import numpy as np

from ttrobot.config import load_config, replace
from ttrobot.estimation.estimator import StrikePointEstimator
from ttrobot.estimation.tracking import TrackingEstimator
from ttrobot.sim.throw import run_throw
from ttrobot.sim.world import World


def _pct(x: list[float]) -> str:
    a = 1e3 * np.asarray(x)
    return f"p50 {np.percentile(a, 50):7.3f} ms  p99 {np.percentile(a, 99):7.3f} ms"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--throws", type=int, default=40)
    ap.add_argument("--sigma-mm", type=float, default=2.0)
    ap.add_argument("--models", type=Path, default=Path("results/quick/models"))
    args = ap.parse_args()
    cfg = load_config()
    cfg = replace(cfg, camera=dataclasses.replace(cfg.camera, noise_std_m=args.sigma_mm / 1e3))
    track, paper = TrackingEstimator(cfg), StrikePointEstimator.prior_only(cfg)
    rng = np.random.default_rng(0)
    times: dict[int, list[float]] = {12: [], 24: [], 48: [], 96: []}
    cpu: dict[int, list[float]] = {12: [], 24: [], 48: [], 96: []}
    two: list[float] = []
    with World(cfg, with_arm=False) as w:
        for _ in range(args.throws):
            S = run_throw(cfg, rng, w, stop_after_crossing=True).samples
            for n in times:
                t0, c0 = time.perf_counter(), time.process_time()
                track.estimate(S[:n])
                times[n].append(time.perf_counter() - t0)
                cpu[n].append(time.process_time() - c0)
            t0 = time.perf_counter()
            paper.estimate(S[:2])
            two.append(time.perf_counter() - t0)
    for n, v in times.items():
        print(f"tracking estimate, {n:3d} samples: wall {_pct(v)} | CPU {_pct(cpu[n])}")
    print(f"paper estimate (prior),  2 samples: {_pct(two)}")
    if (args.models / "strike").is_dir():
        from ttrobot.agent import Player

        pl = Player(cfg, args.models)
        dec, cor = [], []
        for s in range(args.throws):
            a = pl.play(s).agent
            if a["timings_ms"].get("decision_total") is not None:
                dec.append(a["timings_ms"]["decision_total"] / 1e3)
            cor += [x / 1e3 for x in a.get("correction_ms", [])]
        pl.close()
        ag = cfg.agent
        print(f"decision (estimate + IK + OMPL + timing), budget {1e3 * ag.decision_budget_s:.0f} ms: {_pct(dec)}")
        print(f"correction (estimate + IK + re-target + scene check), budget {1e3 * ag.correction_budget_s:.0f} ms: "
              f"{_pct(cor)}  ({len(cor)} corrections)")


if __name__ == "__main__":
    main()
