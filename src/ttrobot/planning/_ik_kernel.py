"""The analytic IK's branches and its FK check compiled with numba (the decision calls IK several times per ball).

The same formulas, in the same order, as :meth:`ttrobot.planning.kinematics.ArmKinematics.ik_all` followed by
:meth:`~ttrobot.planning.kinematics.ArmKinematics.nearest_copy` (which stay the readable reference:
``tests/planning/test_kinematics.py`` holds the two equal over random targets), without Python's per-operation
cost: eight branches of scalar trigonometry, their wrap to (-pi, pi], the joint limits and the copy of each
continuous joint nearest the current configuration in one call of a few microseconds.
"""

from __future__ import annotations

import math

import numba
import numpy as np

OK, OUT_OF_REACH, TOO_CLOSE, JOINT_LIMITS = 0, 1, 2, 3
REASONS = ("", "out_of_reach", "too_close", "joint_limits")
_TWO_PI = 2.0 * math.pi


@numba.njit(cache=True)
def _np_mod(a: float, b: float) -> float:  # pragma: no cover (compiled)
    """numpy's float ``mod`` (fmod, then the divisor's sign; a zero takes the divisor's sign)."""
    m = np.fmod(a, b)
    if m != 0.0:
        if (b < 0.0) != (m < 0.0):
            m += b
    else:
        m = math.copysign(0.0, b)
    return m


@numba.njit(cache=True)
def _dl_mul(x: float, y: float) -> tuple[float, float]:  # pragma: no cover (compiled)
    """x * y as an unevaluated sum hi + lo (Dekker's product with Veltkamp's split)."""
    t = x * 134217729.0
    xh = t - (t - x)
    xl = x - xh
    t = y * 134217729.0
    yh = t - (t - y)
    yl = y - yh
    p = xh * yh
    q = xh * yl + xl * yh
    z = p + q
    return z, p - z + q + xl * yl


@numba.njit(cache=True)
def _fast_sum(a: float, b: float) -> tuple[float, float]:  # pragma: no cover (compiled)
    x = a + b
    return x, b - (x - a)


@numba.njit(cache=True)
def _hypot(a: float, b: float) -> float:  # pragma: no cover (compiled)
    """``math.hypot(a, b)`` as CPython 3.11 computes it (its own scaled, compensated sum and one correction step):
    the C library's ``hypot``, which numba calls, differs from it in the last bit for ~0.5% of inputs."""
    a, b = abs(a), abs(b)
    mx = max(a, b)
    if math.isinf(mx):
        return mx
    if math.isnan(a) or math.isnan(b):
        return math.nan
    if mx == 0.0:
        return mx
    _, e = math.frexp(mx)
    if e < -1023:  # subnormal: CPython rescales first; no joint or metre here is that small
        return math.hypot(a, b)
    scale = math.ldexp(1.0, -e)
    csum, frac1, frac2 = 1.0, 0.0, 0.0
    for x in (a * scale, b * scale):
        hi, lo = _dl_mul(x, x)
        csum, s_lo = _fast_sum(csum, hi)
        frac1 += lo
        frac2 += s_lo
    h = math.sqrt(csum - 1.0 + (frac1 + frac2))
    hi, lo = _dl_mul(-h, h)
    csum, s_lo = _fast_sum(csum, hi)
    frac1 += lo
    frac2 += s_lo
    h += (csum - 1.0 + (frac1 + frac2)) / (2.0 * h)
    return h / scale


@numba.njit(cache=True)
def ik_candidates(p: np.ndarray, R: np.ndarray, q_ref: np.ndarray, shoulder: np.ndarray, lp: float, L2: float,
                  L3: float, wrist_singular_cos: float, lower: np.ndarray, upper: np.ndarray, continuous: np.ndarray,
                  same_turn: np.ndarray) -> tuple[np.ndarray, int]:  # pragma: no cover (compiled)
    """The branches within the joint limits, each continuous joint at its copy nearest ``q_ref`` (``same_turn``
    joints in ``q_ref``'s turn), in ``ik_all``'s order: ``(Q (k, 6), reason code)`` (k = 0 with a reason)."""
    dx = p[0] - lp * R[0, 0] - shoulder[0]
    dy = p[1] - lp * R[1, 0] - shoulder[1]
    dz = p[2] - lp * R[2, 0] - shoulder[2]
    r_xy = _hypot(dx, dy)
    c3 = (r_xy * r_xy + dz * dz - L2 * L2 - L3 * L3) / (2 * L2 * L3)
    empty = np.zeros((0, 6))
    if c3 > 1.0 + 1e-12:
        return empty, OUT_OF_REACH
    if c3 < -1.0 - 1e-12:
        return empty, TOO_CLOSE
    c3 = min(1.0, max(-1.0, c3))
    q1_front = math.atan2(dy, dx) if r_xy > 1e-12 else 0.0
    sols = np.empty((8, 6))
    k = 0
    for a in range(2):
        q1 = q1_front if a == 0 else q1_front + math.pi
        r = r_xy if a == 0 else -r_xy
        c1, s1 = math.cos(q1), math.sin(q1)
        for b in range(2):
            q3 = math.acos(c3) if b == 0 else -math.acos(c3)
            q2 = math.atan2(r, dz) - math.atan2(L3 * math.sin(q3), L2 + L3 * math.cos(q3))
            ca, sa = math.cos(q2 + q3), math.sin(q2 + q3)
            r00, r01, r02 = c1 * ca, s1 * ca, -sa
            r10, r11, r12 = -s1, c1, 0.0
            r20, r21, r22 = c1 * sa, s1 * sa, ca
            m00 = r00 * R[0, 0] + r01 * R[1, 0] + r02 * R[2, 0]
            m10 = r10 * R[0, 0] + r11 * R[1, 0] + r12 * R[2, 0]
            m20 = r20 * R[0, 0] + r21 * R[1, 0] + r22 * R[2, 0]
            cb = _hypot(m00, m10)
            bb = math.atan2(-m20, cb)
            if cb < wrist_singular_cos:
                m11 = r10 * R[0, 1] + r11 * R[1, 1] + r12 * R[2, 1]
                m12 = r10 * R[0, 2] + r11 * R[1, 2] + r12 * R[2, 2]
                sols[k, 0], sols[k, 1], sols[k, 2] = q1, q2, q3
                sols[k, 3], sols[k, 4], sols[k, 5] = 0.0, bb, math.atan2(-m12, m11)
                k += 1
            else:
                aa = math.atan2(m10, m00)
                m21 = r20 * R[0, 1] + r21 * R[1, 1] + r22 * R[2, 1]
                m22 = r20 * R[0, 2] + r21 * R[1, 2] + r22 * R[2, 2]
                cc = math.atan2(m21, m22)
                sols[k, 0], sols[k, 1], sols[k, 2] = q1, q2, q3
                sols[k, 3], sols[k, 4], sols[k, 5] = aa, bb, cc
                k += 1
                sols[k, 0], sols[k, 1], sols[k, 2] = q1, q2, q3
                sols[k, 3], sols[k, 4], sols[k, 5] = aa + math.pi, math.pi - bb, cc + math.pi
                k += 1
    out = np.empty((k, 6))
    n = 0
    for i in range(k):
        inside = True
        for j in range(6):
            v = math.pi - _np_mod(math.pi - sols[i, j], _TWO_PI)  # wrapped to (-pi, pi]
            sols[i, j] = v
            if not (v >= lower[j] - 1e-9 and v <= upper[j] + 1e-9):
                inside = False
        if inside:
            for j in range(6):
                v = sols[i, j]
                shift = 0.0
                if continuous[j]:
                    if same_turn[j]:
                        turn = math.floor((q_ref[j] + math.pi) / _TWO_PI)
                        shift = (math.floor((v + math.pi) / _TWO_PI) - turn) * _TWO_PI
                    else:
                        shift = np.rint((v - q_ref[j]) / _TWO_PI) * _TWO_PI
                out[n, j] = v - shift
            n += 1
    if n == 0:
        return empty, JOINT_LIMITS
    return out[:n], OK


@numba.njit(cache=True)
def fk_errors(q: np.ndarray, p: np.ndarray, R: np.ndarray, shoulder: np.ndarray, L2: float, L3: float,
              Lp: float) -> tuple[float, float]:  # pragma: no cover (compiled)
    """How far the forward kinematics of ``q`` puts the blade centre from ``p`` (m) and its rotation from ``R`` (rad)."""
    c1, s1 = math.cos(q[0]), math.sin(q[0])
    c2, s2 = math.cos(q[1]), math.sin(q[1])
    ca, sa = math.cos(q[1] + q[2]), math.sin(q[1] + q[2])
    c4, s4 = math.cos(q[3]), math.sin(q[3])
    c5, s5 = math.cos(q[4]), math.sin(q[4])
    c6, s6 = math.cos(q[5]), math.sin(q[5])
    Rf = np.array([[c1 * ca, -s1, c1 * sa], [s1 * ca, c1, s1 * sa], [-sa, 0.0, ca]])
    s5s6, s5c6 = s5 * s6, s5 * c6
    M = np.array([[c4 * c5, c4 * s5s6 - s4 * c6, c4 * s5c6 + s4 * s6],
                  [s4 * c5, s4 * s5s6 + c4 * c6, s4 * s5c6 - c4 * s6],
                  [-s5, c5 * s6, c5 * c6]])
    Rp = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            Rp[i, j] = Rf[i, 0] * M[0, j] + Rf[i, 1] * M[1, j] + Rf[i, 2] * M[2, j]
    e = 0.0
    tr = 0.0
    for i in range(3):
        pi = shoulder[i] + L2 * (c1 * s2 if i == 0 else (s1 * s2 if i == 1 else c2)) + L3 * Rf[i, 2] + Lp * Rp[i, 0]
        e += (pi - p[i]) ** 2
        for j in range(3):
            tr += Rp[j, i] * R[j, i]
    c = min(1.0, max(-1.0, (tr - 1.0) / 2.0))
    return math.sqrt(e), math.acos(c)


@numba.njit(cache=True)
def all_finite(p: np.ndarray, R: np.ndarray, q: np.ndarray) -> bool:  # pragma: no cover (compiled)
    """Every number of the IK's inputs (3,), (3, 3), (6,) finite: one call, not numpy's six."""
    for x in p.flat:
        if not math.isfinite(x):
            return False
    for x in R.flat:
        if not math.isfinite(x):
            return False
    for x in q.flat:
        if not math.isfinite(x):
            return False
    return True
