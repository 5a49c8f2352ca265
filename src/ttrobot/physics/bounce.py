"""Nakashima et al.'s slide/roll bounce of a spinning ball, pure numpy: the reference for the simulator's contacts.

Nakashima, Ogawa, Kobayashi and Takeda (2010), "Modeling of rebound phenomenon of a rigid ball
with friction and elastic effects", and its use in Tübingen's ``tt3d`` (``bounce_model``): an
instantaneous impact with Coulomb friction at the contact point. With the normal impulse
(per unit mass) ``(1 + e) |v_n|`` and the slip of the contact point ``v_s = v_t + ω × (−r n)``,
the ball *slides* through the impact when friction cannot stop the slip, and otherwise leaves
*rolling* (zero slip). With the inertia ``I = f m r²`` (f = 2/3, a hollow shell) the slip changes
by ``κ = 1 + 1/f`` times the tangential velocity change, so the ball rolls when
``α = μ (1 + e) |v_n| / |v_s| ≥ 1/κ`` (0.4 for the shell, tt3d's switch). Spin about the normal
is unchanged (no spinning friction). Written here because no maintained library has it; tt3d's
version is CasADi-symbolic and table-only, and this one takes any surface normal and a moving
surface (the paddle).
"""

from __future__ import annotations

import numpy as np


def nakashima_bounce(
    v_m_s: np.ndarray,
    w_rad_s: np.ndarray,
    *,
    restitution: float,
    friction: float,
    radius_m: float,
    normal: np.ndarray | None = None,
    surface_velocity_m_s: np.ndarray | None = None,
    inertia_factor: float = 2.0 / 3.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Outgoing velocity and spin of a ball hitting a surface, and whether it left rolling.

    Args:
        v_m_s, w_rad_s: incoming velocity and spin (world frame), shape (3,) or (N, 3).
        restitution: normal coefficient of restitution e.
        friction: Coulomb friction coefficient μ.
        radius_m: ball radius r.
        normal: the surface's unit normal toward the ball (default +z, the table).
        surface_velocity_m_s: the surface's velocity at the contact (default at rest).
        inertia_factor: I / (m r²); 2/3 for a hollow shell, 2/5 for a solid ball.

    Returns:
        (v_out, w_out, rolling): same shapes as the inputs; ``rolling`` is (N,) or a scalar bool array.
    """
    v = np.atleast_2d(np.asarray(v_m_s, float))
    w = np.atleast_2d(np.asarray(w_rad_s, float))
    n = np.array([0.0, 0.0, 1.0]) if normal is None else np.asarray(normal, float)
    n = n / np.linalg.norm(n)
    u = np.zeros(3) if surface_velocity_m_s is None else np.asarray(surface_velocity_m_s, float)
    rel = v - u
    vn = rel @ n  # < 0 when approaching
    vt = rel - vn[:, None] * n
    slip = vt + np.cross(w, -radius_m * n)
    slip_norm = np.linalg.norm(slip, axis=1)
    kappa = 1.0 + 1.0 / inertia_factor
    impulse = (1.0 + restitution) * np.abs(vn)  # normal impulse per unit mass
    rolling = friction * impulse * kappa >= slip_norm
    with np.errstate(invalid="ignore", divide="ignore"):
        dir_ = np.where(slip_norm[:, None] > 0.0, slip / np.where(slip_norm > 0.0, slip_norm, 1.0)[:, None], 0.0)
    dvt = np.where(rolling[:, None], -slip / kappa, -friction * impulse[:, None] * dir_)
    v_out = u + (-restitution * vn)[:, None] * n + vt + dvt
    w_out = w - np.cross(n, dvt) / (inertia_factor * radius_m)
    if np.ndim(v_m_s) == 1:
        return v_out[0], w_out[0], rolling[0]
    return v_out, w_out, rolling
