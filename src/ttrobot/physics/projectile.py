"""Closed-form ball flight: the paper's ideal projectile (eq. 2) with a lossless bounce, and linear drag.

All positions are of the ball's centre in the world frame (m); the playing surface is z = 0, so
the ball touches it when its centre is at z = r.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np


class PlaneCrossing(NamedTuple):
    """Where and when a flight crosses the plane x = a."""

    p_m: np.ndarray
    """Centre of the ball at the crossing, shape (3,)."""
    t_s: float
    """Time of the crossing, counted from the initial state."""
    bounced: bool
    """Whether the flight bounced on the table before the crossing."""


def ideal_state(p0: np.ndarray, v0: np.ndarray, t: float, g: float) -> tuple[np.ndarray, np.ndarray]:
    """Drag-free projectile (paper eq. 2) after ``t`` seconds, no bounce: position and velocity."""
    p = p0 + v0 * t
    p = p.copy()
    p[2] -= 0.5 * g * t * t
    v = v0.copy()
    v[2] -= g * t
    return p, v


def ideal_plane_crossing(
    p0: np.ndarray,
    v0: np.ndarray,
    plane_x: float,
    g: float,
    ball_radius: float,
    *,
    bounce: bool = True,
) -> PlaneCrossing | None:
    """The ideal (drag-free) flight from ``p0, v0`` to the plane x = ``plane_x``.

    With ``bounce`` the ball rebounds losslessly (v_z -> -v_z) when its centre falls to
    z = ``ball_radius`` before reaching the plane — the paper's prior. Returns None when the ball
    never reaches the plane (it moves away from it, or not at all along x).
    """
    dx = plane_x - p0[0]
    if v0[0] == 0.0 or dx / v0[0] < 0.0 or not math.isfinite(dx / v0[0]):
        return None
    t_plane = dx / v0[0]
    if bounce:
        t_hit = _first_time_at_height(p0[2], v0[2], g, ball_radius)
        if t_hit is not None and t_hit < t_plane:
            p_hit, v_hit = ideal_state(p0, v0, t_hit, g)
            p_hit[2] = ball_radius
            v_hit[2] = -v_hit[2]
            p, _ = ideal_state(p_hit, v_hit, t_plane - t_hit, g)
            p[0] = plane_x
            return PlaneCrossing(p, t_plane, True)
    p, _ = ideal_state(p0, v0, t_plane, g)
    p[0] = plane_x
    return PlaneCrossing(p, t_plane, False)


def _first_time_at_height(z0: float, vz0: float, g: float, h: float) -> float | None:
    """Smallest t > 0 with z0 + vz0 t - g t^2 / 2 = h while falling, or None."""
    if g <= 0.0:
        if vz0 >= 0.0:
            return None
        return (h - z0) / vz0 if z0 > h else None
    disc = vz0 * vz0 + 2.0 * g * (z0 - h)
    if disc < 0.0:
        return None
    t = (vz0 + math.sqrt(disc)) / g
    return t if t > 0.0 else None


def drag_state(
    p0: np.ndarray, v0: np.ndarray, t: float, g: float, k: float
) -> tuple[np.ndarray, np.ndarray]:
    """Flight under gravity and linear drag a = g - k v (k = c_air / m), closed form, no bounce."""
    g_vec = np.array([0.0, 0.0, -g])
    if k == 0.0:
        return p0 + v0 * t + 0.5 * g_vec * t * t, v0 + g_vec * t
    v_term = g_vec / k
    e = math.exp(-k * t)
    v = v_term + (v0 - v_term) * e
    p = p0 + v_term * t + (v0 - v_term) * (1.0 - e) / k
    return p, v
