"""Online re-targeting of a moving joint trajectory: add a smooth shift of its goal from a given instant on.

A correction of the target by ``Δq`` (the IK of the new striking point minus the old goal) is
added to whatever the arm is following: ``q(t) = base(t) + s((t − t0)/T) Δq`` with ``s`` the quintic
smoothstep (s, s', s'' zero at both ends), so position, velocity and acceleration stay continuous
at the switch and the correction is nothing but a change of the trajectory's tail. ``T`` is the
shortest that keeps the *sum* within the joints' velocity and acceleration limits, found on the
sampled sum; the sum is checked against the planning scene before it is accepted. Corrections
compose: the base may itself be a corrected trajectory.

We wrote this rather than use Ruckig: the base trajectory is already time-optimal along the
checked path, the shift is small (millimetres to a few centimetres), and superposing a quintic
keeps the executed motion within a known, checkable distance of the checked path, in numpy.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np

from ttrobot.planning._timing_kernel import PACKED_SHIFT


@dataclass(frozen=True)
class Retargeted:
    """``base`` plus quintic shifts ``dq[i]`` over [t0[i], t0[i] + T[i]] (times on ``base``'s own clock).

    Corrections of a corrected trajectory add a shift to the same base (one flat sum, not a chain).
    """

    base: Any
    t0_s: np.ndarray
    T_s: np.ndarray
    dq: np.ndarray
    """(K, 6)."""

    @staticmethod
    def of(traj: Any, t0_s: float, T_s: float, dq: np.ndarray) -> Retargeted:
        """``traj`` (a trajectory or a :class:`Retargeted`) with one more shift."""
        if isinstance(traj, Retargeted):
            return Retargeted(traj.base, np.append(traj.t0_s, t0_s), np.append(traj.T_s, T_s),
                              np.vstack([traj.dq, np.asarray(dq, float)[None, :]]))
        return Retargeted(traj, np.array([t0_s]), np.array([T_s]), np.asarray(dq, float)[None, :])

    @cached_property
    def packed(self) -> np.ndarray | None:
        """The base's packed array (:attr:`ttrobot.planning.timing.Trajectory.packed`) with the shifts appended, for
        compiled controllers (:func:`ttrobot.planning._timing_kernel.sample_packed`); None when the base has none."""
        base = getattr(self.base, "packed", None)
        if base is None:
            return None
        k = len(self.t0_s)
        shifts = np.concatenate([self.t0_s[:, None], self.T_s[:, None], self.dq], axis=1).reshape(k * PACKED_SHIFT)
        p = np.concatenate([base, shifts])
        p[1] = k
        p.setflags(write=False)
        return p

    @property
    def duration_s(self) -> float:
        return max(float(self.base.duration_s), float(np.max(self.t0_s + self.T_s)))

    @property
    def q_end(self) -> np.ndarray:
        return np.asarray(self.base.sample(1e9)[0]) + self.dq.sum(axis=0)

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        q, qd, qdd = self.base.sample(t)
        T = self.T_s
        u = np.clip((t - self.t0_s) / T, 0.0, 1.0)
        s = u * u * u * (10.0 + u * (-15.0 + 6.0 * u))
        sd = 30.0 * u * u * (1.0 - u) ** 2 / T
        sdd = 60.0 * u * (1.0 - u) * (1.0 - 2.0 * u) / (T * T)
        return q + s @ self.dq, qd + sd @ self.dq, qdd + sdd @ self.dq

    def sample_many(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`sample` at each of ``t`` (M,): arrays (M, 6), vectorised over the times and the shifts."""
        t = np.asarray(t, float)
        q, qd, qdd = _sample_many(self.base, t)
        T = self.T_s[None, :]
        u = np.clip((t[:, None] - self.t0_s[None, :]) / T, 0.0, 1.0)
        s = u * u * u * (10.0 + u * (-15.0 + 6.0 * u))
        sd = 30.0 * u * u * (1.0 - u) ** 2 / T
        sdd = 60.0 * u * (1.0 - u) * (1.0 - 2.0 * u) / (T * T)
        return q + s @ self.dq, qd + sd @ self.dq, qdd + sdd @ self.dq


def _sample_many(traj: Any, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``traj`` at each of ``t``: its own vectorised ``sample_many`` where it has one."""
    if hasattr(traj, "sample_many"):
        return traj.sample_many(t)  # type: ignore[no-any-return]
    out = [traj.sample(float(x)) for x in t]
    return np.array([o[0] for o in out]), np.array([o[1] for o in out]), np.array([o[2] for o in out])


def retarget(base: Any, t0_s: float, dq: np.ndarray, v_max: np.ndarray, a_max: np.ndarray, *,
             t_min_s: float = 0.02, t_max_s: float = 0.5, samples: int = 24,
             torque_ok: Callable[[np.ndarray, np.ndarray, np.ndarray], bool] | None = None) -> Retargeted | None:
    """The fastest quintic shift by ``dq`` from ``t0_s`` whose sum with ``base`` stays within ``v_max``/``a_max``
    (and, given ``torque_ok(q, qd, qdd)`` on the sampled sum (K, 6) each, within the motors' torques).

    The durations tried are those from the shortest the shift alone allows, growing by 1.3, and ``t_max_s`` last;
    the first that fits is the answer, None when none does.
    """
    dq = np.asarray(dq, float)
    mag = np.abs(dq)
    # the shift alone: peak speed 1.875 |dq| / T, peak acceleration 5.774 |dq| / T^2
    with np.errstate(divide="ignore", invalid="ignore"):
        T = float(np.max(np.concatenate([[t_min_s], 1.875 * mag / v_max, np.sqrt(5.774 * mag / a_max)])))
    if T > t_max_s:
        return None
    tries = []
    while T < t_max_s:
        tries.append(T)
        T *= 1.3
    tries.append(t_max_s)  # the growth steps over it: the slowest shift allowed is tried too

    def fits(T: float) -> Retargeted | None:
        cand = Retargeted.of(base, t0_s, T, dq)
        q, qd, qdd = cand.sample_many(t0_s + np.linspace(0.0, T, samples))
        if np.any(np.abs(qd) > v_max) or np.any(np.abs(qdd) > a_max):
            return None
        if torque_ok is not None and not torque_ok(q, qd, qdd):
            return None
        return cand

    # in order, the first that fits: not bisection, since the sum does not fit from some duration on (measured in
    # lab.toml: a slower shift overlaps more of the base's own acceleration, and the slowest was refused by the
    # torques where a faster one fitted)
    for T in tries:
        cand = fits(T)
        if cand is not None:
            return cand
    return None


def sample_positions(traj: Any, t0_s: float, t1_s: float, step_s: float) -> np.ndarray:
    """Positions (K, 6) of ``traj`` from ``t0_s`` to ``t1_s`` every ``step_s`` (both ends included)."""
    n = max(2, int(np.ceil((t1_s - t0_s) / step_s)) + 1)
    return _sample_many(traj, np.linspace(t0_s, t1_s, n))[0]
