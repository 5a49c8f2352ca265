"""The paper's physics prior (III-A, eqs. 1-2): from two camera samples to the ideal striking point p_k.

v0 = (p1 - p0) / dt (eq. 1); the drag-free projectile from p0 with v0 (eq. 2), rebounding
losslessly off the playing surface, crosses the striking plane x = a at p_k after t_k seconds;
d is the distance from the arm's base to p0. The residual predictor (``ttrobot.estimation``)
learns what this prior leaves out (drag, the lossy bounce and its friction, the finite
difference in eq. 1). Pure numpy and plain floats: no simulator.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ttrobot.physics.projectile import _first_time_at_height, ideal_plane_crossing


class PriorResult(NamedTuple):
    """The prior for one throw, everything the residual predictor takes as input and rests on."""

    p0_m: np.ndarray
    """First camera sample, the start of the ideal flight, shape (3,)."""
    v0_m_s: np.ndarray
    """Finite-difference velocity (p1 - p0) / dt, shape (3,) (eq. 1)."""
    d_m: float
    """Distance from the arm's base to p0."""
    pk_m: np.ndarray
    """Where the ideal flight crosses x = a, shape (3,); pk_m[0] == a."""
    tk_s: float
    """Time of that crossing, counted from the first sample."""
    bounced: bool
    """Whether the ideal flight bounced on the table before the plane."""


def finite_difference_velocity(p0_m: np.ndarray, p1_m: np.ndarray, dt_s: float) -> np.ndarray:
    """Eq. 1: v0 = (p1 - p0) / dt (m/s); ``dt_s`` must be positive (callers check)."""
    return (np.asarray(p1_m, dtype=float) - np.asarray(p0_m, dtype=float)) / dt_s


def physics_prior(
    p0_m: np.ndarray,
    p1_m: np.ndarray,
    dt_s: float,
    *,
    plane_x_m: float,
    gravity_m_s2: float,
    ball_radius_m: float,
    base_xyz_m: tuple[float, float, float] | np.ndarray,
) -> PriorResult | None:
    """The prior from the first two samples ``p0_m``, ``p1_m`` taken ``dt_s`` apart.

    Returns None when the ideal flight never reaches the plane (the ball moves away from it, or
    not at all along x). ``dt_s`` must be positive and the samples finite: the estimator checks
    that before calling, so this hot path does not check twice.
    """
    p0 = np.asarray(p0_m, dtype=float)
    v0 = finite_difference_velocity(p0, p1_m, dt_s)
    crossing = ideal_plane_crossing(p0, v0, plane_x_m, gravity_m_s2, ball_radius_m, bounce=True)
    if crossing is None:
        return None
    b = base_xyz_m
    d = math.sqrt((p0[0] - b[0]) ** 2 + (p0[1] - b[1]) ** 2 + (p0[2] - b[2]) ** 2)
    return PriorResult(p0, v0, d, crossing.p_m, float(crossing.t_s), crossing.bounced)


def prior_scalar(
    t0: float, x0: float, y0: float, z0: float, t1: float, x1: float, y1: float, z1: float,
    plane_x_m: float, gravity_m_s2: float, ball_radius_m: float, bx: float, by: float, bz: float,
) -> tuple[float, float, float, float, float, float, float, float, float] | None:
    """:func:`physics_prior` in plain floats, for the control loop: ``(vx, vy, vz, d, yk, zk, tk, t0, t1)``.

    The same maths as :func:`ideal_plane_crossing` (tests hold the two to 1e-12), written without
    numpy because each small-array operation costs about a microsecond and the estimate's budget
    is a few tens: this takes ~1.5 us where the numpy path takes ~8. Returns None when the flight
    never reaches the plane. The caller checks that the inputs are finite and t1 > t0.
    """
    dt = t1 - t0
    vx, vy, vz = (x1 - x0) / dt, (y1 - y0) / dt, (z1 - z0) / dt
    dx = plane_x_m - x0
    if vx == 0.0:
        return None
    tk = dx / vx
    if tk < 0.0 or not math.isfinite(tk):
        return None
    g, r = gravity_m_s2, ball_radius_m
    t_hit = _first_time_at_height(z0, vz, g, r)
    if t_hit is not None and t_hit < tk:
        tau = tk - t_hit
        zk = r - (vz - g * t_hit) * tau - 0.5 * g * tau * tau
        yk = (y0 + vy * t_hit) + vy * tau
    else:
        zk = z0 + vz * tk - 0.5 * g * tk * tk
        yk = y0 + vy * tk
    d = math.sqrt((x0 - bx) ** 2 + (y0 - by) ** 2 + (z0 - bz) ** 2)
    return vx, vy, vz, d, yk, zk, tk, t0, t1


FEATURE_NAMES: tuple[str, ...] = (
    "p0_x_m", "p0_y_m", "p0_z_m", "v0_x_m_s", "v0_y_m_s", "v0_z_m_s", "d_m", "pk_x_m", "pk_y_m", "pk_z_m",
)
"""The residual predictor's inputs (paper eq. 4: p0, v0, d, p_k), in this order."""


def prior_features(prior: PriorResult) -> np.ndarray:
    """The input vector (p0, v0, d, p_k) of eq. 4, shape (10,), in :data:`FEATURE_NAMES` order."""
    out = np.empty(10)
    out[0:3] = prior.p0_m
    out[3:6] = prior.v0_m_s
    out[6] = prior.d_m
    out[7:10] = prior.pk_m
    return out
