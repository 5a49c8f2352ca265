"""The ball's force law in flight (gravity, linear and quadratic drag, Magnus lift, spin decay), pure numpy.

``m dv/dt = m g − c_air v − ½ ρ C_D A |v| v + ½ ρ C_L A r (ω × v)`` and ``dω/dt = −k_w ω``, with
A = π r². The simulator applies it before every physics step and the estimators predict with it,
so both share one definition. Vectorised over leading axes: ``v`` and ``w`` may be (3,) or (N, 3).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class BallAero:
    """The force law's coefficients, per unit mass (so accelerations come out directly).

    Attributes:
        g_m_s2: gravity (positive number; acts along −z).
        k_lin_1_s: c_air / m (1/s).
        k_drag_1_m: ½ ρ C_D A / m (1/m), on |v| v.
        k_lift: ½ ρ C_L A r / m (dimensionless per rad), on ω × v.
        k_spin_1_s: k_w (1/s).
    """

    g_m_s2: float
    k_lin_1_s: float
    k_drag_1_m: float
    k_lift: float
    k_spin_1_s: float

    @classmethod
    def from_config(cls, cfg: object) -> BallAero:
        """From a :class:`ttrobot.config.Config` (``sim``, ``ball`` and ``air`` sections)."""
        sim, ball, air = cfg.sim, cfg.ball, cfg.air  # type: ignore[attr-defined]
        m, r = float(ball.mass_kg), float(ball.radius_m)
        area = math.pi * r * r
        return cls(
            g_m_s2=float(sim.gravity_m_s2),
            k_lin_1_s=float(air.c_air_n_s_m) / m,
            k_drag_1_m=0.5 * float(air.density_kg_m3) * float(air.drag_coefficient) * area / m,
            k_lift=0.5 * float(air.density_kg_m3) * float(air.lift_coefficient) * area * r / m,
            k_spin_1_s=float(air.spin_decay_1_s),
        )

    @property
    def linear_only(self) -> bool:
        """True when the law is the paper's (gravity and linear drag): closed forms apply."""
        return self.k_drag_1_m == 0.0 and self.k_lift == 0.0

    def acceleration(self, v_m_s: np.ndarray, w_rad_s: np.ndarray | None = None) -> np.ndarray:
        """dv/dt (m/s²) at velocity ``v`` and spin ``w`` (world frame), same shape as ``v``."""
        v = np.asarray(v_m_s, float)
        a = -self.k_lin_1_s * v
        a[..., 2] -= self.g_m_s2
        if self.k_drag_1_m or self.k_lift:
            a += _drag_lift(v, w_rad_s, self.k_drag_1_m, self.k_lift)
        return a

    def force_n(self, v_m_s: np.ndarray, w_rad_s: np.ndarray | None, mass_kg: float) -> np.ndarray:
        """The air's force on the ball (N), without gravity (which the simulator applies itself).

        The linear term's coefficient is multiplied by the mass before it meets ``v``, so that for
        the paper's law the force is ``-c_air v`` to the bit (m · (c_air / m) is c_air there).
        """
        v = np.asarray(v_m_s, float)
        f = -(self.k_lin_1_s * mass_kg) * v
        if self.k_drag_1_m or self.k_lift:
            f += mass_kg * _drag_lift(v, w_rad_s, self.k_drag_1_m, self.k_lift)
        return f

    def spin_rate(self, w_rad_s: np.ndarray) -> np.ndarray:
        """dω/dt (rad/s²) in flight."""
        return -self.k_spin_1_s * np.asarray(w_rad_s, float)


def _drag_lift(v: np.ndarray, w: np.ndarray | None, k_drag: float, k_lift: float) -> np.ndarray:
    """−k_drag |v| v + k_lift (ω × v). One vector (the simulator's every step) is done in floats:
    ``np.cross`` and ``np.linalg.norm`` on (3,) arrays took 100 µs per call here, the step itself 55 µs."""
    if v.ndim == 1:
        vx, vy, vz = float(v[0]), float(v[1]), float(v[2])
        d = -k_drag * math.sqrt(vx * vx + vy * vy + vz * vz)
        ax, ay, az = d * vx, d * vy, d * vz
        if k_lift and w is not None:
            wx, wy, wz = float(w[0]), float(w[1]), float(w[2])
            ax += k_lift * (wy * vz - wz * vy)
            ay += k_lift * (wz * vx - wx * vz)
            az += k_lift * (wx * vy - wy * vx)
        return np.array([ax, ay, az])
    out = -k_drag * np.sqrt(np.einsum("...i,...i->...", v, v))[..., None] * v
    if k_lift and w is not None:
        out = out + k_lift * np.cross(np.asarray(w, float), v)
    return out
