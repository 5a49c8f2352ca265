"""Time parameterisation of a joint-space path: synchronised trapezoidal profiles, rest to rest per segment.

Each straight segment of the planner's path is traversed as ``q(t) = q_a + s(t) (q_b - q_a)``
with ``s`` a trapezoidal (or, if short, triangular) profile from rest to rest. The profile's top
speed and acceleration are the largest that keep every joint within its velocity and acceleration
limits, so all joints start and stop together and the segment takes the least time any
straight-line, rest-to-rest motion can: the limiting joint runs bang-coast-bang. Stopping at each
waypoint keeps the executed motion exactly on the path the collision checker validated; the
planner's simplified paths from the ready pose are almost always a single segment.
:func:`time_parameterize_torque` keeps the profile and chooses its acceleration from the arm's own model of its
torques instead of fixed per-joint limits (the whole-table launcher's moves; issue 13).

We wrote this instead of using a TOPP library: the profile is closed-form, microseconds to
compute, and exact on the checked path, none of which a general path-following solver offers here.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from typing import NamedTuple

import numpy as np

from ttrobot.planning._timing_kernel import PACKED_HEAD, PACKED_SEGMENT, leading_good, path_bounds, peak_share


class _Segment(NamedTuple):
    """One rest-to-rest trapezoid of s over [0, 1] (immutable; a named tuple: a plan makes a few, each ~0.3 us)."""

    t0_s: float
    q_a: np.ndarray
    dq: np.ndarray
    s_dot_max: float
    s_ddot_max: float
    t_acc_s: float
    t_coast_s: float
    duration_s: float


class Trajectory:
    """A time-parameterised joint trajectory made of rest-to-rest synchronised trapezoids.

    ``sample(t)`` gives ``(q, qd, qdd)`` (rad, rad/s, rad/s^2, each shape (6,)); before 0 it holds the
    start, after :attr:`duration_s` it holds the end (zero velocity and acceleration).
    """

    def __init__(self, waypoints: np.ndarray, segments: list[_Segment]) -> None:
        self.waypoints = np.asarray(waypoints, float)
        self._segs = segments
        self._starts = np.array([s.t0_s for s in segments]) if segments else np.zeros(0)
        self.duration_s = float(segments[-1].t0_s + segments[-1].duration_s) if segments else 0.0

    @property
    def packed(self) -> np.ndarray:
        """The trajectory as one read-only float64 array, for compiled controllers
        (:func:`ttrobot.planning._timing_kernel.sample_packed` samples it as :meth:`sample` does; made at the first ask)."""
        p = self.__dict__.get("_packed")
        if p is None:
            p = self._packed = packed_trajectory(self.waypoints[0], self.waypoints[-1], self.duration_s, self._segs)
        return p

    @property
    def q_start(self) -> np.ndarray:
        return self.waypoints[0].copy()

    @property
    def q_end(self) -> np.ndarray:
        return self.waypoints[-1].copy()

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position, velocity and acceleration at time ``t`` (s) since the trajectory's start."""
        if not self._segs or t <= 0.0:
            return self.waypoints[0].copy(), np.zeros(6), np.zeros(6)
        if t >= self.duration_s:
            return self.waypoints[-1].copy(), np.zeros(6), np.zeros(6)
        if len(self._segs) == 1:  # the common case (a straight motion): no search
            g = self._segs[0]
        else:
            k = int(np.searchsorted(self._starts, t, side="right")) - 1
            g = self._segs[max(k, 0)]
        s, sd, sdd = _profile(t - g.t0_s, g)
        return g.q_a + s * g.dq, sd * g.dq, sdd * g.dq

    def sample_many(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``sample`` at each of ``t`` (T,): arrays (T, 6), vectorised (the online re-targeting checks whole tails)."""
        t = np.asarray(t, float)
        n = len(t)
        if not self._segs:
            return np.repeat(self.waypoints[:1], n, axis=0), np.zeros((n, 6)), np.zeros((n, 6))
        k = np.clip(np.searchsorted(self._starts, t, side="right") - 1, 0, len(self._segs) - 1)
        segs = self._segs
        t0 = self._starts[k]
        a = np.array([g.s_ddot_max for g in segs])[k]
        v = np.array([g.s_dot_max for g in segs])[k]
        ta = np.array([g.t_acc_s for g in segs])[k]
        tc = np.array([g.t_coast_s for g in segs])[k]
        dur = np.array([g.duration_s for g in segs])[k]
        qa = np.array([g.q_a for g in segs])[k]
        dq = np.array([g.dq for g in segs])[k]
        tau = t - t0
        rem = np.maximum(dur - tau, 0.0)
        acc, coast = tau < ta, (tau >= ta) & (tau < ta + tc)
        s = np.where(acc, 0.5 * a * tau * tau, np.where(coast, 0.5 * a * ta * ta + v * (tau - ta), 1.0 - 0.5 * a * rem * rem))
        sd = np.where(acc, a * tau, np.where(coast, v, a * rem))
        sdd = np.where(acc, a, np.where(coast, 0.0, -a))
        q, qd, qdd = qa + s[:, None] * dq, sd[:, None] * dq, sdd[:, None] * dq
        before, after = t <= 0.0, t >= self.duration_s
        q[before], q[after] = self.waypoints[0], self.waypoints[-1]
        qd[before | after] = 0.0
        qdd[before | after] = 0.0
        return q, qd, qdd


def packed_trajectory(q_start: np.ndarray, q_end: np.ndarray, duration_s: float,
                      segments: list[_Segment] | tuple[()] = ()) -> np.ndarray:
    """The packed layout of :mod:`ttrobot.planning._timing_kernel` (read-only): no segments is a hold of ``q_start``."""
    p = np.empty(PACKED_HEAD + PACKED_SEGMENT * len(segments))
    p[0], p[1], p[2] = len(segments), 0.0, duration_s
    p[3:9], p[9:15] = q_start, q_end
    for k, g in enumerate(segments):
        b = PACKED_HEAD + k * PACKED_SEGMENT
        p[b:b + 6] = (g.t0_s, g.s_ddot_max, g.s_dot_max, g.t_acc_s, g.t_coast_s, g.duration_s)
        p[b + 6:b + 12], p[b + 12:b + 18] = g.q_a, g.dq
    p.setflags(write=False)
    return p


def _profile(tau: float, g: _Segment) -> tuple[float, float, float]:
    """s, ds/dt, d2s/dt2 of one segment's trapezoid at ``tau`` after its start."""
    a, v, ta, tc = g.s_ddot_max, g.s_dot_max, g.t_acc_s, g.t_coast_s
    if tau < ta:
        return 0.5 * a * tau * tau, a * tau, a
    if tau < ta + tc:
        return 0.5 * a * ta * ta + v * (tau - ta), v, 0.0
    rem = max(g.duration_s - tau, 0.0)
    return 1.0 - 0.5 * a * rem * rem, a * rem, -a


def time_parameterize(path: np.ndarray, v_max: np.ndarray, a_max: np.ndarray) -> Trajectory:
    """The fastest rest-to-rest synchronised trapezoid along each segment of ``path`` (M, 6).

    Args:
        path: waypoints (rad), shape (M, 6), M >= 1.
        v_max: per-joint velocity limit (rad/s), shape (6,), > 0.
        a_max: per-joint acceleration limit (rad/s^2), shape (6,), > 0.
    """
    P = np.atleast_2d(np.asarray(path, float))
    v = np.asarray(v_max, float).tolist()
    acc = np.asarray(a_max, float).tolist()
    segs: list[_Segment] = []
    t = 0.0
    for qa, dq, mag in _moving_segments(P):
        V = _along(v, mag)  # top speed of s, 1/s
        A = _along(acc, mag)  # top acceleration of s, 1/s^2
        segs.append(_trapezoid(t, qa, dq, V, A))  # (a triangle when V cannot be reached within half the segment)
        t += segs[-1].duration_s
    return Trajectory(P, segs)


InverseDynamicsModel = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]
"""``(q, qd, qdd) -> tau`` (N m), shapes (6,): the arm's model of itself (``ArmHandle.inverse_dynamics``)."""


def time_parameterize_torque(path: np.ndarray, v_max: np.ndarray, a_max: np.ndarray, dynamics: InverseDynamicsModel,
                             tau_limit: np.ndarray, a_cap: np.ndarray, friction: np.ndarray | None = None,
                             n_grid: int = 11) -> Trajectory:
    """Like :func:`time_parameterize`, but each segment's acceleration is the largest its torques allow.

    The profile is the same synchronised rest-to-rest trapezoid, so the motion stays exactly on the checked path;
    only its acceleration ``A`` (of the path parameter s) is chosen otherwise: the largest, up to ``a_cap`` per joint,
    for which the arm's own model needs at most ``tau_limit`` (N m, per joint) at every point of the segment.
    Along a straight segment ``q(s) = q_a + s dq`` the model's torque is exactly
    ``tau = s'' M(q) dq + s'^2 C(q, dq) dq + g(q) + b s' dq`` (inverse dynamics is linear in qdd and quadratic in
    qd), so three model calls per grid point (``n_grid`` points, linearly interpolated between) give the torque of
    any ``A`` without calling the model again; ``A`` is searched on that (:func:`_largest_acceleration`). A segment whose fixed-limit
    acceleration (``a_max``, :func:`time_parameterize`'s) already asks for more than ``tau_limit`` (gravity alone can)
    keeps it: this timing is never slower than that one.

    Args:
        path, v_max, a_max: as :func:`time_parameterize`.
        dynamics: the arm's inverse dynamics, ``(q, qd, qdd) -> tau``.
        tau_limit: per-joint torque the timed motion may ask of each motor (N m), shape (6,), > 0.
        a_cap: per-joint acceleration never exceeded (rad/s^2), shape (6,), >= ``a_max``.
        friction: per-joint viscous friction (N m s/rad) the drives also overcome (the tracker's feed-forward).
    """
    P = np.atleast_2d(np.asarray(path, float))
    v = np.asarray(v_max, float)
    acc = np.asarray(a_max, float)
    cap = np.maximum(np.asarray(a_cap, float), acc)
    # C-contiguous float arrays, as the compiled search takes them (m, c, g, f and the candidates are made so)
    lim = np.ascontiguousarray(tau_limit, dtype=np.float64)
    b = np.zeros(6) if friction is None else np.asarray(friction, float)
    s_grid = linspace(0.0, 1.0, n_grid)
    seg_terms = getattr(dynamics, "segment_terms", None)  # a compiled model's: the points and the three terms at once
    terms = model_terms(dynamics) if seg_terms is None else None
    segs: list[_Segment] = []
    t = 0.0
    vl, accl, capl = v.tolist(), acc.tolist(), cap.tolist()
    for qa, dq, mag in _moving_segments(P):
        V, A0, A_hi = _along(vl, mag), _along(accl, mag), _along(capl, mag)
        if seg_terms is not None:
            g, m, c = seg_terms(qa, dq, s_grid)
        else:
            assert terms is not None
            Q = qa[None, :] + s_grid[:, None] * dq[None, :]
            T = terms(Q, dq)
            g = T[:n_grid]
            m, c = T[n_grid:2 * n_grid] - g, T[2 * n_grid:] - g
        f = b * dq
        A = _largest_acceleration(s_grid, m, c, g, f, lim, V, A0, A_hi)
        segs.append(_trapezoid(t, qa, dq, V, A))
        t += segs[-1].duration_s
    return Trajectory(P, segs)


GridTerms = Callable[[np.ndarray, np.ndarray], np.ndarray]
"""``(Q, dq) -> T`` (3G, 6): the model's ``tau(q, 0, 0)`` at each row of Q (G, 6), then ``tau(q, 0, dq)``, then
``tau(q, dq, 0)`` (the torque timing's three terms along a segment of direction dq)."""


def model_terms(dynamics: InverseDynamicsModel) -> GridTerms:
    """The model's terms along a segment (:data:`GridTerms`): a compiled model's own ``grid_terms`` (one call,
    :class:`ttrobot.planning.dynamics.ChainModel`); Bullet's through the arm's ``inverse_dynamics_rows`` when
    ``dynamics`` is its bound ``inverse_dynamics`` (the same floats as its calls, without their per-call glue); else
    ``dynamics`` called at each row and term."""
    grid = getattr(dynamics, "grid_terms", None)
    if grid is not None:
        return grid  # type: ignore[no-any-return]
    rows = getattr(getattr(dynamics, "__self__", None), "inverse_dynamics_rows", None)
    if rows is None:
        def rows(Q: np.ndarray, QD: np.ndarray, QDD: np.ndarray) -> np.ndarray:
            return np.array([dynamics(q, qd, qdd) for q, qd, qdd in zip(Q, QD, QDD)])

    def terms(Q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        Z = np.zeros_like(Q)
        D = np.broadcast_to(dq, Q.shape)
        return rows(np.concatenate((Q, Q, Q)), np.concatenate((Z, Z, D)), np.concatenate((Z, D, Z)))  # type: ignore[no-any-return]
    return terms


_LINSPACE: dict[int, np.ndarray] = {}


def linspace(start: float, stop: float, num: int) -> np.ndarray:
    """``np.linspace(start, stop, num)`` for float ends and ``num`` >= 2, the same floats (its own arithmetic: the
    arange times the step, plus the start, the last set to ``stop``) without its ~5 us of argument handling; a fresh
    array. The unit interval's grids (up to 4096 points) are kept, copied out."""
    if start == 0.0 and stop == 1.0 and num <= 4096:
        base = _LINSPACE.get(num)
        if base is None:
            base = _LINSPACE[num] = np.linspace(0.0, 1.0, num)
        return base.copy()
    step = (stop - start) / (num - 1)
    if step == 0.0 or not math.isfinite(step):
        return np.linspace(start, stop, num)
    y = np.arange(num, dtype=np.float64)
    y *= step
    y += start
    y[-1] = stop
    return y


def duration_bounds(path: np.ndarray, v_max: np.ndarray, a_max: np.ndarray, a_cap: np.ndarray) -> tuple[float, float]:
    """Bounds (s) on :func:`time_parameterize_torque`'s duration of ``path`` (M, 6), without its model calls: each
    segment's acceleration lies between the fixed limits' (``a_max``, :func:`time_parameterize`'s: the upper bound) and
    ``a_cap``'s (the lower). Exact to rounding (~1e-16 s): a caller deciding by them keeps a margin. Compiled
    (:func:`ttrobot.planning._timing_kernel.path_bounds`: the floats of :func:`duration_bounds_reference`, the agent
    asks at every sample it waits on)."""
    P = np.atleast_2d(np.ascontiguousarray(path, dtype=np.float64))
    f = np.ascontiguousarray
    if P.ndim != 2 or P.shape[1] != 6:
        return duration_bounds_reference(path, v_max, a_max, a_cap)
    return path_bounds(P, f(v_max, dtype=np.float64), f(a_max, dtype=np.float64), f(a_cap, dtype=np.float64))


def duration_bounds_reference(path: np.ndarray, v_max: np.ndarray, a_max: np.ndarray,
                              a_cap: np.ndarray) -> tuple[float, float]:
    """:func:`duration_bounds` in Python floats (the readable reference the compiled pass is tested against)."""
    P = np.atleast_2d(np.asarray(path, float))
    v = np.asarray(v_max, float)
    acc = np.asarray(a_max, float)
    cap = np.maximum(np.asarray(a_cap, float), acc)
    vl, accl, capl = v.tolist(), acc.tolist(), cap.tolist()
    lo = hi = 0.0
    for _, _, mag in _moving_segments(P):
        V, A0 = _along(vl, mag), _along(accl, mag)
        A_hi = max(_along(capl, mag), A0)
        lo += _trapezoid_duration(V, A_hi)
        hi += _trapezoid_duration(V, A0)
    return lo, hi


def _moving_segments(P: np.ndarray) -> Iterator[tuple[np.ndarray, np.ndarray, list[float]]]:
    """The segments of the path ``P`` (M, 6) along which some joint moves: (q_a, dq, |dq| as floats)."""
    for qa, qb in zip(P[:-1], P[1:]):
        dq = qb - qa
        mag = [abs(x) for x in dq.tolist()]
        if any(m > 0.0 for m in mag):
            yield qa, dq, mag


def _along(limit: list[float], mag: list[float]) -> float:
    """The path parameter's limit (1/s, 1/s^2) from a per-joint one (rad/s, rad/s^2) along a segment: the tightest
    moving joint's (in floats: six divisions and their least, numpy's floats without its dispatch)."""
    return min([lim / m for lim, m in zip(limit, mag) if m > 0.0])


def _trapezoid_duration(V: float, A: float) -> float:
    """:func:`_trapezoid`'s duration alone."""
    if V * V / A >= 1.0:
        return 2.0 * math.sqrt(1.0 / A)
    ta = V / A
    return 2 * ta + (1.0 / V - ta)


def _trapezoid(t0: float, qa: np.ndarray, dq: np.ndarray, V: float, A: float) -> _Segment:
    """The rest-to-rest trapezoid (or triangle) of s over [0, 1] with top speed ``V`` and acceleration ``A``."""
    if V * V / A >= 1.0:
        ta = math.sqrt(1.0 / A)
        V = A * ta
        tc = 0.0
    else:
        ta = V / A
        tc = 1.0 / V - ta
    return _Segment(t0, qa.copy(), dq, V, A, ta, tc, 2 * ta + tc)


def _peak_share(s_grid: np.ndarray, m: np.ndarray, c: np.ndarray, g: np.ndarray, f: np.ndarray, lim: np.ndarray,
                V: float, A: np.ndarray) -> np.ndarray:
    """:func:`_peak_share_numpy`, compiled (:mod:`ttrobot.planning._timing_kernel`: the same floats, bit for bit)."""
    s_grid, m, c, g, f, lim, A = (np.ascontiguousarray(x, dtype=np.float64) for x in (s_grid, m, c, g, f, lim, A))
    return peak_share(s_grid, m, c, g, f, lim, float(V), A)


def _peak_share_numpy(s_grid: np.ndarray, m: np.ndarray, c: np.ndarray, g: np.ndarray, f: np.ndarray, lim: np.ndarray,
                      V: float, A: np.ndarray) -> np.ndarray:
    """For each acceleration of ``A`` (K,): the largest |tau_i| / lim_i along the trapezoid (V, A), at the grid and on
    both sides of each phase switch (+A | 0 | -A; a triangle's +A | -A), the model interpolated linearly between."""
    A = np.asarray(A, float)[:, None]
    s1 = np.minimum(V * V / (2.0 * A), 0.5)  # (K, 1): end of the acceleration (0.5: a triangle)
    x = np.minimum(np.minimum(2.0 * A * s_grid, V * V), 2.0 * A * (1.0 - s_grid))  # s'^2 at each grid point (K, G)
    sdd = np.where(s_grid < s1, A, np.where(s_grid > 1.0 - s1, -A, 0.0))
    tau = sdd[..., None] * m + x[..., None] * c + g + np.sqrt(x)[..., None] * f  # (K, G, 6)
    worst = np.max(np.abs(tau) / lim, axis=(1, 2))
    s_sw = np.hstack([s1, 1.0 - s1])  # (K, 2)
    k = np.clip(np.searchsorted(s_grid, s_sw, side="right") - 1, 0, len(s_grid) - 2)
    u = ((s_sw - s_grid[k]) / (s_grid[k + 1] - s_grid[k]))[..., None]
    m_sw, c_sw, g_sw = ((1.0 - u) * y[k] + u * y[k + 1] for y in (m, c, g))  # (K, 2, 6)
    x_sw = (2.0 * A * s1)[..., None]  # (K, 1, 1)
    rest = c_sw * x_sw + g_sw + np.sqrt(x_sw) * f  # all but the inertial term
    tri = s1 >= 0.5  # (K, 1)
    a_in = np.where(tri, -A, 0.0)[..., None]  # after the first switch / before the second
    for a_s in (A[..., None], a_in):  # the first switch: +A before it, 0 (or -A) after
        worst = np.maximum(worst, np.max(np.abs(a_s * m_sw[:, :1] + rest[:, :1]) / lim, axis=(1, 2)))
    for a_s in (-A[..., None], np.where(tri, A, 0.0)[..., None]):  # the second: 0 (or +A) before it, -A after
        worst = np.maximum(worst, np.max(np.abs(a_s * m_sw[:, 1:] + rest[:, 1:]) / lim, axis=(1, 2)))
    return worst


def _largest_acceleration(s_grid: np.ndarray, m: np.ndarray, c: np.ndarray, g: np.ndarray, f: np.ndarray,
                          lim: np.ndarray, V: float, A0: float, A_hi: float) -> float:
    """The largest A in [A0, A_hi] whose torques stay within ``lim`` (with every smaller candidate's); A0 if none.

    Searched on 40 log-spaced candidates, then 16 between the last good one and the next (two vectorised passes:
    to 0.6% of A over the ranges here, ln(A_hi / A0) <= ln 40), rather than a bisection's dozen sequential passes."""
    if A_hi <= A0:
        return A0
    V = float(V)
    lo, hi = math.log(A0), math.log(A_hi)
    for n in (40, 16):
        cand = np.exp(linspace(lo, hi, n))
        # the last of the leading run of good ones (peak share <= 1), compiled (its arrays C-contiguous floats: the
        # caller's); -1: the first is over
        j = leading_good(s_grid, m, c, g, f, lim, V, cand)
        if j < 0:
            return A0 if n == 40 else math.exp(lo)
        if j == n - 1:
            return float(cand[-1])
        lo, hi = math.log(cand[j]), math.log(cand[j + 1])
    return math.exp(lo)
