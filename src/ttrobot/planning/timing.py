"""Time parameterisation of a joint-space path: synchronised trapezoidal profiles, rest to rest per segment.

Each straight segment of the planner's path is traversed as ``q(t) = q_a + s(t) (q_b - q_a)``
with ``s`` a trapezoidal (or, if short, triangular) profile from rest to rest. The profile's top
speed and acceleration are the largest that keep every joint within its velocity and acceleration
limits, so all joints start and stop together and the segment takes the least time any
straight-line, rest-to-rest motion can: the limiting joint runs bang-coast-bang. Stopping at each
waypoint keeps the executed motion exactly on the path the collision checker validated; the
planner's simplified paths from the ready pose are almost always a single segment.

We wrote this instead of using a TOPP library: the profile is closed-form, microseconds to
compute, and exact on the checked path, none of which a general path-following solver offers here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class _Segment:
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
    v = np.asarray(v_max, float)
    acc = np.asarray(a_max, float)
    segs: list[_Segment] = []
    t = 0.0
    for qa, qb in zip(P[:-1], P[1:]):
        dq = qb - qa
        mag = np.abs(dq)
        if not np.any(mag > 0.0):
            continue
        moving = mag > 0.0
        V = float(np.min(v[moving] / mag[moving]))  # top speed of s, 1/s
        A = float(np.min(acc[moving] / mag[moving]))  # top acceleration of s, 1/s^2
        if V * V / A >= 1.0:  # cannot reach V within half the segment: triangle
            ta = math.sqrt(1.0 / A)
            V = A * ta
            tc = 0.0
        else:
            ta = V / A
            tc = 1.0 / V - ta
        dur = 2 * ta + tc
        segs.append(_Segment(t, qa.copy(), dq, V, A, ta, tc, dur))
        t += dur
    return Trajectory(P, segs)
