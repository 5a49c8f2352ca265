"""Our own: :meth:`ttrobot.physics.shooting.FlightModel._fly_rk4`'s RK4 loop compiled with numba (same floats, bit for bit).

A lab-world flight (quadratic drag, Magnus) is ~700 RK4 steps; in Python floats that is ~1-3 ms, and a correction's
re-aim check flies one per estimate (``[agent] correction_budget_s`` is 5 ms). This kernel runs the same operations in
the same order on IEEE doubles (no fastmath, so no reassociation or fused multiply-adds) from the start of a segment
to its first event: the table (z = r, falling) or the plane (x = a). The bounce between two segments is the caller's
(:mod:`ttrobot.physics._launch_kernel`'s ``_fly_rk4``, with the compiled ``TableBounce.apply``). Tested against
``_fly_rk4`` in ``tests/physics/test_flight_kernel.py``.

``prm`` holds, in order: g, k_lin (1/s), k_drag (1/m), k_lift, k_spin (1/s), ball radius r, plane x a, net x,
RK4 step h, t_max.
"""

from __future__ import annotations

import math

import numba
import numpy as np

NO_EVENT, TABLE, PLANE = 0, 1, 2


@numba.njit(cache=True, inline="always")
def _acc(vx: float, vy: float, vz: float, wx: float, wy: float, wz: float, kl: float, g: float, kd: float,
         kL: float) -> tuple[float, float, float]:
    ax, ay, az = -kl * vx, -kl * vy, -kl * vz - g
    if kd != 0.0:
        d = kd * math.sqrt(vx * vx + vy * vy + vz * vz)
        ax, ay, az = ax - d * vx, ay - d * vy, az - d * vz
    if kL != 0.0:
        ax += kL * (wy * vz - wz * vy)
        ay += kL * (wz * vx - wx * vz)
        az += kL * (wx * vy - wy * vx)
    return ax, ay, az


@numba.njit(cache=True)
def _rk4(s: np.ndarray, h: float, prm: np.ndarray, out: np.ndarray) -> None:
    """One step of the state ``s`` = (p, v, w) into ``out``, as ``FlightModel._rk4``."""
    g, kl, kd, kL, k = prm[0], prm[1], prm[2], prm[3], prm[4]
    px, py, pz, vx, vy, vz, wx, wy, wz = s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7], s[8]
    if k != 0.0:
        eh, ee = math.exp(-k * h / 2), math.exp(-k * h)
        hx, hy, hz = wx * eh, wy * eh, wz * eh
        ex, ey, ez = wx * ee, wy * ee, wz * ee
    else:
        hx, hy, hz = wx, wy, wz
        ex, ey, ez = wx, wy, wz
    a1 = _acc(vx, vy, vz, wx, wy, wz, kl, g, kd, kL)
    q = 0.5 * h
    v2x, v2y, v2z = vx + q * a1[0], vy + q * a1[1], vz + q * a1[2]
    a2 = _acc(v2x, v2y, v2z, hx, hy, hz, kl, g, kd, kL)
    v3x, v3y, v3z = vx + q * a2[0], vy + q * a2[1], vz + q * a2[2]
    a3 = _acc(v3x, v3y, v3z, hx, hy, hz, kl, g, kd, kL)
    v4x, v4y, v4z = vx + h * a3[0], vy + h * a3[1], vz + h * a3[2]
    a4 = _acc(v4x, v4y, v4z, ex, ey, ez, kl, g, kd, kL)
    c = h / 6.0
    out[0] = px + c * (vx + 2.0 * v2x + 2.0 * v3x + v4x)
    out[1] = py + c * (vy + 2.0 * v2y + 2.0 * v3y + v4y)
    out[2] = pz + c * (vz + 2.0 * v2z + 2.0 * v3z + v4z)
    out[3] = vx + c * (a1[0] + 2.0 * a2[0] + 2.0 * a3[0] + a4[0])
    out[4] = vy + c * (a1[1] + 2.0 * a2[1] + 2.0 * a3[1] + a4[1])
    out[5] = vz + c * (a1[2] + 2.0 * a2[2] + 2.0 * a3[2] + a4[2])
    out[6], out[7], out[8] = ex, ey, ez


@numba.njit(cache=True)
def _to_event(s: np.ndarray, h: float, axis: int, level: float, prm: np.ndarray, out: np.ndarray) -> float:
    """The sub-step in (0, h] where ``s[axis] - level`` reaches 0 (secant rule), its state into ``out``: ``_to_event``."""
    lo, hi = 0.0, h
    f_lo = s[axis] - level
    _rk4(s, h, prm, out)
    f_hi = out[axis] - level
    st = hi
    for _ in range(30):
        st = lo + (hi - lo) * f_lo / (f_lo - f_hi) if f_lo != f_hi else 0.5 * (lo + hi)
        _rk4(s, st, prm, out)
        fs = out[axis] - level
        if abs(fs) < 1e-12 or hi - lo < 1e-12:
            break
        if fs > 0:
            lo, f_lo = st, fs
        else:
            hi, f_hi = st, fs
    return st


@numba.njit(cache=True)
def fly_segment(s0: np.ndarray, t0: float, net_z0: float, prm: np.ndarray) -> np.ndarray:
    """From state ``s0`` (9,) at time ``t0`` to the first event: (event, t, p, v, w, net_z) as an (12,) array.

    ``event``: NO_EVENT (``t_max`` reached), TABLE (the state at the contact, before the bounce) or PLANE (at x = a);
    ``net_z``: ``net_z0`` unless NaN and the segment passed over the net."""
    r, a_x, net_x, h, t_max = prm[5], prm[6], prm[7], prm[8], prm[9]
    s, n = s0.copy(), np.empty(9)
    out = np.empty(12)
    net_z, t = net_z0, t0
    while t < t_max:
        _rk4(s, h, prm, n)
        if math.isnan(net_z) and s[0] > net_x >= n[0]:
            f = (s[0] - net_x) / (s[0] - n[0])
            net_z = s[2] + f * (n[2] - s[2])
        if n[2] < r and n[5] < 0.0:
            st = _to_event(s, h, 2, r, prm, n)
            out[0], out[1] = TABLE, t + st
            out[2:11] = n
            out[11] = net_z
            return out
        if n[0] <= a_x:
            st = _to_event(s, h, 0, a_x, prm, n)
            out[0], out[1] = PLANE, t + st
            out[2:11] = n
            out[11] = net_z
            return out
        s[:] = n
        t = t + h
    out[0], out[1] = NO_EVENT, t
    out[2:11] = s
    out[11] = net_z
    return out
