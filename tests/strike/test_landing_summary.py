"""The landing experiment's summary: error percentiles and shares counted the way the report states them."""

from __future__ import annotations

import math

import numpy as np

from ttrobot.config import Config
from ttrobot.experiments.landing import summarise


def _row(err: float, kind: str, opp: bool, net: bool, contact: bool = True) -> dict:
    r = {"landing_error_m": err, "on_opponent_half": opp, "net": net, "contact": contact, "landing_kind": kind,
         "violations": 0, "guard_tripped": False, "omega_limited": False, "status": "ok", "contact_minus_ts_s": -0.04,
         "plan_wall_s": 2e-5, "target_x_m": 2.0, "target_y_m": 0.7}
    for j in (4, 5, 6):
        r[f"qd{j}_contact_rad_s"], r[f"omega{j}_rad_s"] = 1.0 + 0.01 * j, 1.0
    return r


def test_summary_counts(cfg: Config) -> None:
    rows = [_row(0.05, "table", True, False), _row(0.15, "table", True, False), _row(0.30, "off_table", False, False),
            _row(math.nan, "table", False, True), _row(math.nan, "none", False, False, contact=False)]
    s = summarise(cfg, rows, {"x": [1.5, 2.1], "y": [0.2, 1.3]})
    assert s["throws"] == 5
    assert s["on_opponent_half_share"] == 2 / 5 and s["net_share"] == 1 / 5 and s["contact_share"] == 4 / 5
    assert s["landing_error_median_m"] == 0.15  # over the three balls that came down without the net
    assert s["within_10cm_share"] == 1 / 3
    assert np.allclose(s["tracking_error_at_contact_median_abs_rad_s"], [0.04, 0.05, 0.06])
    assert s["targets_inside_envelope_share"] == 1.0
