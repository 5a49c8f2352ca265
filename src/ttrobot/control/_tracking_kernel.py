"""Our own: the computed-torque tracker's per-step arithmetic compiled with numba (the tracker runs every physics step).

The same operations, in the same order, as :meth:`ttrobot.control.tracking.TrajectoryTracker.torque_numpy` (the
readable reference; ``tests/control/test_tracking_kernel.py`` holds the two equal bit for bit): elementwise IEEE
arithmetic only. The model's product ``M(q) a + bias`` stays outside, in numpy (``ArmHandle.inverse_dynamics``),
where its sums are made in BLAS's order. In numpy the law is ~15 calls on 6-vectors, most of its cost their overhead.
"""

from __future__ import annotations

import math

import numba
import numpy as np

_EMPTY = np.zeros(0)


@numba.njit(cache=True)
def pd_acceleration(q_d: np.ndarray, qd_d: np.ndarray, qdd_d: np.ndarray, q: np.ndarray, qd: np.ndarray,
                    kp: np.ndarray, kd: np.ndarray) -> np.ndarray:  # pragma: no cover (compiled)
    """``qdd_d + kd (qd_d - qd) + kp (q_d - q)`` (6,); an empty array when the reading (q, qd) is not finite
    (``q @ q + qd @ qd`` overflows or is NaN)."""
    n = len(q)
    ss = 0.0
    for i in range(n):
        ss += q[i] * q[i]
    sd = 0.0
    for i in range(n):
        sd += qd[i] * qd[i]
    if not math.isfinite(ss + sd):
        return np.zeros(0)
    a = np.empty(n)
    for i in range(n):
        a[i] = qdd_d[i] + kd[i] * (qd_d[i] - qd[i]) + kp[i] * (q_d[i] - q[i])
    return a


@numba.njit(cache=True)
def finish_torque(tau_model: np.ndarray, friction: np.ndarray, qd: np.ndarray,
                  tau_max: np.ndarray) -> np.ndarray:  # pragma: no cover (compiled)
    """``tau_model + friction qd`` clipped to ``±tau_max`` (6,); an empty array when it is not finite."""
    n = len(tau_model)
    tau = np.empty(n)
    for i in range(n):
        tau[i] = tau_model[i] + friction[i] * qd[i]
    s = 0.0
    for i in range(n):
        s += tau[i] * tau[i]
    if not math.isfinite(s):
        return np.zeros(0)
    for i in range(n):
        lo = -tau_max[i]
        x = tau[i]
        if x < lo:
            x = lo
        if x > tau_max[i]:
            x = tau_max[i]
        tau[i] = x
    return tau


_WARM = [False]


def warm_up() -> None:
    """Load (or compile) both kernels, once per process, for every mix of read-only arrays a step hands them (the
    encoders' readings and a hold's zeros are read-only; numba compiles a kernel for each mix)."""
    if _WARM[0]:
        return
    _WARM[0] = True
    rw = np.zeros(6)
    ro = np.zeros(6)
    ro.flags.writeable = False
    for qd_ in (rw, ro):
        for des in (rw, ro):
            for rates in (rw, ro):
                pd_acceleration(des, rates, rates, qd_, qd_, rw, rw)
        finish_torque(rw, rw, qd_, np.ones(6))
