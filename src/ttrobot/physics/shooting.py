"""The launch velocity that sends a ball through a chosen bounce and plane crossing: a shooting solve of the force law.

The whole-table launcher (``sim/launcher.py``) draws where a throw should bounce on the robot's
half and where it should cross the striking plane x = a, and asks :func:`solve_launch` for the
launch velocity v0 that does it, from the launch position p0 and spin w0. The flight is the
configured force law itself (:class:`~ttrobot.physics.forces.BallAero`: gravity, linear and
quadratic drag, Magnus lift on the decaying spin) integrated by RK4, with the table's bounce law
(:class:`~ttrobot.physics.bounce.TableBounce`, spin included) at the first contact; so the same
code serves the paper's world (linear drag) and the lab's (spin, Magnus). Newton's method on the
three unknowns of v0 against three conditions (the bounce's x, the crossing's y and z) starts
from the drag-free, frictionless closed form.

We wrote our own instead of calling ``scipy.integrate.solve_ivp`` / ``scipy.optimize.root``:
the flight has an impact in the middle (an event that changes the state), and a fixed-step RK4 in
plain floats costs ~1-3 ms per flight, a few times less than solve_ivp's event machinery here. That loop now
runs in numba (:mod:`ttrobot.physics._flight_kernel`, ~0.1 ms a flight: a correction's re-aim check flies one per
estimate within a 5 ms budget); ``FlightModel._fly_rk4`` stays as its reference, the same floats bit for bit.
The whole solve does too (:mod:`ttrobot.physics._launch_kernel`: the guesses, both airs' flights, Newton's residuals
and Jacobians; the 3x3 solve stays numpy's), ~1.5 → ~0.2 ms of CPU a whole-table throw; :meth:`FlightModel.fly_py`,
:func:`_guesses` and :func:`_newton` are the Python references (``solve_launch(..., reference=True)``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from ttrobot.physics.bounce import TableBounce
from ttrobot.physics.forces import BallAero


@dataclass(frozen=True)
class Flight:
    """What a flight did up to the plane x = a (all world frame; NaN where it did not happen)."""

    bounce_m: np.ndarray
    """Centre of the ball at its first table contact (z = r), shape (3,)."""
    bounce_t_s: float
    crossing_m: np.ndarray
    """Centre of the ball where it crosses x = a, shape (3,)."""
    crossing_t_s: float
    net_z_m: float
    """Height of the ball's centre where it passes over the net's plane (x = table length / 2)."""
    bounces: int
    """Table contacts before the crossing (0 or 1: the integration stops at a second)."""
    crossing_v_m_s: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    """The ball's velocity where it crosses x = a, shape (3,) (what a strike meets)."""


@dataclass(frozen=True)
class FlightModel:
    """The force law, the table's bounce and the geometry a flight needs."""

    aero: BallAero
    table: TableBounce
    radius_m: float
    plane_x_m: float
    net_x_m: float
    dt_s: float = 1.0 / 240.0
    """RK4 step (the flight's events are found within a step by the secant rule); tested against the closed form."""
    t_max_s: float = 3.0

    @classmethod
    def from_config(cls, cfg: object) -> FlightModel:
        """From a :class:`ttrobot.config.Config` (``sim``, ``ball``, ``air``, ``table``, ``strike_window``)."""
        c = cfg
        return cls(BallAero.from_config(c), TableBounce.from_config(c), float(c.ball.radius_m),  # type: ignore[attr-defined]
                   float(c.strike_window.plane_x_m), float(c.table.length_m) / 2.0)  # type: ignore[attr-defined]

    # ---------------------------------------------------------------- flight
    def _acc(self, v: tuple[float, float, float], w: tuple[float, float, float]) -> tuple[float, float, float]:
        a = self.aero
        vx, vy, vz = v
        ax, ay, az = -a.k_lin_1_s * vx, -a.k_lin_1_s * vy, -a.k_lin_1_s * vz - a.g_m_s2
        if a.k_drag_1_m:
            d = a.k_drag_1_m * math.sqrt(vx * vx + vy * vy + vz * vz)
            ax, ay, az = ax - d * vx, ay - d * vy, az - d * vz
        if a.k_lift:
            wx, wy, wz = w
            ax += a.k_lift * (wy * vz - wz * vy)
            ay += a.k_lift * (wz * vx - wx * vz)
            az += a.k_lift * (wx * vy - wy * vx)
        return ax, ay, az

    def _rk4(self, p: tuple[float, ...], v: tuple[float, ...], w: tuple[float, ...], h: float
             ) -> tuple[tuple[float, float, float], tuple[float, float, float], tuple[float, float, float]]:
        """One RK4 step of (p, v) with the spin decaying exactly (dω/dt = −k ω); unrolled floats (the hot loop)."""
        k = self.aero.k_spin_1_s
        if k:
            eh, ee = math.exp(-k * h / 2), math.exp(-k * h)
            wh = (w[0] * eh, w[1] * eh, w[2] * eh)
            we = (w[0] * ee, w[1] * ee, w[2] * ee)
        else:
            wh = we = w  # type: ignore[assignment]
        vx, vy, vz = v
        acc = self._acc
        a1 = acc((vx, vy, vz), w)  # type: ignore[arg-type]
        q = 0.5 * h
        v2 = (vx + q * a1[0], vy + q * a1[1], vz + q * a1[2])
        a2 = acc(v2, wh)  # type: ignore[arg-type]
        v3 = (vx + q * a2[0], vy + q * a2[1], vz + q * a2[2])
        a3 = acc(v3, wh)  # type: ignore[arg-type]
        v4 = (vx + h * a3[0], vy + h * a3[1], vz + h * a3[2])
        a4 = acc(v4, we)  # type: ignore[arg-type]
        s = h / 6.0
        pn = (p[0] + s * (vx + 2 * v2[0] + 2 * v3[0] + v4[0]), p[1] + s * (vy + 2 * v2[1] + 2 * v3[1] + v4[1]),
              p[2] + s * (vz + 2 * v2[2] + 2 * v3[2] + v4[2]))
        vn = (vx + s * (a1[0] + 2 * a2[0] + 2 * a3[0] + a4[0]), vy + s * (a1[1] + 2 * a2[1] + 2 * a3[1] + a4[1]),
              vz + s * (a1[2] + 2 * a2[2] + 2 * a3[2] + a4[2]))
        return pn, vn, we  # type: ignore[return-value]

    def _to_event(self, p: tuple[float, ...], v: tuple[float, ...], w: tuple[float, ...], h: float,
                  f: object) -> tuple[float, tuple[float, ...], tuple[float, ...], tuple[float, ...]]:
        """The sub-step s in (0, h] where ``f(p) = 0`` (f > 0 at the start), by the secant rule on RK4 sub-steps."""
        lo, hi = 0.0, h
        f_lo = f(p)  # type: ignore[operator]
        p_hi, v_hi, w_hi = self._rk4(p, v, w, h)
        f_hi = f(p_hi)  # type: ignore[operator]
        s, ps, vs, ws = hi, p_hi, v_hi, w_hi
        for _ in range(30):
            s = lo + (hi - lo) * f_lo / (f_lo - f_hi) if f_lo != f_hi else 0.5 * (lo + hi)
            ps, vs, ws = self._rk4(p, v, w, s)
            fs = f(ps)  # type: ignore[operator]
            if abs(fs) < 1e-12 or hi - lo < 1e-12:
                break
            if fs > 0:
                lo, f_lo = s, fs
            else:
                hi, f_hi = s, fs
        return s, ps, vs, ws

    @cached_property
    def prm(self) -> np.ndarray:
        """The compiled flight's parameters (:mod:`ttrobot.physics._launch_kernel`'s ``prm``)."""
        a, tb = self.aero, self.table
        return np.array([a.g_m_s2, a.k_lin_1_s, a.k_drag_1_m, a.k_lift, a.k_spin_1_s, self.radius_m, self.plane_x_m,
                         self.net_x_m, self.dt_s, self.t_max_s, tb.radius_m, tb.friction, tb.restitution, tb.kappa,
                         float(tb.rolling_cap)], float)

    def fly(self, p0_m: np.ndarray, v0_m_s: np.ndarray, w0_rad_s: np.ndarray | None = None) -> Flight:
        """The flight from ``p0, v0, w0`` until it crosses x = a (or bounces a second time, or ``t_max_s``).

        Compiled (:mod:`ttrobot.physics._launch_kernel`): the floats of :meth:`_fly_linear` in the paper's air, of
        :meth:`_fly_rk4` in any other, bit for bit (``tests/physics/test_launch_kernel.py``)."""
        from ttrobot.physics._launch_kernel import N_REC, fly_linear, fly_rk4  # noqa: PLC0415

        rec = np.empty(N_REC)
        w0 = np.zeros(3) if w0_rad_s is None else np.asarray(w0_rad_s, float).reshape(3)
        fly = fly_linear if self.aero.linear_only else fly_rk4
        fly(np.asarray(p0_m, float).reshape(3), np.asarray(v0_m_s, float).reshape(3), w0, self.prm, rec)
        return _flight(rec)

    def fly_py(self, p0_m: np.ndarray, v0_m_s: np.ndarray, w0_rad_s: np.ndarray | None = None) -> Flight:
        """:meth:`fly` in Python, the reference: :meth:`_fly_linear` in the paper's air, else :meth:`_fly_rk4`."""
        if self.aero.linear_only:
            return self._fly_linear(np.asarray(p0_m, float), np.asarray(v0_m_s, float),
                                    np.zeros(3) if w0_rad_s is None else np.asarray(w0_rad_s, float))
        return self._fly_rk4(p0_m, v0_m_s, w0_rad_s)

    def _fly_rk4(self, p0_m: np.ndarray, v0_m_s: np.ndarray, w0_rad_s: np.ndarray | None) -> Flight:
        """:meth:`fly` for any force law: RK4 steps, the bounce and the crossing found within their step."""
        r, a_x, net_x, h = self.radius_m, self.plane_x_m, self.net_x_m, self.dt_s
        p: tuple[float, ...] = tuple(float(x) for x in p0_m)
        v: tuple[float, ...] = tuple(float(x) for x in v0_m_s)
        w: tuple[float, ...] = (0.0, 0.0, 0.0) if w0_rad_s is None else tuple(float(x) for x in w0_rad_s)
        nan3 = np.full(3, np.nan)
        bounce, t_b, net_z, bounces, t = nan3, math.nan, math.nan, 0, 0.0
        while t < self.t_max_s:
            pn, vn, wn = self._rk4(p, v, w, h)
            if math.isnan(net_z) and p[0] > net_x >= pn[0]:
                s = (p[0] - net_x) / (p[0] - pn[0])
                net_z = p[2] + s * (pn[2] - p[2])
            if pn[2] < r and vn[2] < 0.0:  # the table (the ball is over it: the launcher keeps it so)
                s, pb, vb, wb = self._to_event(p, v, w, h, lambda q: q[2] - r)
                bounces += 1
                if bounces > 1:
                    break
                bounce, t_b = np.array(pb), t + s
                vo, wo = self.table.apply(np.array(vb), np.array(wb))
                p, v, w, t = (pb[0], pb[1], r), tuple(float(x) for x in vo), tuple(float(x) for x in wo), t + s
                continue
            if pn[0] <= a_x:
                s, pc, vc, _ = self._to_event(p, v, w, h, lambda q: q[0] - a_x)
                return Flight(bounce, t_b, np.array(pc), t + s, net_z, bounces, np.array(vc))
            p, v, w, t = pn, vn, wn, t + h
        return Flight(bounce, t_b, nan3, math.nan, net_z, bounces)


    def _fly_linear(self, p0: np.ndarray, v0: np.ndarray, w0: np.ndarray) -> Flight:
        """The paper's law (gravity and linear drag) in closed form, phase by phase (the same flight as :meth:`fly`'s RK4).

        In Python floats: each component as the 3-vector form computes it (the vertical terms added to x and y as
        zeros, in the same order), the same floats without ~30 numpy calls a phase (the launcher's Newton and the aim
        planner's incoming ball fly hundreds of times a throw)."""
        g, k, r = self.aero.g_m_s2, self.aero.k_lin_1_s, self.radius_m
        nan3 = np.full(3, np.nan)
        Vec = tuple[float, float, float]

        def pos(p: Vec, v: Vec, t: float) -> tuple[Vec, Vec]:
            if k == 0.0:
                zt = -0.5 * g * t * t
                return ((p[0] + v[0] * t + 0.0, p[1] + v[1] * t + 0.0, p[2] + v[2] * t + zt),
                        (v[0] + 0.0, v[1] + 0.0, v[2] + -g * t))
            e = math.exp(-k * t)
            vz = -g / k
            c = 1.0 - e
            return ((p[0] + 0.0 * t + (v[0] - 0.0) * c / k, p[1] + 0.0 * t + (v[1] - 0.0) * c / k,
                     p[2] + vz * t + (v[2] - vz) * c / k),
                    (0.0 + (v[0] - 0.0) * e, 0.0 + (v[1] - 0.0) * e, vz + (v[2] - vz) * e))

        def t_at_x(p: Vec, v: Vec, x: float) -> float:
            if v[0] >= 0.0:
                return math.inf
            u = 1.0 - k * (x - p[0]) / v[0] if k else 0.0
            if k == 0.0:
                return (x - p[0]) / v[0]
            return -math.log(u) / k if u > 0.0 else math.inf

        def t_at_floor(p: Vec, v: Vec, t_start: float) -> float:
            # falling through z = r: Newton from the drag-free root (z is concave in t, so it converges from the right)
            disc = v[2] * v[2] + 2.0 * g * (p[2] - r)
            if disc < 0.0:
                return math.inf
            t = (v[2] + math.sqrt(disc)) / g
            for _ in range(20):
                pz, vz = pos(p, v, t)
                step = (pz[2] - r) / vz[2] if vz[2] != 0.0 else 0.0
                t -= step
                if abs(step) < 1e-13:
                    break
            return t if t > t_start else math.inf

        P0: Vec = (float(p0[0]), float(p0[1]), float(p0[2]))
        V0: Vec = (float(v0[0]), float(v0[1]), float(v0[2]))
        net_z = math.nan
        t_net = t_at_x(P0, V0, self.net_x_m)
        t_b = t_at_floor(P0, V0, 0.0)
        t_plane = t_at_x(P0, V0, self.plane_x_m)
        if math.isfinite(t_net) and t_net < t_b:
            net_z = float(pos(P0, V0, t_net)[0][2])
        if t_plane <= t_b:
            if not math.isfinite(t_plane):
                return Flight(nan3, math.nan, nan3, math.nan, net_z, 0, nan3)
            pc, vc = pos(P0, V0, t_plane)
            return Flight(nan3, math.nan, np.array(pc), t_plane, net_z, 0, np.array(vc))
        pb_, vb = pos(P0, V0, t_b)
        pb: Vec = (pb_[0], pb_[1], r)
        vo6 = self.table.apply_scalar(vb[0], vb[1], vb[2], float(w0[0]), float(w0[1]), float(w0[2]))
        vo: Vec = (vo6[0], vo6[1], vo6[2])
        if math.isnan(net_z):
            t_n2 = t_at_x(pb, vo, self.net_x_m)
            if math.isfinite(t_n2):
                net_z = float(pos(pb, vo, t_n2)[0][2])
        t2 = t_at_x(pb, vo, self.plane_x_m)
        if not math.isfinite(t2) or t_b + t2 > self.t_max_s:
            return Flight(np.array(pb), t_b, nan3, math.nan, net_z, 1)
        if t_at_floor((pb[0] + 0.0, pb[1] + 0.0, pb[2] + 1e-12), vo, 1e-9) < t2:
            return Flight(np.array(pb), t_b, nan3, math.nan, net_z, 2)
        pc, vc = pos(pb, vo, t2)
        return Flight(np.array(pb), t_b, np.array(pc), t_b + t2, net_z, 1, np.array(vc))


def _guesses(p0: np.ndarray, w0: np.ndarray, bounce_x_m: float, cross_y_m: float, cross_z_m: float,
             model: FlightModel) -> list[np.ndarray]:
    """Drag-free launch velocities through the bounce x and the crossing (y, z), with the table's bounce law.

    For a flight of t1 to the bounce, gravity alone fixes vx and vz; the bounce law (friction
    included: it can take most of a slow ball's horizontal speed) gives the rebound, from which
    the crossing's height follows in closed form. The roots in t1 are bracketed on a grid and
    refined by bisection; vy is found by two fixed-point passes. Slowest first.
    """
    r, g = model.radius_m, model.aero.g_m_s2
    x0, y0, z0 = (float(x) for x in p0)
    a_x = model.plane_x_m
    if not a_x < bounce_x_m < x0:
        return []

    wx, wy, wz = (float(x) for x in w0)
    bounce = model.table.apply_scalar  # the table's law in floats (the same floats as its numpy form)

    def z_cross(t1: float) -> tuple[float, np.ndarray]:
        vx = -(x0 - bounce_x_m) / t1
        vz = (r - z0 + 0.5 * g * t1 * t1) / t1
        vy = (cross_y_m - y0) / (t1 * (1.0 + (bounce_x_m - a_x) / (x0 - bounce_x_m)))
        for _ in range(2):
            vo = bounce(vx, vy, vz - g * t1, wx, wy, wz)
            if vo[0] >= -1e-6:
                return math.nan, np.zeros(3)
            t2 = (bounce_x_m - a_x) / -vo[0]
            vy = (cross_y_m - y0 - vo[1] * t2) / t1 if t1 > 0 else vy
            vy = 0.5 * (vy + (cross_y_m - y0) / (t1 + t2))  # damped: the rebound's vy follows vy
        vo = bounce(vx, vy, vz - g * t1, wx, wy, wz)
        t2 = (bounce_x_m - a_x) / -vo[0] if vo[0] < 0 else math.nan
        return r + vo[2] * t2 - 0.5 * g * t2 * t2 - cross_z_m, np.array([vx, vy, vz])

    grid = np.linspace(0.08, 1.5, 48)
    vals = [z_cross(float(t))[0] for t in grid]
    out = []
    for i in range(len(grid) - 1):
        fa, fb = vals[i], vals[i + 1]
        if not (math.isfinite(fa) and math.isfinite(fb)) or fa * fb > 0:
            continue
        lo, hi = float(grid[i]), float(grid[i + 1])
        for _ in range(30):
            mid = 0.5 * (lo + hi)
            fm = z_cross(mid)[0]
            if not math.isfinite(fm):
                break
            if (fm > 0) == (fa > 0):
                lo, fa = mid, fm
            else:
                hi = mid
        out.append(z_cross(0.5 * (lo + hi))[1])
    out.sort(key=lambda v: float(np.linalg.norm(v)))
    return out


def _flight(rec: np.ndarray) -> Flight:
    """The :class:`Flight` of a compiled flight's record (:mod:`ttrobot.physics._launch_kernel`'s layout)."""
    return Flight(rec[0:3].copy(), float(rec[3]), rec[4:7].copy(), float(rec[7]), float(rec[8]), int(rec[9]),
                  rec[10:13].copy())


_GRID = np.linspace(0.08, 1.5, 48)
"""``_guesses``' grid of the flight time to the bounce (s)."""


def _guesses_compiled(p0: np.ndarray, w0: np.ndarray, bounce_x_m: float, cross_y_m: float, cross_z_m: float,
                      model: FlightModel) -> list[np.ndarray]:
    """:func:`_guesses`, its grid and bisections compiled (:func:`ttrobot.physics._launch_kernel.guesses`); the sort
    by ``np.linalg.norm`` as there (a stable sort of the same list)."""
    from ttrobot.physics._launch_kernel import guesses  # noqa: PLC0415

    out = [v.copy() for v in guesses(p0, w0, float(bounce_x_m), float(cross_y_m), float(cross_z_m), _GRID, model.prm)]
    out.sort(key=lambda v: float(np.linalg.norm(v)))
    return out


def solve_launch(p0_m: np.ndarray, w0_rad_s: np.ndarray, bounce_x_m: float, cross_y_m: float, cross_z_m: float,
                 model: FlightModel, *, speed_m_s: tuple[float, float] | None = None,
                 tol_m: float = 1e-5, max_iter: int = 12, reference: bool = False) -> tuple[np.ndarray, Flight] | None:
    """The launch velocity (m/s) whose flight from ``p0`` with spin ``w0`` bounces at x = ``bounce_x_m`` and
    crosses x = a at (``cross_y_m``, ``cross_z_m``), and that flight; None when Newton's method finds none.

    The guesses and Newton's residuals and Jacobians run compiled (:mod:`ttrobot.physics._launch_kernel`; ~2.5 ms
    of CPU a throw in Python floats); ``reference=True`` runs :func:`_guesses` and :func:`_newton` in Python, the
    same floats bit for bit (``tests/physics/test_launch_kernel.py``)."""
    p0 = np.asarray(p0_m, float)
    w0 = np.asarray(w0_rad_s, float)
    goal = np.array([bounce_x_m, cross_y_m, cross_z_m])
    if not reference:
        for v in _guesses_compiled(p0, w0, bounce_x_m, cross_y_m, cross_z_m, model):
            if speed_m_s is not None and not speed_m_s[0] * 0.9 <= float(np.linalg.norm(v)) <= speed_m_s[1] * 1.1:
                continue
            got = _newton_compiled(v, p0, w0, goal, model, tol_m, max_iter)
            if got is not None:
                return got
        return None

    def resid(vv: np.ndarray) -> tuple[np.ndarray, Flight]:
        fl = model.fly_py(p0, vv, w0)
        if fl.bounces != 1:
            return np.full(3, np.nan), fl
        return np.array([fl.bounce_m[0], fl.crossing_m[1], fl.crossing_m[2]]) - goal, fl

    for v in _guesses(p0, w0, bounce_x_m, cross_y_m, cross_z_m, model):
        if speed_m_s is not None and not speed_m_s[0] * 0.9 <= float(np.linalg.norm(v)) <= speed_m_s[1] * 1.1:
            continue
        got = _newton(v, resid, tol_m, max_iter)
        if got is not None:
            return got
    return None


def _newton_compiled(v: np.ndarray, p0: np.ndarray, w0: np.ndarray, goal: np.ndarray, model: FlightModel,
                     tol_m: float, max_iter: int) -> tuple[np.ndarray, Flight] | None:
    """:func:`_newton` with each residual and Jacobian compiled
    (:func:`ttrobot.physics._launch_kernel.newton_eval_linear`); the solve and the step as there (numpy's LAPACK)."""
    from ttrobot.physics._launch_kernel import DONE, MORE, N_REC, newton_eval_linear, newton_eval_rk4  # noqa: PLC0415

    newton_eval, prm = newton_eval_linear if model.aero.linear_only else newton_eval_rk4, model.prm

    F, J, rec = np.empty(3), np.empty((3, 3)), np.empty(N_REC)
    st = newton_eval(v, p0, w0, goal, tol_m, prm, max_iter > 0, F, J, rec)
    for it in range(max_iter):
        if st != MORE:
            return (v, _flight(rec)) if st == DONE else None
        got = _step(v, J, F)
        if got is None:
            return None
        v = got
        st = newton_eval(v, p0, w0, goal, tol_m, prm, it + 1 < max_iter, F, J, rec)
    return (v, _flight(rec)) if st == DONE else None


def _newton(v: np.ndarray, resid: object, tol_m: float, max_iter: int) -> tuple[np.ndarray, Flight] | None:
    F, fl = resid(v)  # type: ignore[operator]
    eps = 1e-5
    for _ in range(max_iter):
        if not np.all(np.isfinite(F)):
            return None
        if float(np.max(np.abs(F))) < tol_m:
            return v, fl
        J = np.empty((3, 3))
        for i in range(3):
            d = np.zeros(3)
            d[i] = eps
            Fi, _ = resid(v + d)  # type: ignore[operator]
            if not np.all(np.isfinite(Fi)):
                return None
            J[:, i] = (Fi - F) / eps
        got = _step(v, J, F)
        if got is None:
            return None
        v = got
        F, fl = resid(v)  # type: ignore[operator]
    return (v, fl) if np.all(np.isfinite(F)) and float(np.max(np.abs(F))) < tol_m else None


def _step(v: np.ndarray, J: np.ndarray, F: np.ndarray) -> np.ndarray | None:
    """Newton's next v from the Jacobian J and residual F (None where J is singular), at most 1.5 m/s a step."""
    try:
        step = np.linalg.solve(J, -F)
    except np.linalg.LinAlgError:
        return None
    scale = min(1.0, 1.5 / max(float(np.max(np.abs(step))), 1e-12))
    return v + scale * step
