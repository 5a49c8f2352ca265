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

:class:`TableBounce` is the same law for the table alone, as the estimators predict with it: with
``rolling_cap`` it is Nakashima's switch (rolling once friction can stop the slip); without it, the
tangential impulse is always Coulomb's bound, as the paper's simulated table gives (see
:meth:`TableBounce.from_config`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ttrobot.physics._bounce_kernel import bounce_floats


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


@dataclass(frozen=True)
class TableBounce:
    """Restitution ``e``, friction ``mu`` (the product of ball and table, as Bullet combines them), ball radius and κ."""

    restitution: float
    friction: float
    radius_m: float
    kappa: float = 2.5
    """1 + m r² / I: 2.5 for a hollow shell (I = 2/3 m r²)."""
    rolling_cap: bool = True
    """The tangential impulse stops where the contact point would roll (physics); False: always Coulomb's bound."""

    @classmethod
    def from_config(cls, cfg: object) -> TableBounce:
        """From a :class:`ttrobot.config.Config`, as the simulated table bounces.

        ``table.restitution × ball.restitution`` and the frictions likewise (Bullet multiplies them).
        Bullet combines rolling friction as ``rf_ball μ_table + rf_table μ_ball``: where that is zero
        (``configs/lab.toml``) the spin develops during the contact and the ball leaves rolling when
        friction can stop its slip, Nakashima's switch (measured in ``sim/validation.py``); where it is
        not (the paper's ball, rolling friction 1.0) the spin is braked and the slip never stops, so the
        tangential impulse is the full Coulomb bound (measured here: Δv_x 2.63 m/s where rolling would
        cap it at 1.96).
        """
        t, b = cfg.table, cfg.ball  # type: ignore[attr-defined]
        rolling = float(b.rolling_friction) * float(t.lateral_friction) + float(t.rolling_friction) * float(b.lateral_friction)
        return cls(float(t.restitution) * float(b.restitution), float(t.lateral_friction) * float(b.lateral_friction),
                   float(b.radius_m), rolling_cap=rolling == 0.0)

    def apply(self, v_m_s: np.ndarray, w_rad_s: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Velocity and spin just after the bounce, from those just before (shapes (3,) or (N, 3))."""
        v = np.array(v_m_s, float)
        w = np.zeros_like(v) if w_rad_s is None else np.array(w_rad_s, float)
        r = self.radius_m
        vz = v[..., 2].copy()
        # slip of the contact point (the ball's bottom, at -r z): v_t + w x (-r z) = (vx - r wy, vy + r wx)
        ux = v[..., 0] - r * w[..., 1]
        uy = v[..., 1] + r * w[..., 0]
        u = np.hypot(ux, uy)
        slide = self.friction * (1.0 + self.restitution) * np.abs(vz)
        roll = u / self.kappa
        mag = np.minimum(slide, roll) if self.rolling_cap else np.minimum(slide, u)
        scale = np.divide(mag, u, out=np.zeros_like(u), where=u > 0.0)
        jx, jy = -scale * ux, -scale * uy  # tangential impulse per unit mass
        v[..., 0] += jx
        v[..., 1] += jy
        v[..., 2] = -self.restitution * vz
        # angular impulse: (-r z) x J / I, with m r^2 / I = kappa - 1
        k = (self.kappa - 1.0) / r
        w[..., 0] += k * jy
        w[..., 1] -= k * jx
        return v, w

    def apply_scalar(self, vx: float, vy: float, vz: float, wx: float, wy: float,
                     wz: float) -> tuple[float, float, float, float, float, float]:
        """:meth:`apply` for one ball in floats, compiled (:mod:`ttrobot.physics._bounce_kernel`): the same floats as
        :meth:`apply_scalar_py` and :meth:`apply`, bit for bit (the launcher's search makes ~1000 a throw)."""
        return bounce_floats(vx, vy, vz, wx, wy, wz, self.radius_m, self.friction, self.restitution, self.kappa,
                             self.rolling_cap)

    def apply_scalar_py(self, vx: float, vy: float, vz: float, wx: float, wy: float,
                        wz: float) -> tuple[float, float, float, float, float, float]:
        """:meth:`apply` for one ball in Python floats: the same operations in the same order (the same floats, bit for
        bit; ``hypot`` is numpy's, as there), without the ~20 numpy calls on 3-vectors; the reference of
        :meth:`apply_scalar`."""
        r = self.radius_m
        ux = vx - r * wy
        uy = vy + r * wx
        u = float(np.hypot(ux, uy))
        slide = self.friction * (1.0 + self.restitution) * abs(vz)
        mag = _minimum(slide, u / self.kappa) if self.rolling_cap else _minimum(slide, u)
        scale = mag / u if u > 0.0 else 0.0
        jx, jy = -scale * ux, -scale * uy
        k = (self.kappa - 1.0) / r
        return vx + jx, vy + jy, -self.restitution * vz, wx + k * jy, wy - k * jx, wz

    def jacobian_v(self, v_m_s: np.ndarray, w_rad_s: np.ndarray | None = None, eps: float = 1e-6) -> np.ndarray:
        """d(v_after)/d(v_before) (3, 3) by central differences (the law is piecewise smooth)."""
        v = np.asarray(v_m_s, float)
        J = np.empty((3, 3))
        for i in range(3):
            d = np.zeros(3)
            d[i] = eps
            J[:, i] = (self.apply(v + d, w_rad_s)[0] - self.apply(v - d, w_rad_s)[0]) / (2 * eps)
        return J


def _minimum(a: float, b: float) -> float:
    """``np.minimum`` of two floats: NaN if either is."""
    if a != a or b != b:
        return math.nan
    return a if a <= b else b
