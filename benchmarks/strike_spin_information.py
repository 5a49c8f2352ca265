"""How much the lab world's strike (wrist velocities for a landing) depends on the spin its inputs do not carry.

Run: .venv/bin/python benchmarks/strike_spin_information.py data/lab/strike.parquet [--config configs/lab.toml]

The striking velocity planner learns (v0, p_s, p_L) -> (ω4, ω5) from strikes. Fits the same random forest
(160 trees, min leaf 3, as ``[strike]``) to the rows it trains on, from those inputs and from those plus the
launch spin w0 — the simulator's truth, redrawn from each row's throw seed, which the robot never sees:
the gap bounds what a spin input (the tracking estimator's spin state) could win for the strike.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
from sklearn.ensemble import RandomForestRegressor
from sklearn.metrics import r2_score

from ttrobot.config import DEFAULT_CONFIG_PATH, load_config
from ttrobot.rng import episode_streams
from ttrobot.sim.launcher import Launcher
from ttrobot.strike.features import xy


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("data", type=Path)
    ap.add_argument("--config", type=Path, default=DEFAULT_CONFIG_PATH.parent / "lab.toml")
    args = ap.parse_args()
    cfg = load_config(args.config)
    cols = {k: np.asarray(v) for k, v in pq.read_table(args.data).to_pydict().items()}
    from ttrobot.strike.features import training_mask

    m = training_mask(cols)
    X, Y = xy(cols, m)
    Y = Y[:, :2]
    launcher = Launcher(cfg)
    W = np.array([launcher.sample(episode_streams(int(s))[0])[2] for s in cols["throw_seed"][m]])
    idx = np.random.default_rng(0).permutation(len(X))
    n_test = len(X) // 4
    te, tr = idx[:n_test], idx[n_test:]
    print(f"{len(X)} training rows ({len(tr)} fit / {len(te)} held out)")
    for name, F in (("(v0, p_s, p_L)", X), ("(v0, p_s, p_L) + launch spin w0 (truth)", np.c_[X, W])):
        rf = RandomForestRegressor(n_estimators=cfg.strike.n_estimators, min_samples_leaf=cfg.strike.min_samples_leaf,
                                   random_state=0, n_jobs=1).fit(F[tr], Y[tr])
        P = rf.predict(F[te])
        r2 = [r2_score(Y[te, i], P[:, i]) for i in range(2)]
        mae = np.abs(P - Y[te]).mean(axis=0)
        print(f"RF on {name}: held-out R2 roll {r2[0]:.3f} pitch {r2[1]:.3f}; MAE {mae[0]:.2f} / {mae[1]:.2f} rad/s")


if __name__ == "__main__":
    main()
