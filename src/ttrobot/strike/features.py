"""The striking velocity planner's inputs (v0, p_s, p_L) and outputs (omega4..6), and the data rows it learns from."""

from __future__ import annotations

from typing import Any

import numpy as np

from ttrobot.config import Config, short_hash

FEATURES: tuple[str, ...] = ("v0_x_m_s", "v0_y_m_s", "v0_z_m_s", "ps_x_m", "ps_y_m", "ps_z_m", "pL_x_m", "pL_y_m")
"""Paper eq. 5's inputs in this order: the robot's v0 (eq. 1), the striking point p_s, the landing point p_L."""
OUTPUTS: tuple[str, ...] = ("omega4_rad_s", "omega5_rad_s", "omega6_rad_s")
"""J4 (roll), J5 (pitch), J6 (yaw) velocities commanded to the hitting controller."""
OUTPUT_LABELS: tuple[str, ...] = ("roll", "pitch", "yaw")


def training_mask(cols: dict[str, Any], *, base_only: bool = True) -> np.ndarray:
    """Rows a planner learns from: a swing that met the ball, which then came down on z = r without touching the net.

    Landings off the table are kept (they are where those velocities send the ball, and they keep
    the forest from pulling targets near the edges inward); net balls are not: their landing
    says where the net dropped them. ``base_only``: only strikes at the base pre-strike rotation
    (no aim offset), the paper's fixed θ_d, which is all the paper's forest can learn from.
    """
    ok = np.asarray(cols["status"]) == "ok"
    contact = np.asarray(cols["contact"], bool)
    net = np.asarray(cols["net"], bool)
    landed = np.isin(np.asarray(cols["landing_kind"]), ["table", "off_table"])
    finite = np.all(np.isfinite(np.column_stack([np.asarray(cols[c], float) for c in FEATURES + OUTPUTS])), axis=1)
    mask = ok & contact & ~net & landed & finite
    if base_only and "aim_yaw_rad" in cols:
        mask &= (np.asarray(cols["aim_yaw_rad"], float) == 0.0) & (np.asarray(cols["aim_tilt_rad"], float) == 0.0)
    return mask


def xy(cols: dict[str, Any], mask: np.ndarray | None = None, *, mirror_y_m: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Inputs X (n, 8) and targets Y (n, 3) of the rows in ``mask`` (default :func:`training_mask`).

    Backhand rows (column ``hand``) are given as the forehand strikes they mirror in the plane
    y = ``mirror_y_m`` (``planning/hands.py``: v0_y, p_s's y and p_L's y mirrored, J4 and J6 negated),
    so one forest learns both hands; forehand rows are untouched. Without ``mirror_y_m`` a data set
    holding backhand rows is refused (ValueError).
    """
    m = training_mask(cols) if mask is None else mask
    X = np.column_stack([np.asarray(cols[c], float)[m] for c in FEATURES])
    Y = np.column_stack([np.asarray(cols[c], float)[m] for c in OUTPUTS])
    if "hand" in cols:
        back = np.asarray(cols["hand"])[m] == "backhand"
        if back.any():
            if mirror_y_m is None:
                raise ValueError("the strike data hold backhand rows: give mirror_y_m (planning.hands.mirror_y_m(cfg))")
            X[back, 1] = -X[back, 1]
            X[back, 4] = 2.0 * mirror_y_m - X[back, 4]
            X[back, 7] = 2.0 * mirror_y_m - X[back, 7]
            Y[back] = Y[back] * np.array([-1.0, 1.0, -1.0])
    return X, Y


def strike_hash(cfg: Config) -> str:
    """Hash of everything that decides where given wrist velocities send the ball.

    The world (``cfg.world_hash()``), the hitting controller (``[control] strike_*``), the
    pre-strike orientation and the IK branch choice (``[agent] ready_q_rad``): a planner learnt
    under other values maps velocities to other landings.
    """
    d = cfg.to_dict()
    blob = {
        "world": cfg.world_hash(),
        "control": {k: v for k, v in d["control"].items() if k.startswith("strike_")},
        "pre_strike": [d["planning"]["pre_strike_normal"], d["planning"]["pre_strike_handle"]],
        "ready_q": d["agent"]["ready_q_rad"],
    }
    return short_hash(blob)
