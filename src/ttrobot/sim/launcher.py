"""The ball launcher: draws p0 (above the opponent's end), v0 and spin w0 from the configured uniform ranges."""

from __future__ import annotations

import numpy as np

from ttrobot.config import LauncherConfig


class Launcher:
    def __init__(self, cfg: LauncherConfig) -> None:
        self.cfg = cfg
        self._lo = np.array([cfg.x_m[0], cfg.y_m[0], cfg.z_m[0], cfg.vx_m_s[0], cfg.vy_m_s[0], cfg.vz_m_s[0]])
        self._hi = np.array([cfg.x_m[1], cfg.y_m[1], cfg.z_m[1], cfg.vx_m_s[1], cfg.vy_m_s[1], cfg.vz_m_s[1]])
        self._w_lo = np.array([cfg.spin_x_rad_s[0], cfg.spin_y_rad_s[0], cfg.spin_z_rad_s[0]])
        self._w_hi = np.array([cfg.spin_x_rad_s[1], cfg.spin_y_rad_s[1], cfg.spin_z_rad_s[1]])
        self._spins = bool(np.any(self._w_hi > self._w_lo))

    def sample(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One throw: launch position p0 (m), velocity v0 (m/s) and spin w0 (rad/s), world frame.

        p0 and v0 are drawn first; w0 is drawn after them only when a spin range has width, so
        a spinless launcher takes from ``rng`` exactly what it took before spin existed.
        """
        x = rng.uniform(self._lo, self._hi)
        w0 = rng.uniform(self._w_lo, self._w_hi) if self._spins else self._w_lo.copy()
        return x[:3].copy(), x[3:].copy(), w0
