"""Forehand and backhand: the two pre-strike poses (the paper's θ_d, one per side of the arm) and which one a ball gets.

The forehand is ``[planning] pre_strike_normal`` / ``pre_strike_handle``: the handle to the robot's
+y side, the swing J4's roll forward-up. The backhand is its mirror image in the vertical plane
through the arm's base along x (y = ``arm.base_xyz_m[1]``): handle to −y, the same face normal.
The arm's chain is symmetric under that mirror (``Rz(q1) Ry(q2) Ry(q3) Rz(q4) Ry(q5) Rx(q6)``:
mirroring negates the turns about z and x, keeps those about y), so the backhand configuration for
a point is the forehand's for the mirrored point with (q1, q4, q6) negated, and a backhand strike at
(ω4, ω5, ω6) is the mirror of a forehand strike at (−ω4, ω5, −ω6): the swing's direction is mirrored.
Where the world is mirror-symmetric too (the paper's: the base stands at the table's centre line,
the ball spins not), a backhand strike sends the ball to the mirror of where that forehand strike
sends it; :func:`mirror_strike` maps one to the other, so one strike model serves both hands.

The choice (stage A): the forehand for a striking point at y >= ``[planning] backhand_below_y_m``
(``whole_table_backhand_below_y_m`` under the whole-table launcher), the backhand below it; when the chosen
hand has no collision-free IK branch, the other is tried.
"""

from __future__ import annotations

from enum import StrEnum

import numpy as np

from ttrobot.config import Config
from ttrobot.planning.kinematics import pre_strike_rotation


class Hand(StrEnum):
    FOREHAND = "forehand"
    BACKHAND = "backhand"


_MIRROR = np.diag([1.0, -1.0, 1.0])
OMEGA_MIRROR = np.array([-1.0, 1.0, -1.0])
"""J4-J6 velocities of the mirrored strike: the roll and the yaw turn the other way, the pitch the same."""


def mirror_offset(offset: tuple[float, float]) -> tuple[float, float]:
    """An aim offset (yaw, tilt; :func:`ttrobot.planning.kinematics.offset_rotation`) of the mirrored strike: both turn
    the other way (the mirror of ``Rz(yaw) R_fore Rx(tilt)`` is ``Rz(-yaw) R_back Rx(-tilt)``)."""
    return -float(offset[0]), -float(offset[1])


def mirror_y_m(cfg: Config) -> float:
    """The mirror plane's y (m): the arm base's."""
    return float(cfg.arm.base_xyz_m[1])


def hand_rotation(cfg: Config, hand: Hand) -> np.ndarray:
    """Rotation world<-paddle of ``hand``'s pre-strike pose (columns: handle, across, normal)."""
    pc = cfg.planning
    n, h = np.asarray(pc.pre_strike_normal, float), np.asarray(pc.pre_strike_handle, float)
    if hand is Hand.FOREHAND:
        return pre_strike_rotation(n, h)
    return pre_strike_rotation(_MIRROR @ n, _MIRROR @ h)


def backhand_below_y_m(cfg: Config) -> float:
    """The y (m) below which a striking point gets the backhand first: ``[planning] backhand_below_y_m``, under the
    whole-table launcher ``whole_table_backhand_below_y_m`` (there a forehand's aimed face near its reach is often
    unreachable, the backhand's not)."""
    pc = cfg.planning
    return pc.whole_table_backhand_below_y_m if cfg.launcher.mode == "whole_table" else pc.backhand_below_y_m


def data_backhand_below_y_m(cfg: Config) -> float:
    """The strike data's split of the hands: ``[planning] backhand_below_y_m`` under both launchers, not the whole-table
    play's wider backhand (``whole_table_backhand_below_y_m``). Both hands' strikes train one model in the forehand's
    frame, and the forehand's strikes near its reach (y 0.42-0.60 m) keep that model's aim there and around: measured,
    models trained on whole-table data split at the play's 0.60 returned 96.9% / 96.9% (seeds 8088 / 6161, 1000 throws)
    against 98.8% / 98.3% for data split at 0.42, the play the same (README "The first hand where its aimed faces
    reach")."""
    return cfg.planning.backhand_below_y_m


def hand_order(cfg: Config, p_s_m: np.ndarray, below_y_m: float | None = None) -> tuple[Hand, Hand]:
    """The hand to try first for a striking point at ``p_s_m``, then the other (``below_y_m``: another split than
    :func:`backhand_below_y_m`'s, e.g. the strike data's, :func:`data_backhand_below_y_m`)."""
    if float(p_s_m[1]) >= (backhand_below_y_m(cfg) if below_y_m is None else below_y_m):
        return Hand.FOREHAND, Hand.BACKHAND
    return Hand.BACKHAND, Hand.FOREHAND


def mirror_point(cfg: Config, p_m: np.ndarray) -> np.ndarray:
    """A point (x, y[, z]) mirrored in the plane y = :func:`mirror_y_m`."""
    p = np.array(p_m, float, copy=True)
    p[1] = 2.0 * mirror_y_m(cfg) - p[1]
    return p


def mirror_strike(cfg: Config, v0_m_s: np.ndarray, p_s_m: np.ndarray, p_L_m: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A backhand strike's inputs (v0, p_s, p_L) as the forehand strike it mirrors (the map is its own inverse)."""
    v = np.array(v0_m_s, float, copy=True)
    v[1] = -v[1]
    return v, mirror_point(cfg, p_s_m), mirror_point(cfg, p_L_m)
