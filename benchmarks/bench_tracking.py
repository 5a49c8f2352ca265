"""Benchmark: the tracking estimators' latency by number of samples, and the agent's decision and corrections in play.

    python benchmarks/bench_tracking.py [--throws 40] [--sigma-mm 2] [--models results/quick/models] [--config FILE]
                                        [--no-batch]

First p50 / p99 of one estimate over 12, 24, 48 and 96 samples of simulated throws (camera noise
``--sigma-mm``): the spin EKF (the robot's tracking estimator, ``SpinEKF``: called once per new
sample as in play, so each call filters one sample and predicts), the batch fit it replaced
(``TrackingEstimator``, from scratch each call; ``--no-batch`` skips it: with lift it takes seconds),
and the paper's two-sample estimate; then, in episodes with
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
from ttrobot.estimation.ekf import SpinEKF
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
    ap.add_argument("--config", type=Path, default=None)
    ap.add_argument("--no-batch", action="store_true")
    args = ap.parse_args()
    cfg = load_config(args.config) if args.config else load_config()
    cfg = replace(cfg, camera=dataclasses.replace(cfg.camera, noise_std_m=args.sigma_mm / 1e3))
    track, paper, ekf = TrackingEstimator(cfg), StrikePointEstimator.prior_only(cfg), SpinEKF(cfg)
    rng = np.random.default_rng(0)
    ns = (12, 24, 48, 96)
    times: dict[int, list[float]] = {n: [] for n in ns}
    cpu: dict[int, list[float]] = {n: [] for n in ns}
    etimes: dict[int, list[float]] = {n: [] for n in ns}
    ecpu: dict[int, list[float]] = {n: [] for n in ns}
    two: list[float] = []
    with World(cfg, with_arm=False) as w:
        for _ in range(args.throws):
            S = run_throw(cfg, rng, w, stop_after_crossing=True).samples
            for n in range(ekf.s.min_samples, min(len(S), max(ns)) + 1):  # as in play: one call per new sample
                t0, c0 = time.perf_counter(), time.thread_time()
                ekf.estimate(S[:n])
                if n in etimes:
                    etimes[n].append(time.perf_counter() - t0)
                    ecpu[n].append(time.thread_time() - c0)
            for n in ns if not args.no_batch else ():
                t0, c0 = time.perf_counter(), time.thread_time()
                track.estimate(S[:n])
                times[n].append(time.perf_counter() - t0)
                cpu[n].append(time.thread_time() - c0)
            t0 = time.perf_counter()
            paper.estimate(S[:2])
            two.append(time.perf_counter() - t0)
    for n in ns:
        if etimes[n]:
            print(f"spin EKF estimate, sample {n:3d}: wall {_pct(etimes[n])} | CPU {_pct(ecpu[n])}")
    for n, v in times.items():
        if v:
            print(f"batch fit estimate, {n:3d} samples: wall {_pct(v)} | CPU {_pct(cpu[n])}")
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
