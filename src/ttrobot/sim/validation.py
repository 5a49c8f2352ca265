"""Measurements of the simulator against independent references: flight vs solve_ivp, table restitution, launcher.

The tests assert on these and ``benchmarks/check_physics.py`` prints them for the README.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ttrobot.config import Config
from ttrobot.physics.forces import BallAero
from ttrobot.rng import make_rng, throw_seeds
from ttrobot.sim.launcher import Launcher
from ttrobot.sim.throw import run_throw
from ttrobot.sim.world import World


@dataclass(frozen=True)
class FlightCheck:
    max_position_error_m: float
    max_bounce_time_error_s: float
    throws: int
    table_first: int = 0
    """Throws whose first contact was the table (the bounce time is compared on these)."""


def check_flight(cfg: Config, seed: int, throws: int) -> FlightCheck:
    """Pre-bounce flight of launcher throws against ``solve_ivp`` of the same force law (rtol 1e-11).

    The reference integrates position, velocity and spin under :class:`BallAero` (gravity, linear
    and quadratic drag, Magnus on the current spin, spin decay) from the launcher's p0, v0, w0.
    Every throw's flight is compared up to its first contact (table or net); the bounce time on
    the throws that meet the table first.
    """
    from scipy.integrate import solve_ivp  # noqa: PLC0415 (~0.5 s of import: only this measurement needs it)

    aero = BallAero.from_config(cfg)
    r = cfg.ball.radius_m
    launcher = Launcher(cfg)
    worst_p = worst_t = 0.0
    table_first = 0
    with World(cfg, with_arm=False) as w:
        for s in throw_seeds(seed, throws):
            p0, v0, w0 = launcher.sample(make_rng(s))
            w.launch_ball(p0, v0, w0)
            t0, n0 = w.t, len(w.contacts)
            ts, ps = [], []
            while not [e for e in w.contacts[n0:] if e.kind.startswith("ball")] and w.t - t0 < cfg.sim.max_episode_s:
                ts.append(w.t - t0)
                ps.append(w.ball_truth()[0])
                w.step()
            first = [e for e in w.contacts[n0:] if e.kind.startswith("ball")][:1]
            if not first:
                continue

            def rhs(_t: float, y: np.ndarray) -> np.ndarray:
                return np.r_[y[3:6], aero.acceleration(y[3:6], y[6:9]), aero.spin_rate(y[6:9])]

            def touch(_t: float, y: np.ndarray) -> float:
                return float(y[2] - r)

            touch.terminal = True  # type: ignore[attr-defined]
            touch.direction = -1  # type: ignore[attr-defined]
            sol = solve_ivp(rhs, (0.0, cfg.sim.max_episode_s), np.r_[p0, v0, w0], rtol=1e-11, atol=1e-12,
                            dense_output=True, events=touch)
            # the last recorded state is the step in which the contact was found: compare before it
            tt = np.array(ts[:-1])
            ref = sol.sol(tt)[:3].T
            worst_p = max(worst_p, float(np.abs(ref - np.array(ps[:-1])).max()))
            if first[0].kind == "ball-table" and len(sol.t_events[0]):
                table_first += 1
                worst_t = max(worst_t, abs(float(sol.t_events[0][0]) - (first[0].t_s - t0)))
    return FlightCheck(worst_p, worst_t, throws, table_first)


def measured_restitution(cfg: Config, drop_height_m: float) -> float:
    """Vertical bounce coefficient of the table for a ball dropped from rest (centre ``drop_height_m`` above contact).

    The velocities just before and after the touch are those of the recorded flights carried to the
    instant the ball's centre is at z = r (fine sub-steps of the same drag law), so the figure does
    not depend on where the touch fell within a physics step.
    """
    r = cfg.ball.radius_m
    aero = BallAero.from_config(cfg)

    def carry(p: np.ndarray, v: np.ndarray, h: float) -> np.ndarray:
        while p[2] > r:  # forward (h > 0) down to the touch, or backward (h < 0) from after it
            v = v + aero.acceleration(v) * h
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


def unplayable_reason(kinds_before: Sequence[str], table_points_m: Sequence[Any], crossing_m: Any,
                      cfg: Config) -> str:
    """Why a throw is not playable, from the simulator's truth ("" when it is): the ball must not touch the net,
    must bounce exactly once on the robot's half, then cross x = a inside the strike window.

    ``kinds_before``: the ball's contact kinds (``ball-table``, ``ball-net``, ...) up to the plane crossing;
    ``table_points_m``: where those table contacts were; ``crossing_m``: the crossing (None if it never crossed).
    """
    sw, half = cfg.strike_window, cfg.table.length_m / 2
    n_table = list(kinds_before).count("ball-table")
    if "ball-net" in kinds_before:
        return "net"
    if n_table != 1:
        return f"{n_table} bounces before the plane"
    if not 0.0 < float(table_points_m[0][0]) < half:
        return "bounce not on the robot's half"
    if crossing_m is None:
        return "never crossed the plane"
    if not (sw.y_min_m <= crossing_m[1] <= sw.y_max_m and sw.z_min_m <= crossing_m[2] <= sw.z_max_m):
        return "crossed outside the strike window"
    return ""


def check_launcher(cfg: Config, seed: int, throws: int) -> LauncherCheck:
    """Share of throws that clear the net, bounce once on the robot's half and cross x = a in the window."""
    failures: dict[str, int] = {}
    good = 0
    with World(cfg, with_arm=False) as w:
        for s in throw_seeds(seed, throws):
            res = run_throw(cfg, make_rng(s), w, stop_after_crossing=True)
            c = res.plane_crossing
            before = [e for e in res.contacts if c is None or e.t_s <= c.t_s]
            why = unplayable_reason([e.kind for e in before], [e.p_m for e in before if e.kind == "ball-table"],
                                    None if c is None else c.p_m, cfg)
            if why:
                failures[why] = failures.get(why, 0) + 1
            else:
                good += 1
    return LauncherCheck(throws, good, failures)


@dataclass(frozen=True)
class BounceCase:
    """One impact of the bounce grid: incoming state, Bullet's outgoing state, the model's."""

    surface: str
    speed_m_s: float
    angle_deg: float
    v_in: np.ndarray
    w_in: np.ndarray
    v_sim: np.ndarray
    w_sim: np.ndarray
    v_model: np.ndarray
    w_model: np.ndarray
    rolling: bool

    @property
    def dv_m_s(self) -> float:
        return float(np.linalg.norm(self.v_sim - self.v_model))

    @property
    def dw_rad_s(self) -> float:
        return float(np.linalg.norm(self.w_sim - self.w_model))


BOUNCE_SPEEDS_M_S = (2.0, 4.0, 6.0, 8.0)
BOUNCE_ANGLES_DEG = (15.0, 30.0, 45.0, 60.0)
BOUNCE_SPINS_RAD_S = (
    (0.0, -300.0, 0.0), (0.0, -150.0, 0.0), (0.0, 0.0, 0.0), (0.0, 150.0, 0.0), (0.0, 300.0, 0.0),  # top/back
    (0.0, 0.0, -120.0), (0.0, 0.0, 120.0),  # side (about the normal)
    (-150.0, 0.0, 0.0), (150.0, 0.0, 0.0),  # about the flight direction: slip across it
)


def _impact(w: World, aero: BallAero, contact_p: np.ndarray, v: np.ndarray, spin: np.ndarray,
            kind: str, normal: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
    """Fire the ball at ``contact_p`` (where its centre is when it touches); its state at the touch and after.

    The states just before and after the contact are carried to the touch (the ballistic
    interpolation of the world's contact time) with the flight law, so the result does not
    depend on where the touch fell within a physics step.
    """
    lead = 3.5 * w.dt
    w.launch_ball(contact_p - v * lead, v - aero.acceleration(v, spin) * lead, spin)
    hist = []
    n0 = len(w.contacts)
    for _ in range(40):
        hist.append((w.t, *w.ball_truth(), w.ball_spin()))
        w.step()
        if any(e.kind == kind for e in w.contacts[n0:]):
            break
    ev = [e for e in w.contacts[n0:] if e.kind == kind]
    if not ev:
        return None
    t_touch = ev[0].t_s
    t0, _, v0, w0 = hist[-1]
    v_in = v0 + aero.acceleration(v0, w0) * (t_touch - t0)
    for _ in range(40):  # until the contact is over, then one step clear of it
        w.step()
        if not [k for k in w._touching if k[0] == kind]:
            break
    w.step()
    t1, v1, w1 = w.t, w.ball_truth()[1], w.ball_spin()
    v_out = v1 - aero.acceleration(v1, w1) * (t1 - t_touch)
    w_out = w1 * np.exp(aero.k_spin_1_s * (t1 - t_touch))
    return v_in, w0, v_out, w_out


def check_table_bounce(cfg: Config, speeds: tuple[float, ...] = BOUNCE_SPEEDS_M_S,
                       angles_deg: tuple[float, ...] = BOUNCE_ANGLES_DEG,
                       spins: tuple[tuple[float, float, float], ...] = BOUNCE_SPINS_RAD_S) -> list[BounceCase]:
    """Bullet's table bounce over a grid of incoming speed, angle below the horizontal and spin,
    against :func:`ttrobot.physics.bounce.nakashima_bounce` with the table's e and μ.

    The ball flies toward the robot (−x) onto the middle of the robot's half.
    """
    from ttrobot.physics.bounce import nakashima_bounce  # noqa: PLC0415

    aero = BallAero.from_config(cfg)
    r = cfg.ball.radius_m
    e = cfg.table.restitution * cfg.ball.restitution  # Bullet multiplies the two bodies' values
    mu = cfg.table.lateral_friction * cfg.ball.lateral_friction
    contact_p = np.array([cfg.table.length_m / 4, cfg.table.width_m / 2, r])
    out = []
    with World(cfg, with_arm=False) as w:
        for s in speeds:
            for a in angles_deg:
                th = np.radians(a)
                v = s * np.array([-np.cos(th), 0.0, -np.sin(th)])
                for spin in spins:
                    res = _impact(w, aero, contact_p, v, np.array(spin), "ball-table", np.array([0.0, 0.0, 1.0]))
                    if res is None:
                        continue
                    v_in, w_in, v_out, w_out = res
                    vm, wm, roll = nakashima_bounce(v_in, w_in, restitution=e, friction=mu, radius_m=r)
                    out.append(BounceCase("table", s, a, v_in, w_in, v_out, w_out, vm, wm, bool(roll)))
    return out


PADDLE_SPEEDS_M_S = (2.0, 4.0, 6.0)
PADDLE_ANGLES_DEG = (30.0, 60.0)


def check_paddle_bounce(cfg: Config, speeds: tuple[float, ...] = PADDLE_SPEEDS_M_S,
                        angles_deg: tuple[float, ...] = PADDLE_ANGLES_DEG,
                        spins: tuple[tuple[float, float, float], ...] = BOUNCE_SPINS_RAD_S) -> list[BounceCase]:
    """The same grid onto the blade of the parked arm (held by its motors, face up), against the
    model with the paddle's e and μ. The model's blade is fixed; Bullet's recoils on the arm."""
    from ttrobot.physics.bounce import nakashima_bounce  # noqa: PLC0415

    aero = BallAero.from_config(cfg)
    r = cfg.ball.radius_m
    e = cfg.arm.paddle_restitution * cfg.ball.restitution
    mu = cfg.arm.paddle_lateral_friction * cfg.ball.lateral_friction
    out = []
    with World(cfg, with_arm=True) as w:
        assert w.arm is not None
        q = np.zeros(6)
        for s in speeds:
            for a in angles_deg:
                th = np.radians(a)
                v = s * np.array([-np.cos(th), 0.0, -np.sin(th)])
                for spin in spins:
                    w.arm.reset(q)
                    w.arm.hold(q)
                    p, rot = w.arm.paddle_pose()
                    n = rot[:, 2] if rot[2, 2] > 0 else -rot[:, 2]
                    contact_p = p + n * (r + cfg.arm.blade_thickness_m / 2)
                    res = _impact(w, aero, contact_p, v, np.array(spin), "ball-paddle", n)
                    if res is None:
                        continue
                    v_in, w_in, v_out, w_out = res
                    vm, wm, roll = nakashima_bounce(v_in, w_in, restitution=e, friction=mu, radius_m=r, normal=n)
                    out.append(BounceCase("paddle", s, a, v_in, w_in, v_out, w_out, vm, wm, bool(roll)))
    return out
