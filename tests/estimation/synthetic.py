"""Small residual datasets made without the simulator: the prior plus a known smooth residual."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from ttrobot.config import Config
from ttrobot.estimation.dataset import COLUMNS, KIND
from ttrobot.physics.prior import physics_prior


def small_cfg(cfg: Config, **estimation: object) -> Config:
    """``cfg`` with a training small enough for a unit test (tiny widths, few iterations, 50 test throws)."""
    e = dataclasses.replace(cfg.estimation, hidden_widths=(4, 8), lbfgs_iterations=60, test_throws=50)
    return dataclasses.replace(cfg, estimation=dataclasses.replace(e, **estimation))


def true_residual(p0: np.ndarray, v0: np.ndarray) -> tuple[float, float, float]:
    """A smooth made-up residual (y m, z m, t s) of the size the simulator's has."""
    return 0.002 * v0[1], -0.05 + 0.1 * v0[2] + 0.02 * (p0[2] - 0.55), 0.13 + 0.02 * (v0[0] + 5.75)


def write_synthetic(cfg: Config, path: Path, n: int, seed: int, *, n_not_crossed: int = 0) -> Path:
    """A residual Parquet file of ``n`` throws (the last ``n_not_crossed`` flagged as not crossing)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    rng = np.random.default_rng(seed)
    L = cfg.launcher
    lo = np.array([L.x_m[0], L.y_m[0], L.z_m[0], L.vx_m_s[0], L.vy_m_s[0], L.vz_m_s[0]])
    hi = np.array([L.x_m[1], L.y_m[1], L.z_m[1], L.vx_m_s[1], L.vy_m_s[1], L.vz_m_s[1]])
    dt = 1.0 / cfg.camera.rate_hz
    sw = cfg.strike_window
    cols: dict[str, list] = {c: [] for c in COLUMNS}
    for i in range(n):
        s = rng.uniform(lo, hi)
        p0, v0 = s[:3], s[3:]
        p1 = p0 + v0 * dt
        pr = physics_prior(p0, p1, dt, plane_x_m=sw.plane_x_m, gravity_m_s2=cfg.sim.gravity_m_s2,
                           ball_radius_m=cfg.ball.radius_m, base_xyz_m=cfg.arm.base_xyz_m)
        assert pr is not None
        crossed = i < n - n_not_crossed
        dy, dz, dts = true_residual(p0, v0)
        nan = float("nan")
        row = {
            "throw": i, "throw_seed": i, "t0_s": 0.0, "t1_s": dt,
            "p0_x_m": p0[0], "p0_y_m": p0[1], "p0_z_m": p0[2], "p1_x_m": p1[0], "p1_y_m": p1[1], "p1_z_m": p1[2],
            "crossed": crossed,
            "ps_x_m": sw.plane_x_m if crossed else nan, "ps_y_m": pr.pk_m[1] + dy if crossed else nan,
            "ps_z_m": pr.pk_m[2] + dz if crossed else nan, "ts_s": pr.tk_s + dts if crossed else nan,
            "vs_x_m_s": nan, "vs_y_m_s": nan, "vs_z_m_s": nan, "table_bounces": 1, "net_contacts": 0,
            "end_reason": "crossed_plane" if crossed else "left_table_area",
            "true_p0_x_m": p0[0], "true_p0_y_m": p0[1], "true_p0_z_m": p0[2],
            "true_v0_x_m_s": v0[0], "true_v0_y_m_s": v0[1], "true_v0_z_m_s": v0[2],
        }
        for c in COLUMNS:
            cols[c].append(row[c])
    meta = {"ttrobot.kind": KIND, "ttrobot.seed": str(seed), "ttrobot.world_hash": cfg.world_hash(),
            "ttrobot.columns": json.dumps(COLUMNS)}
    table = pa.table(cols).replace_schema_metadata(meta)
    pq.write_table(table, path)
    return path
