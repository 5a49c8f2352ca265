"""Our own: the computed-torque tracker's per-step arithmetic compiled with numba (the tracker runs every control tick).

:func:`pd_acceleration` and :func:`finish_torque` are the same operations, in the same order, as
:meth:`ttrobot.control.tracking.TrajectoryTracker.torque_numpy` (the readable reference; ``tests/control/test_tracking.py``
holds them equal bit for bit): elementwise IEEE arithmetic only. :func:`track` is the whole law in one call: the packed
trajectory's sample (:func:`ttrobot.planning._timing_kernel.sample_packed`), the acceleration, the arm's compiled model
(recursive Newton-Euler, :func:`ttrobot.planning._dynamics_kernel.packed_rnea`: Bullet's torques to rounding) and the
clip. In numpy the law is ~15 calls on 6-vectors plus the model's, most of its cost their overhead.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ttrobot.planning._dynamics_kernel import packed_rnea
from ttrobot.planning._timing_kernel import sample_packed


@numba.njit(cache=True)
def pd_acceleration(out: np.ndarray, q_d: np.ndarray, qd_d: np.ndarray, qdd_d: np.ndarray, q: np.ndarray,
                    qd: np.ndarray, gains: np.ndarray) -> bool:  # pragma: no cover (compiled)
    """``out <- qdd_d + kd (qd_d - qd) + kp (q_d - q)`` (6,) with ``gains = [kp, kd]`` (2, 6); False (``out``
    untouched) when the reading (q, qd) is not finite (``q @ q + qd @ qd`` overflows or is NaN).

    Into the caller's array, and the constants as one: a returned array costs its boxing (a call back into Python
    each time) and each array argument ~0.1 us a call."""
    kp = gains[0]
    kd = gains[1]
    n = len(q)
    ss = 0.0
    for i in range(n):
        ss += q[i] * q[i]
    sd = 0.0
    for i in range(n):
        sd += qd[i] * qd[i]
    if not math.isfinite(ss + sd):
        return False
    for i in range(n):
        out[i] = qdd_d[i] + kd[i] * (qd_d[i] - qd[i]) + kp[i] * (q_d[i] - q[i])
    return True


@numba.njit(cache=True)
def finish_torque(tau: np.ndarray, qd: np.ndarray, motors: np.ndarray) -> bool:  # pragma: no cover (compiled)
    """In place: ``tau <- tau + friction qd`` clipped to ``±tau_max`` (6,) with ``motors = [friction, tau_max]``
    (2, 6); False when the sum is not finite (``tau`` then holds it unclipped)."""
    friction = motors[0]
    tau_max = motors[1]
    n = len(tau)
    for i in range(n):
        tau[i] = tau[i] + friction[i] * qd[i]
    s = 0.0
    for i in range(n):
        s += tau[i] * tau[i]
    if not math.isfinite(s):
        return False
    clip_into(tau, tau_max)
    return True


@numba.njit(cache=True)
def clip_into(tau: np.ndarray, tau_max: np.ndarray) -> None:  # pragma: no cover (compiled)
    """In place, ``np.minimum(np.maximum(tau, -tau_max), tau_max)`` (a NaN stays NaN, as numpy's): the drives' peaks,
    for the trajectory tracker's torques and the hitting controller's."""
    for i in range(len(tau)):
        lo = -tau_max[i]
        x = tau[i]
        if x < lo:
            x = lo
        if x > tau_max[i]:
            x = tau_max[i]
        tau[i] = x


@numba.njit(cache=True)
def track(tau: np.ndarray, t: float, plan: np.ndarray, q: np.ndarray, qd: np.ndarray, consts: np.ndarray,
          ints: np.ndarray, model: np.ndarray, scratch: np.ndarray) -> bool:  # pragma: no cover (compiled)
    """The whole law in one call: the packed trajectory's sample at ``t`` (its own clock;
    :func:`ttrobot.planning._timing_kernel.sample_packed`), :func:`pd_acceleration`, the packed model's torques for that
    acceleration (:func:`ttrobot.planning._dynamics_kernel.packed_rnea`) and :func:`finish_torque`, into ``tau`` (6,).
    ``consts`` = ``[kp, kd, friction, tau_max]`` (4, 6); ``scratch`` >= 42 + 24 nb floats. False when the reading or the
    torque is not finite."""
    q_d, qd_d, qdd_d, a = scratch[0:6], scratch[6:12], scratch[12:18], scratch[18:24]
    sample_packed(plan, t, q_d, qd_d, qdd_d)
    if not pd_acceleration(a, q_d, qd_d, qdd_d, q, qd, consts[0:2]):
        return False
    packed_rnea(q, qd, a, tau, ints, model, scratch[24:])
    return finish_torque(tau, qd, consts[2:4])


_WARM = [False, False]


def warm_up(fused: bool = True) -> None:
    """Load (or compile) the kernels a tracker's ticks call, once per process, for every mix of read-only arrays a step
    hands them (the encoders' readings and a hold's zeros are read-only; numba compiles a kernel for each mix):
    ``fused``, :func:`track` (a tracker with the arm's compiled model); else the arithmetic around a model's call."""
    if _WARM[int(fused)]:
        return
    _WARM[int(fused)] = True
    rw = np.zeros(6)
    ro = np.zeros(6)
    ro.flags.writeable = False
    if fused:  # as a step hands it: the packed trajectory and model read-only, the readings either
        plan = np.zeros(15)
        ints = np.array([[-1], [0]], dtype=np.int64)
        model = np.zeros(25)
        for arr in (plan, ints, model):
            arr.flags.writeable = False
        for qd_ in (rw, ro):
            track(np.zeros(6), 0.0, plan, qd_, qd_, np.ones((4, 6)), ints, model, np.zeros(80))
        return
    two = np.ones((2, 6))
    for qd_ in (rw, ro):
        for des in (rw, ro):
            for rates in (rw, ro):
                pd_acceleration(np.zeros(6), des, rates, rates, qd_, qd_, two)
        finish_torque(np.zeros(6), qd_, two)
