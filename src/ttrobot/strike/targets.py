"""Landing targets p_L: which are allowed (the opponent's half) and how experiments draw them."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ttrobot.config import Config
from ttrobot.errors import InputError


@dataclass(frozen=True)
class LandingRegion:
    """An axis-aligned rectangle of the playing surface (m, world frame)."""

    x_min_m: float
    x_max_m: float
    y_min_m: float
    y_max_m: float

    def contains(self, p_L: np.ndarray) -> bool:
        return bool(self.x_min_m <= p_L[0] <= self.x_max_m and self.y_min_m <= p_L[1] <= self.y_max_m)

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """``n`` points drawn uniformly from the rectangle, shape (n, 2)."""
        lo = np.array([self.x_min_m, self.y_min_m])
        hi = np.array([self.x_max_m, self.y_max_m])
        return rng.uniform(lo, hi, size=(n, 2))


def opponent_half(cfg: Config) -> LandingRegion:
    """The opponent's half of the playing surface, beyond the net: x in (L/2, L], y in [0, W]."""
    t = cfg.table
    return LandingRegion(t.length_m / 2, t.length_m, 0.0, t.width_m)


def target_region(cfg: Config) -> LandingRegion:
    """Where experiments draw targets: the opponent's half, ``[strike] target_margin_m`` inside its edges
    and ``target_net_margin_m`` beyond the net."""
    t, m = cfg.table, cfg.strike.target_margin_m
    return LandingRegion(t.length_m / 2 + cfg.strike.target_net_margin_m, t.length_m - m, m, t.width_m - m)


def check_target(cfg: Config, p_L: np.ndarray) -> np.ndarray:
    """``p_L`` as a float array (2,) if it is a point of the opponent's half; InputError otherwise."""
    p = np.asarray(p_L, dtype=float).reshape(-1)
    if p.shape != (2,) or not all(math.isfinite(float(v)) for v in p):
        raise InputError(f"landing target p_L = {p_L!r} must be two finite numbers (x, y) in metres")
    t = cfg.table
    half = opponent_half(cfg)
    if not (0.0 <= p[0] <= t.length_m and 0.0 <= p[1] <= t.width_m):
        raise InputError(
            f"landing target p_L = ({p[0]:.3f}, {p[1]:.3f}) m is off the table; the opponent's half is "
            f"x in ({half.x_min_m}, {half.x_max_m}], y in [{half.y_min_m}, {half.y_max_m}]"
        )
    if p[0] <= half.x_min_m:
        raise InputError(
            f"landing target p_L = ({p[0]:.3f}, {p[1]:.3f}) m is on the robot's own half (x <= {half.x_min_m} m, "
            f"the net); aim beyond it, x in ({half.x_min_m}, {half.x_max_m}]"
        )
    return p
