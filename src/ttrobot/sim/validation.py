"""Measurements of the simulator against independent references: flight vs solve_ivp, table restitution, launcher.

The tests assert on these and ``benchmarks/check_physics.py`` prints them for the README.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from ttrobot.config import Config
from ttrobot.rng import make_rng, throw_seeds
from ttrobot.sim.launcher import Launcher
from ttrobot.sim.throw import run_throw
from ttrobot.sim.world import World


@dataclass(frozen=True)
class FlightCheck:
    max_position_error_m: float
    max_bounce_time_error_s: float
    throws: int


def check_flight(cfg: Config, seed: int, throws: int) -> FlightCheck:
    """Pre-bounce flight of launcher throws against ``solve_ivp`` of m a = m g - c v (rtol 1e-11)."""
    k = cfg.air.c_air_n_s_m / cfg.ball.mass_kg
    g = cfg.sim.gravity_m_s2
    r = cfg.ball.radius_m
    launcher = Launcher(cfg.launcher)
    worst_p = worst_t = 0.0
    with World(cfg, with_arm=False) as w:
        for s in throw_seeds(seed, throws):
            p0, v0 = launcher.sample(make_rng(s))
            w.launch_ball(p0, v0)
            t0, n0 = w.t, len(w.contacts)
            ts, ps = [], []
            while not w.events("ball-table")[n0:] and w.t - t0 < cfg.sim.max_episode_s:
                ts.append(w.t - t0)
                ps.append(w.ball_truth()[0])
                w.step()
            table = [e for e in w.contacts[n0:] if e.kind == "ball-table"]
            if not table:
                continue

            def rhs(_t: float, y: np.ndarray) -> np.ndarray:
                return np.r_[y[3:], -k * y[3:] + np.array([0.0, 0.0, -g])]

            def touch(_t: float, y: np.ndarray) -> float:
                return float(y[2] - r)

            touch.terminal = True  # type: ignore[attr-defined]
            touch.direction = -1  # type: ignore[attr-defined]
            sol = solve_ivp(rhs, (0.0, cfg.sim.max_episode_s), np.r_[p0, v0], rtol=1e-11, atol=1e-12,
                            dense_output=True, events=touch)
            # the last recorded state is the step in which the contact was found: compare before it
            tt = np.array(ts[:-1])
            ref = sol.sol(tt)[:3].T
            worst_p = max(worst_p, float(np.abs(ref - np.array(ps[:-1])).max()))
            worst_t = max(worst_t, abs(float(sol.t_events[0][0]) - (table[0].t_s - t0)))
    return FlightCheck(worst_p, worst_t, throws)


def measured_restitution(cfg: Config, drop_height_m: float) -> float:
    """Vertical bounce coefficient of the table for a ball dropped from rest (centre ``drop_height_m`` above contact).

    The velocities just before and after the touch are those of the recorded flights carried to the
    instant the ball's centre is at z = r (fine sub-steps of the same drag law), so the figure does
    not depend on where the touch fell within a physics step.
    """
    r = cfg.ball.radius_m
    k = cfg.air.c_air_n_s_m / cfg.ball.mass_kg
    g = np.array([0.0, 0.0, -cfg.sim.gravity_m_s2])

    def carry(p: np.ndarray, v: np.ndarray, h: float) -> np.ndarray:
        while p[2] > r:  # forward (h > 0) down to the touch, or backward (h < 0) from after it
            v = v + (g - k * v) * h
            p = p + v * h
        return v

    with World(cfg, with_arm=False) as w:
        w.launch_ball(np.array([cfg.table.length_m / 3, cfg.table.width_m / 2, drop_height_m + r]), np.zeros(3))
        hist = []
        while not w.events("ball-table"):
            hist.append(w.ball_truth())
            w.step()
        p, v = hist[-2]
        v_in = carry(p.copy(), v.copy(), 1e-6)[2]
        for _ in range(4):
            w.step()
        p, v = w.ball_truth()
        v_out = carry(p.copy(), v.copy(), -1e-6)[2]
    return float(-v_out / v_in)


@dataclass(frozen=True)
class LauncherCheck:
    throws: int
    good: int
    failures: dict[str, int]

    @property
    def fraction(self) -> float:
        return self.good / self.throws


def check_launcher(cfg: Config, seed: int, throws: int) -> LauncherCheck:
    """Share of throws that clear the net, bounce once on the robot's half and cross x = a in the window."""
    sw, half = cfg.strike_window, cfg.table.length_m / 2
    failures: dict[str, int] = {}
    good = 0
    with World(cfg, with_arm=False) as w:
        for s in throw_seeds(seed, throws):
            res = run_throw(cfg, make_rng(s), w, stop_after_crossing=True)
            c = res.plane_crossing
            before = [e.kind for e in res.contacts if c is None or e.t_s <= c.t_s]
            why = ""
            if "ball-net" in before:
                why = "net"
            elif before.count("ball-table") != 1:
                why = f"{before.count('ball-table')} bounces before the plane"
            elif res.bounce is None or not 0.0 < res.bounce.p_m[0] < half:
                why = "bounce not on the robot's half"
            elif c is None:
                why = "never crossed the plane"
            elif not (sw.y_min_m <= c.p_m[1] <= sw.y_max_m and sw.z_min_m <= c.p_m[2] <= sw.z_max_m):
                why = "crossed outside the strike window"
            if why:
                failures[why] = failures.get(why, 0) + 1
            else:
                good += 1
    return LauncherCheck(throws, good, failures)
