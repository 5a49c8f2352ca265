"""The camera: ball positions at F_s with configurable noise, latency, dropped frames, outliers and clock jitter.

Its samples ``(t, p)`` are the only ball information any robot code may receive.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ttrobot.config import CameraConfig


class Sample(NamedTuple):
    """One camera sample: exposure time (s) and measured ball centre (m, world frame)."""

    t_s: float
    p_m: np.ndarray


class Camera:
    """Samples the ball at ``rate_hz`` from the launch on; samples are delivered ``latency_s`` late.

    The exposure times are the physics steps at or just after each frame time ``t0 + k / rate``;
    a sample's time stamp is the true exposure time.
    """

    def __init__(self, cfg: CameraConfig, rng: np.random.Generator) -> None:
        self.cfg = cfg
        self._rng = rng
        self._period = 1.0 / cfg.rate_hz
        self._t0 = 0.0
        self._next_k = 0
        self._taken: list[Sample] = []

    def start(self, t0: float) -> None:
        """Start the frame clock at ``t0`` (the launch)."""
        self._t0 = t0
        self._next_k = 0
        self._taken = []

    def observe(self, t: float, p_true: np.ndarray, step_dt: float) -> None:
        """Offer the world's state at time ``t``; the camera takes a frame when one is due."""
        due = self._t0 + self._next_k * self._period
        if t + 1e-9 * step_dt < due:
            return
        # a frame falls due at most once per step: the camera is slower than the physics
        self._next_k += 1
        if self.cfg.drop_probability > 0.0 and self._rng.random() < self.cfg.drop_probability:
            return
        p = np.array(p_true, dtype=float)
        if self.cfg.noise_std_m > 0.0:
            p = p + self._rng.normal(0.0, self.cfg.noise_std_m, size=3)
        # each draw only when its effect is on, so the paper's world keeps its random streams
        if self.cfg.outlier_probability > 0.0 and self._rng.random() < self.cfg.outlier_probability:
            u = self._rng.normal(size=3)
            lo, hi = self.cfg.outlier_distance_m
            p = np.asarray(p_true, float) + u / np.linalg.norm(u) * self._rng.uniform(lo, hi)
        stamp = float(t)
        if self.cfg.clock_jitter_s > 0.0:
            stamp += float(self._rng.normal(0.0, self.cfg.clock_jitter_s))
        self._taken.append(Sample(stamp, p))

    def delivered(self, t_now: float) -> list[Sample]:
        """Samples whose delivery time (exposure + latency) has come by ``t_now``."""
        lat = self.cfg.latency_s
        return [s for s in self._taken if s.t_s + lat <= t_now + 1e-12]

    @property
    def all_samples(self) -> list[Sample]:
        return list(self._taken)
