"""How much of the lab world's striking-point residual is the launch spin the two-sample estimator cannot see.

Run: .venv/bin/python benchmarks/spin_information.py results/lab_quick/data/residual.parquet [--config configs/lab.toml]

Fits the same random forest (80 trees) to delta = p_s - p_k from the paper's inputs (p0, v0, d, p_k)
and from those plus the launch spin w0 — the simulator's truth, redrawn from each row's throw seed,
which the robot never sees. The gap is what an estimator that sees spin (issue 12's tracking of
every camera sample) can win; the paper's two samples cannot.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
from sklearn.ensemble import RandomForestRegressor

from ttrobot.config import DEFAULT_CONFIG_PATH, load_config
from ttrobot.physics.prior import physics_prior, prior_features
from ttrobot.rng import make_rng
from ttrobot.sim.launcher import Launcher


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("data", type=Path)
    ap.add_argument("--config", type=Path, default=DEFAULT_CONFIG_PATH.parent / "lab.toml")
    args = ap.parse_args()
    cfg = load_config(args.config)
    t = pq.read_table(args.data).to_pydict()
    c = {k: np.asarray(v) for k, v in t.items()}
    keep = np.flatnonzero(c["crossed"].astype(bool) & (c["net_contacts"] == 0))
    launcher = Launcher(cfg)
    X, W, Y = [], [], []
    for i in keep:
        p0 = np.array([c["p0_x_m"][i], c["p0_y_m"][i], c["p0_z_m"][i]], float)
        p1 = np.array([c["p1_x_m"][i], c["p1_y_m"][i], c["p1_z_m"][i]], float)
        pr = physics_prior(p0, p1, float(c["t1_s"][i] - c["t0_s"][i]), plane_x_m=cfg.strike_window.plane_x_m,
                           gravity_m_s2=cfg.sim.gravity_m_s2, ball_radius_m=cfg.ball.radius_m,
                           base_xyz_m=cfg.arm.base_xyz_m)
        if pr is None:
            continue
        X.append(prior_features(pr))
        W.append(launcher.sample(make_rng(int(c["throw_seed"][i])))[2])
        Y.append(np.array([c["ps_y_m"][i], c["ps_z_m"][i]], float) - pr.pk_m[1:])
    X, W, Y = np.array(X), np.array(W), np.array(Y)
    n_test = len(X) // 3
    idx = np.random.default_rng(0).permutation(len(X))
    te, tr = idx[:n_test], idx[n_test:]
    print(f"{len(X)} throws without net contact ({len(tr)} train / {len(te)} test)")
    print(f"prior alone (delta = 0): MAE y {np.abs(Y[te, 0]).mean() * 1e3:.1f} mm, z {np.abs(Y[te, 1]).mean() * 1e3:.1f} mm")
    for name, F in (("paper inputs (p0, v0, d, p_k)", X), ("paper inputs + launch spin w0 (truth)", np.c_[X, W])):
        rf = RandomForestRegressor(n_estimators=80, random_state=0, n_jobs=1).fit(F[tr], Y[tr])
        err = np.abs(rf.predict(F[te]) - Y[te])
        print(f"RF(80) on {name}: MAE y {err[:, 0].mean() * 1e3:.1f} mm, z {err[:, 1].mean() * 1e3:.1f} mm")


if __name__ == "__main__":
    main()
