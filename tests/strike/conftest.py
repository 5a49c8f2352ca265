"""A small synthetic strike data set and a planner trained on it (no simulator: fast)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from ttrobot.config import Config
from ttrobot.data.strike import COLUMNS, strike_table, write_table
from ttrobot.strike.striker import truth_source


def synthetic_rows(cfg: Config, n: int, seed: int) -> list[dict]:
    """Rows with every column; omega is a smooth function of (v0, p_s, p_L) plus a little noise."""
    rng = np.random.default_rng(seed)
    rows = []
    for i in range(n):
        row = {c: float("nan") for c in COLUMNS}
        v0 = rng.uniform([-6.0, -0.35, -0.1], [-5.5, 0.35, 0.35])
        ps = np.array([cfg.strike_window.plane_x_m, rng.uniform(0.3, 1.23), rng.uniform(0.12, 0.31)])
        pl = rng.uniform([1.4, 0.1], [2.6, 1.4])
        w = np.array([0.0, -5.0 - 1.5 * (pl[0] - 1.4) + 0.5 * v0[2], -4.0 * (pl[1] - ps[1]) + 2.0 * v0[1]])
        w[1:] += rng.normal(0.0, 0.05, 2)
        row.update({"throw": i, "throw_seed": i, "status": "ok", "contact": True, "net": False, "landing_kind": "table",
                    "on_opponent_half": True, "off_table": False, "omega_limited": False, "guard_tripped": False,
                    "paddle_contacts": 1, "violations": 0, "end_reason": "landed", "aim_yaw_rad": 0.0, "aim_tilt_rad": 0.0,
                    "hand": "forehand"})
        for a, k in zip("xyz", range(3)):
            row[f"v0_{a}_m_s"], row[f"ps_{a}_m"] = float(v0[k]), float(ps[k])
        row["pL_x_m"], row["pL_y_m"] = float(pl[0]), float(pl[1])
        for j, k in zip((4, 5, 6), range(3)):
            row[f"omega{j}_rad_s"] = row[f"omega_req{j}_rad_s"] = float(w[k])
        rows.append(row)
    return rows


@pytest.fixture(scope="session")
def small_cfg(cfg: Config) -> Config:
    return dataclasses.replace(cfg, strike=dataclasses.replace(cfg.strike, n_estimators=12))


@pytest.fixture(scope="session")
def strike_data(small_cfg: Config, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("strike") / "strikes.parquet"
    write_table(strike_table(small_cfg, synthetic_rows(small_cfg, 300, 0), seed=0, throws=300, source=truth_source()), out)
    return out


@pytest.fixture(scope="session")
def planner_dir(small_cfg: Config, strike_data: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    from ttrobot.strike.train import train

    out = tmp_path_factory.mktemp("planner")
    train(small_cfg, strike_data, out, seed=0)
    return out
