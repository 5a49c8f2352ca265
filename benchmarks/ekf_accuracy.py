"""The spin EKF's striking point error against the time left before the plane, on simulated throws (ball only).

Run: .venv/bin/python benchmarks/ekf_accuracy.py [--config configs/lab.toml] [--sigma-mm 2] [--throws 40] [--batch]

For each throw whose true crossing lies inside the strike window, the estimate from the samples up to
0.4, 0.3, 0.2, 0.1 and 0.05 s before the true crossing time, against the true crossing (y, z): median
and p95 of the error, and the median of the estimate's own std. ``--batch`` also runs the batch fit the
EKF replaced (``TrackingEstimator``) at 0.2 and 0.05 s, with its time per estimate.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import numpy as np

from ttrobot.config import load_config, replace
from ttrobot.estimation.ekf import SpinEKF
from ttrobot.estimation.tracking import TrackingEstimator
from ttrobot.sim.throw import run_throw
from ttrobot.sim.world import World

HORIZONS_S = (0.4, 0.3, 0.2, 0.1, 0.05)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--config", type=Path, default=None)
    ap.add_argument("--sigma-mm", type=float, default=2.0)
    ap.add_argument("--throws", type=int, default=40)
    ap.add_argument("--batch", action="store_true")
    args = ap.parse_args()
    cfg = load_config(args.config) if args.config else load_config()
    cfg = replace(cfg, camera=dataclasses.replace(cfg.camera, noise_std_m=args.sigma_mm / 1e3))
    ekf, batch = SpinEKF(cfg), TrackingEstimator(cfg) if args.batch else None
    sw = cfg.strike_window
    err: dict[float, list[float]] = {h: [] for h in HORIZONS_S}
    std: dict[float, list[float]] = {h: [] for h in HORIZONS_S}
    berr: dict[float, list[float]] = {0.2: [], 0.05: []}
    btime: list[float] = []
    rng = np.random.default_rng(5)
    with World(cfg, with_arm=False) as w:
        for _ in range(args.throws):
            r = run_throw(cfg, rng, w, stop_after_crossing=True)
            c = r.plane_crossing
            if c is None or not (sw.y_min_m <= c.p_m[1] <= sw.y_max_m and sw.z_min_m <= c.p_m[2] <= sw.z_max_m):
                continue
            for h in HORIZONS_S:
                S = [s for s in r.samples if s.t_s <= c.t_s - h]
                e = ekf.estimate(S)
                err[h].append(float(np.linalg.norm(e.p_s_m[1:] - c.p_m[1:])) if e.ok else np.nan)
                std[h].append(float(np.max(e.p_s_std_m)) if e.ok and e.p_s_std_m is not None else np.nan)
                if batch is not None and h in berr:
                    t0 = time.thread_time()
                    b = batch.estimate(S)
                    btime.append(time.thread_time() - t0)
                    berr[h].append(float(np.linalg.norm(b.p_s_m[1:] - c.p_m[1:])) if b.ok else np.nan)
    print(f"{len(err[0.05])} throws crossing inside the window; camera sigma {args.sigma_mm} mm")
    for h in HORIZONS_S:
        a, s = 1e3 * np.asarray(err[h]), 1e3 * np.asarray(std[h])
        print(f"spin EKF, {h:.2f} s before the plane: error median {np.nanmedian(a):6.1f} mm, p95 {np.nanpercentile(a, 95):6.1f} mm, "
              f"own std median {np.nanmedian(s):6.1f} mm, refused {int(np.isnan(a).sum())}")
    for h, v in berr.items():
        if v:
            a = 1e3 * np.asarray(v)
            print(f"batch fit, {h:.2f} s before: error median {np.nanmedian(a):6.1f} mm, p95 {np.nanpercentile(a, 95):6.1f} mm")
    if btime:
        print(f"batch fit, CPU time per estimate: p50 {1e3 * np.median(btime):.1f} ms")


if __name__ == "__main__":
    main()
