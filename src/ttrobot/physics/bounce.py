"""The ball's bounce on the table: restitution on the normal, Coulomb friction or rolling on the tangent, pure numpy.

An impulse model of a sphere meeting a fixed plane (z up): the normal velocity reverses and is
scaled by the restitution e; the tangential impulse is Coulomb's, ``μ (1 + e) |v_z|`` per unit
mass, unless less already brings the contact point to rest (the ball leaves rolling). With the
contact point's slip ``u = v_t + ω × (−r ẑ)`` and ``κ = 1 + m r² / I`` (2.5 for the hollow shell),
the tangential impulse per unit mass is ``−u/κ`` (rolling) or ``−μ (1 + e) |v_z| û`` (sliding),
whichever is smaller.

Measured in our simulator (PyBullet, ``benchmarks``-style probe over launcher throws, v_z ≈ −3 m/s,
v_x ≈ −5 m/s): the normal law holds (e = 0.751 for 0.75 configured) and the tangential impulse is
the full Coulomb bound even where rolling would stop it sooner (Δv_x = 2.63 m/s where rolling caps
at 1.96): Bullet's friction row does not stop at the rolling condition within one contact step. The
model of the *simulated* table is therefore :attr:`TableBounce.rolling_cap` = False
(:meth:`TableBounce.from_config`); a real table keeps the cap. The tests hold the model to the simulator.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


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
        """From a :class:`ttrobot.config.Config`: ``table.restitution × ball.restitution``, frictions likewise."""
        t, b = cfg.table, cfg.ball  # type: ignore[attr-defined]
        return cls(float(t.restitution) * float(b.restitution), float(t.lateral_friction) * float(b.lateral_friction),
                   float(b.radius_m), rolling_cap=False)  # as the simulator bounces (module docstring)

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

    def jacobian_v(self, v_m_s: np.ndarray, w_rad_s: np.ndarray | None = None, eps: float = 1e-6) -> np.ndarray:
        """d(v_after)/d(v_before) (3, 3) by central differences (the law is piecewise smooth)."""
        v = np.asarray(v_m_s, float)
        J = np.empty((3, 3))
        for i in range(3):
            d = np.zeros(3)
            d[i] = eps
            J[:, i] = (self.apply(v + d, w_rad_s)[0] - self.apply(v - d, w_rad_s)[0]) / (2 * eps)
        return J
