"""The aim planner's physics prior compiled with numba: one pass per candidate instead of ~300 numpy calls per batch.

The same formulas, in the same order, as :meth:`ttrobot.strike.aim_prior.StrikePrior.batch_numpy` (which stays the
readable reference: ``tests/strike/test_aim_prior.py`` holds the two equal to ~1e-12 over random balls and actions):
the contact-ready pose by the batched IK (the branch nearest ``q_ref``), the hitting controller's swing, Newton's
method on the contact time, the reflection and the flight in closed form. In numpy the batch is ~300 calls on arrays
of a few hundred rows, each costing more in numpy's per-call overhead than in arithmetic (~1 ms of CPU per 128
candidates); here each candidate is a few hundred scalar operations in one compiled loop.

Not bit for bit: numpy evaluates ``sin``, ``cos``, ``exp``, ``arctan2`` ... with its own vectorised (SVML) routines
on this CPU and its 3x3 matrix products through BLAS, numba with the C library's scalar ones; both are correctly
rounded to within an ulp or two, and the outputs agree to ~1e-13 m (a test). The search's choices are the same
(measured: the same evaluate JSON less timings, README "The decision ...").

Work the answer does not need is skipped, never changed (the same floats as the exhaustive loop, bit for bit on the
recorded searches of 120 episodes: README "The aim search, bit for bit cheaper"): the IK solves the wrist only of the
arm branches that can still be the nearest (:func:`_ik_row`), a pose every row shares (stage C's) has its fixed part
made once, and the contact's and the flight's Newton steps stop at a fixed point. The helpers the batch calls per row
(:func:`_joint`, :func:`_wrists`, :func:`_ik_row`, :func:`_state`, :func:`_first_touch`) take numbers and tuples, never
arrays: each array argument costs an atomic reference count in and out of every call (numba's runtime), which was a
seventh of the batch's time (perf) for no float of the answer.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ttrobot.planning._ik_kernel import _np_mod  # numpy's float mod, as the compiled IK has it

_TWO_PI = 2.0 * math.pi


@numba.njit(cache=True)
def _clip(x: float, lo: float, hi: float) -> float:  # pragma: no cover (compiled)
    """``np.clip`` of a scalar (NaN stays NaN)."""
    if x != x:
        return x
    return min(max(x, lo), hi)


@numba.njit(cache=True)
def _joint(x: float, q_ref: float, lower: float, upper: float, continuous: bool) -> tuple[float, bool, float]:  # pragma: no cover
    """One joint of an IK branch as :meth:`StrikePrior.ik` takes it: wrapped to (-pi, pi], shifted by whole turns toward
    ``q_ref`` when continuous; whether it is within the limits ``[lower, upper]``; its squared distance from ``q_ref``.
    (This joint's numbers, not the arrays: an array argument costs an atomic reference count in and out of every call,
    which was a seventh of the prior's time.)"""
    y = math.pi - x
    # numpy's mod of a y in (0, 2 pi) is y itself (fmod is exact and returns its argument below the divisor, and the
    # signs agree): the same floats without the costly fmod, which most joints never need
    v = math.pi - (y if 0.0 < y < _TWO_PI else _np_mod(y, _TWO_PI))
    if continuous:
        v = v - np.rint((v - q_ref) / _TWO_PI) * _TWO_PI
    else:
        v = v - 0.0
    d = v - q_ref
    return v, v >= lower - 1e-9 and v <= upper + 1e-9, d * d


@numba.njit(cache=True)
def _wrists(q1: float, q2: float, q3: float, part: float, R: tuple, q_ref: tuple, lower: tuple, upper: tuple,
            continuous: tuple) -> tuple[float, float, float, float]:  # pragma: no cover
    """The nearer of an arm branch's two wrists (J4-J6): its joints and the branch's whole cost (``part``, J1-J3's,
    then J4's, J5's, J6's squares added in order: numpy's sum); the first on a tie; cost inf when neither is within
    the limits. ``R``: the rotation's entries row by row (9); the joints' as tuples (6 each): no array arguments."""
    R00, R10, R20 = R[0], R[3], R[6]
    c1, s1 = math.cos(q1), math.sin(q1)
    ca, sa = math.cos(q2 + q3), math.sin(q2 + q3)
    m00 = c1 * ca * R00 + s1 * ca * R10 - sa * R20
    m10 = -s1 * R00 + c1 * R10
    c1sa, s1sa = c1 * sa, s1 * sa
    m20 = c1sa * R00 + s1sa * R10 + ca * R20
    m21 = c1sa * R[1] + s1sa * R[4] + ca * R[7]
    m22 = c1sa * R[2] + s1sa * R[5] + ca * R[8]
    aa = math.atan2(m10, m00)
    bb = math.atan2(-m20, math.hypot(m00, m10))
    cc = math.atan2(m21, m22)
    best, b4, b5, b6 = math.inf, 0.0, 0.0, 0.0
    for w_ in range(2):
        if w_ == 0:
            x4, x5, x6 = aa, bb, cc
        else:
            x4, x5, x6 = aa + math.pi, math.pi - bb, cc + math.pi
        v4, ok4, d4 = _joint(x4, q_ref[3], lower[3], upper[3], continuous[3])
        v5, ok5, d5 = _joint(x5, q_ref[4], lower[4], upper[4], continuous[4])
        v6, ok6, d6 = _joint(x6, q_ref[5], lower[5], upper[5], continuous[5])
        cost = part + d4 + d5 + d6
        if ok4 and ok5 and ok6 and cost < best:
            best, b4, b5, b6 = cost, v4, v5, v6
    return best, b4, b5, b6


@numba.njit(cache=True)
def _ik_row(p0: float, p1: float, p2: float, R: tuple, q_ref: tuple, shoulder: tuple, lp: float, L2: float, L3: float,
            lower: tuple, upper: tuple, continuous: tuple, out: np.ndarray, work: np.ndarray) -> bool:  # pragma: no cover
    """``StrikePrior.ik`` of one row into ``out`` (6,): the branch nearest ``q_ref`` within the limits; False if none.
    ``R`` row by row (9), the arm's vectors as tuples (:func:`_arm`).

    Bounded, and bit for bit the reference's choice: the four arm branches' J1-J3 first (``work`` (4, 7) holds them:
    raw q1-q3, wrapped q1-q3, their share of the cost), then the wrists of the branch whose share is least, whose cost
    bounds the answer's; a branch whose J1-J3 alone cost more than that cannot be the answer and its wrist (3 atan2, a
    hypot, a sine and cosine: most of the IK's time) is not solved. The rest in the reference's order (the first of
    equal costs)."""
    dx = p0 - lp * R[0] - shoulder[0]
    dy = p1 - lp * R[3] - shoulder[1]
    dz = p2 - lp * R[6] - shoulder[2]
    r_xy = math.hypot(dx, dy)
    c3 = (r_xy * r_xy + dz * dz - L2 * L2 - L3 * L3) / (2 * L2 * L3)
    if not abs(c3) <= 1.0 + 1e-12:
        return False
    c3 = min(max(c3, -1.0), 1.0)
    q1f = math.atan2(dy, dx)
    ac3 = math.acos(c3)
    # the parts of q2 that depend on one of the two branch choices only, each made once: the other branch's are their
    # negatives (the C library's sin, atan2 are odd and cos even to the bit: it works on |x| and sets the sign; checked
    # on 25 million arguments), so atan2(L3 sin(-a), L2 + L3 cos(-a)) = -atan2(L3 sin a, L2 + L3 cos a) exactly
    elbow_p = math.atan2(L3 * math.sin(ac3), L2 + L3 * math.cos(ac3))
    elbow_m = -elbow_p
    shoulder_p = math.atan2(r_xy, dz)
    first, least = -1, math.inf
    for a_ in range(2):
        q1 = q1f if a_ == 0 else q1f + math.pi
        shoulder_q2 = shoulder_p if a_ == 0 else -shoulder_p
        v1, ok1, d1 = _joint(q1, q_ref[0], lower[0], upper[0], continuous[0])
        for b_ in range(2):
            k = 2 * a_ + b_
            q3 = ac3 if b_ == 0 else -ac3
            q2 = shoulder_q2 - (elbow_p if b_ == 0 else elbow_m)
            v2, ok2, d2 = _joint(q2, q_ref[1], lower[1], upper[1], continuous[1])
            v3, ok3, d3 = _joint(q3, q_ref[2], lower[2], upper[2], continuous[2])
            part = 0.0 + d1 + d2 + d3
            work[k, 0], work[k, 1], work[k, 2], work[k, 3], work[k, 4], work[k, 5] = q1, q2, q3, v1, v2, v3
            work[k, 6] = part if ok1 and ok2 and ok3 else math.nan
            if ok1 and ok2 and ok3 and part < least:
                first, least = k, part
    if first < 0:
        return False
    bound, f4, f5, f6 = _wrists(work[first, 0], work[first, 1], work[first, 2], least, R, q_ref, lower, upper, continuous)
    best = math.inf
    for k in range(4):
        part = work[k, 6]
        if not part <= bound:  # outside the limits, or dearer than an answer already known
            continue
        if k == first:
            c, v4, v5, v6 = bound, f4, f5, f6
        else:
            c, v4, v5, v6 = _wrists(work[k, 0], work[k, 1], work[k, 2], part, R, q_ref, lower, upper, continuous)
        if c < best:  # np.argmin: the first of equal costs
            best = c
            out[0], out[1], out[2], out[3], out[4], out[5] = work[k, 3], work[k, 4], work[k, 5], v4, v5, v6
    return best < math.inf


@numba.njit(cache=True)
def _six(a: np.ndarray) -> tuple:  # pragma: no cover (compiled)
    return a[0], a[1], a[2], a[3], a[4], a[5]


@numba.njit(cache=True)
def _six_bool(a: np.ndarray) -> tuple:  # pragma: no cover (compiled)
    return bool(a[0]), bool(a[1]), bool(a[2]), bool(a[3]), bool(a[4]), bool(a[5])


@numba.njit(cache=True)
def _three(a: np.ndarray) -> tuple:  # pragma: no cover (compiled)
    return a[0], a[1], a[2]


@numba.njit(cache=True)
def _rows(R: np.ndarray) -> tuple:  # pragma: no cover (compiled)
    """A 3x3 rotation's entries row by row (a tuple: passed by value, no reference count)."""
    return R[0, 0], R[0, 1], R[0, 2], R[1, 0], R[1, 1], R[1, 2], R[2, 0], R[2, 1], R[2, 2]


@numba.njit(cache=True)
def ik_pose(p: np.ndarray, R: np.ndarray, q_ref: np.ndarray, shoulder: np.ndarray, lp: float, L2: float, L3: float,
            lower: np.ndarray, upper: np.ndarray, continuous: np.ndarray) -> np.ndarray:  # pragma: no cover (compiled)
    """:func:`_ik_row` for one pose (6,), NaN where there is none: stage C's held orientation (one IK for every action;
    ``StrikePrior.ik_one``'s branch, within an ulp or two of its floats, in a fraction of its ~35 us of Python)."""
    out = np.empty(6)
    if not _ik_row(p[0], p[1], p[2], _rows(R), _six(q_ref), _three(shoulder), lp, L2, L3, _six(lower), _six(upper),
                   _six_bool(continuous), out, np.empty((4, 7))):
        out[:] = math.nan
    return out


@numba.njit(cache=True)
def held_pose(p: np.ndarray, v: np.ndarray, R: np.ndarray, gap_m: float, advance: float, z_min: float, drop: float,
              q_ref: np.ndarray, shoulder: np.ndarray, lp: float, L2: float, L3: float, lower: np.ndarray,
              upper: np.ndarray, continuous: np.ndarray) -> np.ndarray:  # pragma: no cover (compiled)
    """Stage C's one contact-ready pose (6,) for the ball ``p`` (p_s), ``v`` (its incoming velocity) and the held
    rotation ``R``: the blade where :func:`ttrobot.strike.aim_prior.blade_point` puts it (the same formulas, the same
    floats: a test), then :func:`ik_pose`; NaN where there is none. One call for what took numpy ~14 us and a second
    dispatch."""
    c = np.empty(3)
    if advance >= 0.0:
        nx, ny, nz = R[0, 2], R[1, 2], R[2, 2]
        vn = _dot(v[0], v[1], v[2], nx, ny, nz)
        c[0] = p[0] - gap_m * nx - advance * (v[0] - vn * nx)
        c[1] = p[1] - gap_m * ny - advance * (v[1] - vn * ny)
        c[2] = max(p[2] - gap_m * nz - advance * (v[2] - vn * nz) - drop, z_min)
    else:  # at p_s (blade_point's p + 0 n)
        c[0], c[1], c[2] = p[0] + 0.0 * R[0, 2], p[1] + 0.0 * R[1, 2], p[2] + 0.0 * R[2, 2]
    return ik_pose(c, R, q_ref, shoulder, lp, L2, L3, lower, upper, continuous)


@numba.njit(cache=True)
def _sign(x: float) -> float:  # pragma: no cover (compiled)
    """``np.sign`` of a scalar (0 at 0, NaN for NaN)."""
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    return x


@numba.njit(cache=True)
def _dot(a0: float, a1: float, a2: float, b0: float, b1: float, b2: float) -> float:  # pragma: no cover (compiled)
    return a0 * b0 + a1 * b1 + a2 * b2


_SCAN = 12
"""Times the whole-table rule's contact scan looks at, from the trigger to 30 ms after t_s (every ~6 ms)."""


@numba.njit(cache=True)
def _state(t_c: float, lead: float, q3: float, q4_: float, q5_: float, al4: float, al56: float, w4: float, w5: float,
           w6: float, T4: float,
           T5: float, T6: float, g4: float, g5: float, g6: float, F00: float, F01: float, F02: float, F10: float,
           F11: float, F12: float, F20: float, F21: float, F22: float, Wx: float, Wy: float, Wz: float,
           lp: float) -> tuple[float, float, float, float, float, float, float, float, float]:  # pragma: no cover
    """The blade centre, face normal and the wrist's angular velocity at ``t_c`` (relative to t_s) of the swing from
    the pose's wrist ``q3, q4_, q5_`` (J4-J6) at accelerations ``al4``, ``al56`` (numbers, not arrays: see :func:`_joint`)."""
    tau = max(t_c + lead, 0.0)
    qd4 = g4 * min(abs(w4), al4 * tau)
    qd5 = g5 * min(abs(w5), al56 * tau)
    qd6 = g6 * min(abs(w6), al56 * tau)
    q4 = q3 + g4 * (0.5 * al4 * (tau * tau) if tau < T4 else abs(w4) * (tau - 0.5 * T4))
    q5 = q4_ + g5 * (0.5 * al56 * (tau * tau) if tau < T5 else abs(w5) * (tau - 0.5 * T5))
    q6 = q5_ + g6 * (0.5 * al56 * (tau * tau) if tau < T6 else abs(w6) * (tau - 0.5 * T6))
    c4, s4, c5, s5, c6, s6 = math.cos(q4), math.sin(q4), math.cos(q5), math.sin(q5), math.cos(q6), math.sin(q6)
    s5c6 = s5 * c6
    M00, M02 = c4 * c5, c4 * s5c6 + s4 * s6
    M10, M12 = s4 * c5, s4 * s5c6 - c4 * s6
    M20, M22 = -s5, c5 * c6
    # R_paddle = R_fore M: its handle (column 0) and face normal (column 2)
    Hx = F00 * M00 + F01 * M10 + F02 * M20
    Hy = F10 * M00 + F11 * M10 + F12 * M20
    Hz = F20 * M00 + F21 * M10 + F22 * M20
    Nx = F00 * M02 + F01 * M12 + F02 * M22
    Ny = F10 * M02 + F11 * M12 + F12 * M22
    Nz = F20 * M02 + F21 * M12 + F22 * M22
    # J4 about the forearm, J5 about R_fore Rz(q4)'s y, J6 about R_fore Rz(q4) Ry(q5)'s x
    a5x, a5y, a5z = F01 * c4 - F00 * s4, F11 * c4 - F10 * s4, F21 * c4 - F20 * s4
    a6x = (F00 * c4 + F01 * s4) * c5 - F02 * s5
    a6y = (F10 * c4 + F11 * s4) * c5 - F12 * s5
    a6z = (F20 * c4 + F21 * s4) * c5 - F22 * s5
    ox = F02 * qd4 + a5x * qd5 + a6x * qd6
    oy = F12 * qd4 + a5y * qd5 + a6y * qd6
    oz = F22 * qd4 + a5z * qd5 + a6z * qd6
    return Wx + lp * Hx, Wy + lp * Hy, Wz + lp * Hz, Nx, Ny, Nz, ox, oy, oz


@numba.njit(cache=True)
def _first_touch(t_rest: float, lead: float, hi_t: float, q3: float, q4: float, q5: float, al4: float, al56: float,
                 w4: float, w5: float,
                 w6: float, T4: float, T5: float, T6: float, g4: float, g5: float, g6: float, F00: float, F01: float,
                 F02: float, F10: float, F11: float, F12: float, F20: float, F21: float, F22: float, Wx: float,
                 Wy: float, Wz: float, lp: float, px: float, py: float, pz: float, vx: float, vy: float, vz: float,
                 g: float, gap_m: float, gap0: float) -> float:  # pragma: no cover (compiled)
    """Where Newton starts under the whole-table rule: the first time on a grid from the trigger to ``hi_t`` at which the
    ball has reached the swinging face (linear between the grid's times); ``t_rest`` (the resting face's) when it
    touched before the trigger or never does. From the resting face's time alone Newton strayed for fast swings
    (the face has turned ~1 rad by t_s at 24 rad/s) and found no contact: the prior's landing at the ball's own side.
    ``gap0``: the gap at the trigger (the grid's first time), which the caller has from the resting face's state."""
    dt = (hi_t + lead) / _SCAN
    if gap0 <= 0.0:
        return t_rest
    t_prev, g_prev = -lead, gap0
    for k in range(1, _SCAN + 1):
        t = -lead + k * dt
        Px, Py, Pz, Nx, Ny, Nz, _, _, _ = _state(t, lead, q3, q4, q5, al4, al56, w4, w5, w6, T4, T5, T6, g4, g5, g6, F00,
                                                 F01, F02, F10, F11, F12, F20, F21, F22, Wx, Wy, Wz, lp)
        gap = _dot(px + vx * t - Px, py + vy * t - Py, pz + vz * t - 0.5 * g * (t * t) - Pz, Nx, Ny, Nz) - gap_m
        if gap <= 0.0:
            return t_prev + (t - t_prev) * g_prev / (g_prev - gap)
        t_prev, g_prev = t, gap
    return t_rest


@numba.njit(cache=True)
def prior_batch(v_in: np.ndarray, p_s: np.ndarray, A: np.ndarray, q_cr: np.ndarray, has_q: bool, R_base: np.ndarray,
                q_ref: np.ndarray, shoulder: np.ndarray, lp: float, L2: float, L3: float, lower: np.ndarray,
                upper: np.ndarray, continuous: np.ndarray, lead: float, gap_m: float, g: float, k: float, r: float,
                x_net_front: float, kappa: float, a4: float, a56: float, e: float, kt: float,
                n_newton: int, advance: np.ndarray, z_min: float, drop: float) -> np.ndarray:  # pragma: no cover
    """``StrikePrior.batch_numpy`` for ``A`` (n, 5); ``v_in``, ``p_s`` (m, 3), ``q_cr`` (m, 6) and ``advance`` (m,) with
    m = n or 1 (one row for every action); ``has_q`` False: the contact-ready poses by IK of each action's rotation, the
    blade centre at p_s, or where the ball meets the face (:func:`ttrobot.strike.aim_prior.blade_point`) for a row whose
    ``advance`` is >= 0. Returns (n, 3)."""
    n = A.shape[0]
    out = np.empty((n, 3))
    q = np.empty(6)
    Rr = np.empty((3, 3))
    T1 = np.empty((3, 3))
    work = np.empty((4, 7))
    alpha = np.array([a4, a56, a56])
    qr, lo_q, hi_q, co, sh = _six(q_ref), _six(lower), _six(upper), _six_bool(continuous), _three(shoulder)
    vt = -g / k if k else 0.0
    lo_t, hi_t = -lead - 0.03, 0.03
    shared = has_q and q_cr.shape[0] == 1  # stage C's held orientation: one pose for every row
    made = False
    F00 = F01 = F02 = F10 = F11 = F12 = F20 = F21 = F22 = Wx = Wy = Wz = 0.0
    for i in range(n):
        iv = i if v_in.shape[0] > 1 else 0
        ip = i if p_s.shape[0] > 1 else 0
        vx, vy, vz = v_in[iv, 0], v_in[iv, 1], v_in[iv, 2]
        px, py, pz = p_s[ip, 0], p_s[ip, 1], p_s[ip, 2]
        # ---- the contact-ready pose
        ia = i if advance.shape[0] > 1 else 0
        shifted = advance[ia] >= 0.0
        if has_q:
            iq = i if q_cr.shape[0] > 1 else 0
            for j in range(6):
                q[j] = q_cr[iq, j]
            found = True
            for j in range(6):
                if q[j] != q[j]:
                    found = False
        else:
            cy, sy, ct, st = math.cos(A[i, 0]), math.sin(A[i, 0]), math.cos(A[i, 1]), math.sin(A[i, 1])
            # Rz(yaw) R_base, then (.) Rx(tilt)
            for c in range(3):
                T1[0, c] = cy * R_base[0, c] - sy * R_base[1, c]
                T1[1, c] = sy * R_base[0, c] + cy * R_base[1, c]
                T1[2, c] = R_base[2, c]
            for rw in range(3):
                Rr[rw, 0] = T1[rw, 0]
                Rr[rw, 1] = T1[rw, 1] * ct + T1[rw, 2] * st
                Rr[rw, 2] = -T1[rw, 1] * st + T1[rw, 2] * ct
            cx_, cy_b, cz_ = px, py, pz
            if shifted:  # the blade where the ball meets its face (aim_prior.blade_point)
                nx_, ny_, nz_ = Rr[0, 2], Rr[1, 2], Rr[2, 2]
                vn_ = _dot(vx, vy, vz, nx_, ny_, nz_)
                s_ = advance[ia]
                cx_ = px - gap_m * nx_ - s_ * (vx - vn_ * nx_)
                cy_b = py - gap_m * ny_ - s_ * (vy - vn_ * ny_)
                cz_ = max(pz - gap_m * nz_ - s_ * (vz - vn_ * nz_) - drop, z_min)
            found = _ik_row(cx_, cy_b, cz_, _rows(Rr), qr, sh, lp, L2, L3, lo_q, hi_q, co, q, work)
        if not found:  # what numpy's NaN pose gives: no landing, and "as low as can be" at the net
            out[i, 0], out[i, 1], out[i, 2] = math.nan, math.nan, -1.0
            continue
        # ---- the arm's fixed part at this pose (J1-J3 do not move during the swing): once for a pose every row shares
        if not (shared and made):
            c1, s1 = math.cos(q[0]), math.sin(q[0])
            c2, s2 = math.cos(q[1]), math.sin(q[1])
            aq = q[1] + q[2]
            ca, sa = math.cos(aq), math.sin(aq)
            F00, F01, F02 = c1 * ca, -s1, c1 * sa  # R_fore
            F10, F11, F12 = s1 * ca, c1, s1 * sa
            F20, F21, F22 = -sa, 0.0, ca
            ex, ey, ez = shoulder[0] + L2 * (c1 * s2), shoulder[1] + L2 * (s1 * s2), shoulder[2] + L2 * c2
            Wx, Wy, Wz = ex + L3 * F02, ey + L3 * F12, ez + L3 * F22  # the wrist centre
            made = True
        w4, w5, w6 = A[i, 2], A[i, 3], A[i, 4]
        T4, T5, T6 = abs(w4) / alpha[0], abs(w5) / alpha[1], abs(w6) / alpha[2]
        g4, g5, g6 = _sign(w4), _sign(w5), _sign(w6)
        # Newton on the gap from the state at each time (t = -lead first: at rest until the trigger)
        t_c = -lead
        Px = Py = Pz = Nx = Ny = Nz = ox = oy = oz = 0.0
        for it in range(n_newton + 2):
            Px, Py, Pz, Nx, Ny, Nz, ox, oy, oz = _state(t_c, lead, q[3], q[4], q[5], a4, a56, w4, w5, w6, T4, T5, T6, g4,
                                                        g5, g6, F00, F01, F02, F10, F11, F12, F20, F21, F22, Wx, Wy, Wz, lp)
            if it == 0:  # the time it would reach the face at rest
                vn0 = _dot(vx, vy, vz, Nx, Ny, Nz)
                g0 = gap_m
                if shifted:  # the blade is not at p_s: the ball's distance from its plane at t_s counts
                    g0 = gap_m - _dot(px - Px, py - Py, pz - Pz, Nx, Ny, Nz)
                t_c = _clip(g0 / (vn0 if vn0 < -1e-3 else -1e-3), lo_t, hi_t)
                if shifted:  # the swing meets the ball before that: Newton from the scan's first touch
                    t0 = -lead  # the scan's first time, where this state is (at rest until the trigger)
                    gap0 = _dot(px + vx * t0 - Px, py + vy * t0 - Py, pz + vz * t0 - 0.5 * g * (t0 * t0) - Pz,
                                Nx, Ny, Nz) - gap_m
                    t_c = _first_touch(t_c, lead, hi_t, q[3], q[4], q[5], a4, a56, w4, w5, w6, T4, T5, T6, g4, g5, g6, F00,
                                       F01, F02, F10, F11, F12, F20, F21, F22, Wx, Wy, Wz, lp, px, py, pz, vx, vy, vz, g,
                                       gap_m, gap0)
                continue
            if it == n_newton + 1:
                break  # the state at the contact time
            bx, by, bz = px + vx * t_c, py + vy * t_c, pz + vz * t_c - 0.5 * g * (t_c * t_c)
            vbz = vz - g * t_c
            dx, dy, dz = bx - Px, by - Py, bz - Pz
            gap = _dot(dx, dy, dz, Nx, Ny, Nz) - gap_m
            rx, ry, rz = Px - Wx, Py - Wy, Pz - Wz
            cx, cy_, cz = oy * rz - oz * ry, oz * rx - ox * rz, ox * ry - oy * rx  # om x (P - W)
            kx, ky, kz = oy * Nz - oz * Ny, oz * Nx - ox * Nz, ox * Ny - oy * Nx  # om x N
            rate = _dot(vx - cx, vy - cy_, vbz - cz, Nx, Ny, Nz) + _dot(dx, dy, dz, kx, ky, kz)
            t_next = _clip(t_c - gap / (rate if rate < -1e-3 else -1e-3), lo_t, hi_t)
            if t_next == t_c:  # a fixed point (or held at a bound): the state in hand is the contact's, as the steps left
                break  # would find it again
            t_c = t_next
        # ---- the reflection at t_c
        bx, by, bz = px + vx * t_c, py + vy * t_c, pz + vz * t_c - 0.5 * g * (t_c * t_c)
        vbz = vz - g * t_c
        cpx, cpy, cpz = bx - r * Nx - Wx, by - r * Ny - Wy, bz - r * Nz - Wz
        vpx, vpy, vpz = oy * cpz - oz * cpy, oz * cpx - ox * cpz, ox * cpy - oy * cpx
        relx, rely, relz = vx - vpx, vy - vpy, vbz - vpz
        vn = _dot(relx, rely, relz, Nx, Ny, Nz)
        tx, ty, tz = relx - vn * Nx, rely - vn * Ny, relz - vn * Nz
        u = math.sqrt(tx * tx + ty * ty + tz * tz)
        mag = min(kt * (1.0 + e) * abs(vn), u / kappa)
        keep = 1.0 - mag / max(u, 1e-9)
        Vx = vpx + tx * keep - e * vn * Nx
        Vy = vpy + ty * keep - e * vn * Ny
        Vz = vpz + tz * keep - e * vn * Nz
        # ---- the flight to z = r (gravity, linear drag) and the height at the net's front plane
        disc = max(Vz * Vz + 2.0 * g * max(bz - r, 0.0), 0.0)
        t = (Vz + math.sqrt(disc)) / g
        for _ in range(6):  # Newton from the drag-free root (z is concave in t)
            if k == 0.0:
                z, zd = bz + Vz * t - 0.5 * g * t * t, Vz - g * t
            else:
                ek = math.exp(-k * t)
                z, zd = bz + vt * t + (Vz - vt) * (1.0 - ek) / k, vt + (Vz - vt) * ek
            t_next = t - (z - r) / (zd if abs(zd) > 1e-6 else -1e-6)
            if t_next == t:  # a fixed point: the steps left would give it again (the same floats, fewer exp)
                break
            t = t_next
        t = max(t, 0.0)
        fx = (1.0 - math.exp(-k * t)) / k if k else t
        out[i, 0], out[i, 1] = bx + Vx * fx, by + Vy * fx
        if Vx > 1e-3:
            ddx = x_net_front - bx
            if k:
                un = 1.0 - k * ddx / Vx
                t_n = -math.log(max(un, 1e-12)) / k if un > 0.0 else 10.0
            else:
                t_n = ddx / Vx
            t_n = min(t_n, 10.0)
            if k == 0.0:
                z_n = bz + Vz * t_n - 0.5 * g * t_n * t_n
            else:
                z_n = bz + vt * t_n + (Vz - vt) * (1.0 - math.exp(-k * t_n)) / k
            out[i, 2] = max(z_n, -1.0) if z_n == z_n else z_n
        else:
            out[i, 2] = -1.0  # never reaches the net: as low as can be
    return out
