"""The ball launcher: draws p0 (above the opponent's end) and v0 from the configured uniform ranges."""

from __future__ import annotations

import numpy as np

from ttrobot.config import LauncherConfig


class Launcher:
    def __init__(self, cfg: LauncherConfig) -> None:
        self.cfg = cfg
        self._lo = np.array([cfg.x_m[0], cfg.y_m[0], cfg.z_m[0], cfg.vx_m_s[0], cfg.vy_m_s[0], cfg.vz_m_s[0]])
        self._hi = np.array([cfg.x_m[1], cfg.y_m[1], cfg.z_m[1], cfg.vx_m_s[1], cfg.vy_m_s[1], cfg.vz_m_s[1]])

    def sample(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """One throw: launch position p0 (m) and velocity v0 (m/s), world frame."""
        x = rng.uniform(self._lo, self._hi)
        return x[:3].copy(), x[3:].copy()
