"""The ball launcher: ``ranges`` draws p0, v0 and spin w0 from uniform ranges (the paper's narrow launcher);
``whole_table`` draws where each ball crosses the striking plane and bounces, and solves for v0.

``whole_table``, one draw: p0 uniform over (``x_m``, ``whole_y_m``, ``whole_z_m``), the crossing
point (y, z) uniform over the strike window shrunk by ``whole_window_margin_m``, the bounce's x
uniform over ``whole_bounce_x_m``, then w0 from the spin ranges (when they have width). The launch
velocity is the one whose flight under the world's own force law and table bounce
(:func:`ttrobot.physics.shooting.solve_launch`) bounces at that x and crosses at that point. A draw
is kept when that flight exists, its launch speed is within ``whole_speed_m_s``, its bottom passes
``whole_net_clearance_m`` over the net and it bounces on the table (the bounce's y within the
table less a ball radius); otherwise the launcher draws again from the same generator (so a seed
still gives one throw). Not every draw of the window can be met at these speeds from that launch
height (a high crossing needs a steep bounce); the kept crossings cover the window, unevenly
(README: issue 13).
"""

from __future__ import annotations

import numpy as np

from ttrobot.config import Config, LauncherConfig
from ttrobot.errors import ConfigError


class Launcher:
    """Draws throws. ``cfg`` is the whole config for ``whole_table`` (it needs the physics); a
    :class:`LauncherConfig` alone serves ``ranges``."""

    def __init__(self, cfg: LauncherConfig | Config) -> None:
        full = cfg if isinstance(cfg, Config) else None
        lc = cfg.launcher if isinstance(cfg, Config) else cfg
        self.cfg = lc
        self._lo = np.array([lc.x_m[0], lc.y_m[0], lc.z_m[0], lc.vx_m_s[0], lc.vy_m_s[0], lc.vz_m_s[0]])
        self._hi = np.array([lc.x_m[1], lc.y_m[1], lc.z_m[1], lc.vx_m_s[1], lc.vy_m_s[1], lc.vz_m_s[1]])
        self._w_lo = np.array([lc.spin_x_rad_s[0], lc.spin_y_rad_s[0], lc.spin_z_rad_s[0]])
        self._w_hi = np.array([lc.spin_x_rad_s[1], lc.spin_y_rad_s[1], lc.spin_z_rad_s[1]])
        self._spins = bool(np.any(self._w_hi > self._w_lo))
        self._whole = lc.mode == "whole_table"
        if self._whole:
            if full is None:
                raise ConfigError("launcher.mode = 'whole_table' needs the whole config (the world's physics): "
                                  "build Launcher(cfg), not Launcher(cfg.launcher)")
            from ttrobot.physics.shooting import FlightModel  # noqa: PLC0415

            sw, m = full.strike_window, lc.whole_window_margin_m
            self._model = FlightModel.from_config(full)
            self._net_top = full.net.height_m + full.ball.radius_m + lc.whole_net_clearance_m if full.net.enabled else -np.inf
            self._y_table = (full.ball.radius_m, full.table.width_m - full.ball.radius_m)
            self._w_lo6 = np.array([lc.x_m[0], lc.whole_y_m[0], lc.whole_z_m[0], sw.y_min_m + m, sw.z_min_m + m,
                                    lc.whole_bounce_x_m[0]])
            self._w_hi6 = np.array([lc.x_m[1], lc.whole_y_m[1], lc.whole_z_m[1], sw.y_max_m - m, sw.z_max_m - m,
                                    lc.whole_bounce_x_m[1]])

    def sample(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One throw: launch position p0 (m), velocity v0 (m/s) and spin w0 (rad/s), world frame.

        ``ranges``: p0 and v0 are drawn first; w0 is drawn after them only when a spin range has width,
        so a spinless launcher takes from ``rng`` exactly what it took before spin existed.
        """
        if self._whole:
            return self._sample_whole(rng)
        x = rng.uniform(self._lo, self._hi)
        w0 = rng.uniform(self._w_lo, self._w_hi) if self._spins else self._w_lo.copy()
        return x[:3].copy(), x[3:].copy(), w0

    def _sample_whole(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        from ttrobot.physics.shooting import solve_launch  # noqa: PLC0415

        lc = self.cfg
        for _ in range(lc.whole_max_draws):
            d = rng.uniform(self._w_lo6, self._w_hi6)
            w0 = rng.uniform(self._w_lo, self._w_hi) if self._spins else self._w_lo.copy()
            p0 = d[:3].copy()
            got = solve_launch(p0, w0, float(d[5]), float(d[3]), float(d[4]), self._model, speed_m_s=lc.whole_speed_m_s)
            if got is None:
                continue
            v0, fl = got
            speed = float(np.linalg.norm(v0))
            if not lc.whole_speed_m_s[0] <= speed <= lc.whole_speed_m_s[1]:
                continue
            if not fl.net_z_m >= self._net_top:  # NaN (never over the net) is refused too
                continue
            if not self._y_table[0] <= fl.bounce_m[1] <= self._y_table[1]:
                continue
            return p0, v0, w0
        raise ConfigError(f"the whole-table launcher found no throw in {lc.whole_max_draws} draws "
                          "(launcher.whole_max_draws): widen launcher.whole_speed_m_s or whole_z_m, or use mode 'ranges'")
