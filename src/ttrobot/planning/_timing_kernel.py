"""The torque-aware timing's inner search compiled with numba: the peak torque share of each candidate acceleration.

The same operations, in the same order, as :func:`ttrobot.planning.timing._peak_share_numpy` (the readable reference;
``tests/planning/test_timing.py`` holds the two equal bit for bit): only IEEE arithmetic and square roots, so the
compiled loop gives the very same floats. In numpy each call is ~40 array operations on (K, 11, 6) arrays, most of its
~0.3 ms numpy's per-call overhead; here one pass over the candidates.
"""

from __future__ import annotations

import math

import numba
import numpy as np


@numba.njit(cache=True)
def _switch_share(a_s: float, m: np.ndarray, c: np.ndarray, g: np.ndarray, f: np.ndarray, lim: np.ndarray,
                  s_grid: np.ndarray, s_sw: float, x_sw: float) -> float:  # pragma: no cover (compiled)
    """max_i |a_s m(s) + x c(s) + g(s) + sqrt(x) f| / lim_i at ``s_sw`` (the model interpolated linearly)."""
    G = len(s_grid)
    k = min(max(int(np.searchsorted(s_grid, s_sw, side="right")) - 1, 0), G - 2)
    u = (s_sw - s_grid[k]) / (s_grid[k + 1] - s_grid[k])
    r = math.sqrt(x_sw)
    worst = -math.inf
    for j in range(m.shape[1]):
        m_sw = (1.0 - u) * m[k, j] + u * m[k + 1, j]
        c_sw = (1.0 - u) * c[k, j] + u * c[k + 1, j]
        g_sw = (1.0 - u) * g[k, j] + u * g[k + 1, j]
        rest = c_sw * x_sw + g_sw + r * f[j]
        v = abs(a_s * m_sw + rest) / lim[j]
        if v > worst or v != v:
            worst = v
    return worst


@numba.njit(cache=True)
def peak_share(s_grid: np.ndarray, m: np.ndarray, c: np.ndarray, g: np.ndarray, f: np.ndarray, lim: np.ndarray,
               V: float, A: np.ndarray) -> np.ndarray:  # pragma: no cover (compiled)
    """``_peak_share_numpy``: for each acceleration of ``A`` (K,) the largest |tau_i| / lim_i along the trapezoid."""
    out = np.empty(len(A))
    for i in range(len(A)):
        out[i] = _share(A[i], s_grid, m, c, g, f, lim, V)
    return out


@numba.njit(cache=True)
def leading_good(s_grid: np.ndarray, m: np.ndarray, c: np.ndarray, g: np.ndarray, f: np.ndarray, lim: np.ndarray,
                 V: float, A: np.ndarray) -> int:  # pragma: no cover (compiled)
    """The last index of the leading run of ``A`` whose :func:`peak_share` is at most 1 (-1: the first is over; NaN is
    over), the shares of the run and the first over only: the search's answer without the rest."""
    for i in range(len(A)):
        if not _share(A[i], s_grid, m, c, g, f, lim, V) <= 1.0:
            return i - 1
    return len(A) - 1


@numba.njit(cache=True)
def _share(a: float, s_grid: np.ndarray, m: np.ndarray, c: np.ndarray, g: np.ndarray, f: np.ndarray, lim: np.ndarray,
           V: float) -> float:  # pragma: no cover (compiled)
    """:func:`peak_share` of one acceleration ``a``."""
    s1 = min(V * V / (2.0 * a), 0.5)
    worst = -math.inf
    for p in range(len(s_grid)):
        s = s_grid[p]
        x = min(min(2.0 * a * s, V * V), 2.0 * a * (1.0 - s))
        sdd = a if s < s1 else (-a if s > 1.0 - s1 else 0.0)
        r = math.sqrt(x)
        for j in range(m.shape[1]):
            v = abs(sdd * m[p, j] + x * c[p, j] + g[p, j] + r * f[j]) / lim[j]
            if v > worst or v != v:
                worst = v
    x_sw = 2.0 * a * s1
    tri = s1 >= 0.5
    a_in = -a if tri else 0.0
    for a_s in (a, a_in):  # the first switch: +A before it, 0 (or -A) after
        worst = max(worst, _switch_share(a_s, m, c, g, f, lim, s_grid, s1, x_sw))
    a_out = a if tri else 0.0
    for a_s in (-a, a_out):  # the second: 0 (or +A) before it, -A after
        worst = max(worst, _switch_share(a_s, m, c, g, f, lim, s_grid, 1.0 - s1, x_sw))
    return worst


# A timed trajectory packed into one float64 array (``Trajectory.packed``, ``Retargeted.packed``), for compiled
# controllers: ``[n_seg, n_shift, duration_s, start (6), end (6)]``, then per segment ``[t0, a, v, t_acc, t_coast,
# duration, q_a (6), dq (6)]`` (PACKED_SEGMENT floats), then per quintic shift ``[t0, T, dq (6)]`` (PACKED_SHIFT).
PACKED_HEAD = 15
PACKED_SEGMENT = 18
PACKED_SHIFT = 8


@numba.njit(cache=True)
def sample_packed(plan: np.ndarray, t: float, q: np.ndarray, qd: np.ndarray,
                  qdd: np.ndarray) -> None:  # pragma: no cover (compiled)
    """``(q, qd, qdd)`` (6,) each, in place, of the packed trajectory at ``t`` (s, on its own clock): the same operations
    as ``Trajectory.sample`` (the trapezoid of the segment ``t`` falls in; the start before 0, the end after the
    duration) plus, as ``Retargeted.sample``, each quintic shift's ``s dq`` (summed in the shifts' order)."""
    n_seg = int(plan[0])
    n_shift = int(plan[1])
    if n_seg == 0 or t <= 0.0 or t >= plan[2]:
        o = 3 if (n_seg == 0 or t <= 0.0) else 9
        for i in range(6):
            q[i] = plan[o + i]
            qd[i] = 0.0
            qdd[i] = 0.0
    else:
        k = 0
        for j in range(1, n_seg):  # searchsorted(starts, t, "right") - 1, at least 0
            if plan[PACKED_HEAD + j * PACKED_SEGMENT] <= t:
                k = j
        g = PACKED_HEAD + k * PACKED_SEGMENT
        a, v, ta, tc = plan[g + 1], plan[g + 2], plan[g + 3], plan[g + 4]
        tau = t - plan[g]
        if tau < ta:
            s, sd, sdd = 0.5 * a * tau * tau, a * tau, a
        elif tau < ta + tc:
            s, sd, sdd = 0.5 * a * ta * ta + v * (tau - ta), v, 0.0
        else:
            rem = max(plan[g + 5] - tau, 0.0)
            s, sd, sdd = 1.0 - 0.5 * a * rem * rem, a * rem, -a
        for i in range(6):
            dq = plan[g + 12 + i]
            q[i] = plan[g + 6 + i] + s * dq
            qd[i] = sd * dq
            qdd[i] = sdd * dq
    if n_shift == 0:
        return
    h = PACKED_HEAD + n_seg * PACKED_SEGMENT
    for i in range(6):
        sq = 0.0
        sv = 0.0
        sa = 0.0
        for j in range(n_shift):
            b = h + j * PACKED_SHIFT
            T = plan[b + 1]
            u = min(max((t - plan[b]) / T, 0.0), 1.0)
            w = 1.0 - u
            dq = plan[b + 2 + i]
            sq += (u * u * u * (10.0 + u * (-15.0 + 6.0 * u))) * dq
            sv += (30.0 * u * u * (w * w) / T) * dq
            sa += (60.0 * u * w * (1.0 - 2.0 * u) / (T * T)) * dq
        q[i] += sq
        qd[i] += sv
        qdd[i] += sa


@numba.njit(cache=True)
def _trapezoid_time(V: float, A: float) -> float:  # pragma: no cover (compiled)
    """``timing._trapezoid_duration``: a rest-to-rest trapezoid's duration over s in [0, 1]."""
    if V * V / A >= 1.0:
        return 2.0 * math.sqrt(1.0 / A)
    ta = V / A
    return 2 * ta + (1.0 / V - ta)


@numba.njit(cache=True)
def path_bounds(P: np.ndarray, v: np.ndarray, acc: np.ndarray, a_cap: np.ndarray) -> tuple[float, float]:  # pragma: no cover
    """``timing.duration_bounds`` of the path ``P`` (M, 6) in one pass: the same floats (each segment's limits the
    tightest moving joint's quotients, the trapezoids' durations summed in the segments' order)."""
    lo = 0.0
    hi = 0.0
    for k in range(P.shape[0] - 1):
        moving = False
        V = math.inf
        A0 = math.inf
        A_cap = math.inf
        for j in range(P.shape[1]):
            m = abs(P[k + 1, j] - P[k, j])
            if m > 0.0:
                moving = True
                V = min(V, v[j] / m)
                A0 = min(A0, acc[j] / m)
                A_cap = min(A_cap, max(a_cap[j], acc[j]) / m)
        if moving:
            lo += _trapezoid_time(V, max(A_cap, A0))
            hi += _trapezoid_time(V, A0)
    return lo, hi
