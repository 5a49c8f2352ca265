"""How well the aim planner's landing model predicts held-out strikes from each set of ball features.

Run: .venv/bin/python benchmarks/aim_features.py lab/data/strike.parquet [--config configs/lab.toml] [--ensemble 1]

The landing model (:mod:`ttrobot.strike.aim_train`, the same MLP, training and split) is fitted on the strike data
with the ball described by: ``base`` (v0 and p_s, what the paper's planner sees), ``base + v_s`` (the estimator's
incoming velocity at the plane, which carries the flight's drag and Magnus and the bounce), ``base + w_s`` (its spin
at the plane), and ``spin`` (both: the ``spin`` feature set). Every feature is the robot's estimate as the strike data
recorded it (``collect strike --strike-point tracking``), never the simulator's truth. Prints the held-out landing
error (median, p90) per set: the gap is what the strike can win from knowing the ball at the paddle.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from ttrobot.config import DEFAULT_CONFIG_PATH, load_config
from ttrobot.data.strike import read_strike_data
from ttrobot.strike.aim import AIM_FEATURES, BALL_FEATURES
from ttrobot.strike.aim_train import aim_xy, fit_ensemble, landing_errors
from ttrobot.strike.baselines import split_indices

SETS = {
    "base": AIM_FEATURES,
    "base + v_s": AIM_FEATURES + BALL_FEATURES[:3],
    "base + w_s": AIM_FEATURES + BALL_FEATURES[3:],
    "spin (base + v_s + w_s)": AIM_FEATURES + BALL_FEATURES,
}

def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("data", type=Path)
    ap.add_argument("--config", type=Path, default=DEFAULT_CONFIG_PATH.parent / "lab.toml")
    ap.add_argument("--ensemble", type=int, default=0, help="members per model (0: the config's aim_ensemble)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    cfg = load_config(args.config)
    sc = cfg.strike if args.ensemble <= 0 else dataclasses.replace(cfg.strike, aim_ensemble=args.ensemble)
    cols, meta = read_strike_data(args.data, cfg)
    print(f"{args.data}: p_s from {meta.get('ttrobot.strike_point_source')}, {len(cols['throw'])} strikes")
    print("| ball features | rows (train / held out) | held-out landing error median / p90 | train median |")
    print("|---|---|---|---|")
    for name, feats in SETS.items():
        X, Y = aim_xy(cols, cfg, feats)
        tr, te = split_indices(len(X), sc.test_fraction, args.seed)
        t = fit_ensemble(X[tr], Y[tr], sc.aim_hidden, sc.aim_epochs, args.seed, sc.aim_ensemble)
        e, etr = landing_errors(t, X[te], Y[te]), landing_errors(t, X[tr], Y[tr])
        print(f"| {name} | {len(tr)} / {len(te)} | {100 * e['median_m']:.1f} / {100 * e['p90_m']:.1f} cm | "
              f"{100 * etr['median_m']:.1f} cm |", flush=True)

if __name__ == "__main__":
    main()
