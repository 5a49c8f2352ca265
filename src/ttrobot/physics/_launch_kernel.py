"""Our own: the whole-table launcher's shooting solve (``physics/shooting.py``) compiled with numba, the same floats.

Every whole-table throw draws ~6 targets and solves each: ``_guesses`` (a 48-point grid of the drag-free crossing
height, then bisections: ~300 table bounces) and ``_newton`` (4 flights an iteration). In Python floats that was
~1.5 ms of CPU a throw (p99 ~10 ms), ~2.5 µs per physics step of a whole-table episode. Here the same operations run
in the same order on IEEE doubles (no fastmath: no reassociation, no fused multiply-adds; ``math.exp``, ``math.log``
are the C library's, as Python's; ``math.sqrt`` is IEEE's correctly rounded root in both):

- :func:`guesses` is ``_guesses`` without its sort (the sort by ``np.linalg.norm`` stays in numpy);
- :func:`fly_linear` is ``FlightModel._fly_linear`` (the paper's air, closed form), :func:`fly_rk4`
  ``FlightModel._fly_rk4`` (any other air: the RK4 segments of :mod:`ttrobot.physics._flight_kernel` with the table's
  bounce between them), each as a record;
- :func:`newton_eval_linear` (:func:`newton_eval_rk4` in another air) is one pass of ``_newton``'s loop body: the
  residual at v and, unless it has converged or is not finite, its forward-difference Jacobian. The 3x3 solve stays
  ``np.linalg.solve`` (numpy's OpenBLAS; numba's ``np.linalg.solve`` calls SciPy's, another build: equal on 200,000
  random systems here, but not the same library), and so does the step's scaling.

The Python forms stay as the references; ``tests/physics/test_launch_kernel.py`` holds the two equal bit for bit.
Where Python's ``math.exp`` raises ``OverflowError`` this kernel raises it too.

``prm`` (:data:`N_PRM` floats), in order: the 10 of ``_flight_kernel`` (g, k_lin, k_drag, k_lift, k_spin, ball radius r,
plane x a, net x, RK4 step, t_max), then the table's bounce (its radius, mu, e, kappa, rolling cap as 1/0).

A flight's record (:data:`N_REC` floats): bounce (3), bounce time, crossing (3), crossing time, net z, bounces,
crossing velocity (3); NaN where ``Flight`` has NaN.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ttrobot.physics._bounce_kernel import bounce_floats
from ttrobot.physics._flight_kernel import PLANE, TABLE, fly_segment

G, K_LIN, R, PLANE_X, NET_X, T_MAX = 0, 1, 5, 6, 7, 9
TB_R, TB_MU, TB_E, TB_KAPPA, TB_CAP = 10, 11, 12, 13, 14
N_PRM, N_REC = 15, 13
BAD, DONE, MORE = 0, 1, 2
""":func:`newton_eval_linear`'s answers: the residual (or a Jacobian column's) is not finite; converged; a step to take."""
EPS = 1e-5
"""``_newton``'s forward-difference step (m/s)."""


@numba.njit(cache=True)
def _exp(x: float) -> float:  # pragma: no cover
    """``math.exp`` as Python's: ``OverflowError`` where a finite argument overflows."""
    e = math.exp(x)
    if e == math.inf and x != math.inf:
        raise OverflowError("math range error")
    return e


@numba.njit(cache=True)
def _pos(px: float, py: float, pz: float, vx: float, vy: float, vz: float, t: float, g: float, k: float
         ) -> tuple[float, float, float, float, float, float]:  # pragma: no cover
    """``_fly_linear``'s ``pos``: position and velocity at t."""
    if k == 0.0:
        zt = -0.5 * g * t * t
        return (px + vx * t + 0.0, py + vy * t + 0.0, pz + vz * t + zt,
                vx + 0.0, vy + 0.0, vz + -g * t)
    e = _exp(-k * t)
    vt = -g / k
    c = 1.0 - e
    return (px + 0.0 * t + (vx - 0.0) * c / k, py + 0.0 * t + (vy - 0.0) * c / k, pz + vt * t + (vz - vt) * c / k,
            0.0 + (vx - 0.0) * e, 0.0 + (vy - 0.0) * e, vt + (vz - vt) * e)


@numba.njit(cache=True)
def _pos_z(pz: float, vz: float, t: float, g: float, k: float) -> tuple[float, float]:  # pragma: no cover
    """``_pos``'s height and vertical velocity alone (the same floats)."""
    if k == 0.0:
        zt = -0.5 * g * t * t
        return pz + vz * t + zt, vz + -g * t
    e = _exp(-k * t)
    vt = -g / k
    c = 1.0 - e
    return pz + vt * t + (vz - vt) * c / k, vt + (vz - vt) * e


@numba.njit(cache=True)
def _t_at_x(px: float, vx: float, x: float, k: float) -> float:  # pragma: no cover
    """``_fly_linear``'s ``t_at_x``."""
    if vx >= 0.0:
        return math.inf
    u = 1.0 - k * (x - px) / vx if k != 0.0 else 0.0
    if k == 0.0:
        return (x - px) / vx
    return -math.log(u) / k if u > 0.0 else math.inf


@numba.njit(cache=True)
def _t_at_floor(pz: float, vz: float, t_start: float, g: float, k: float, r: float) -> float:  # pragma: no cover
    """``_fly_linear``'s ``t_at_floor``."""
    disc = vz * vz + 2.0 * g * (pz - r)
    if disc < 0.0:
        return math.inf
    t = (vz + math.sqrt(disc)) / g
    for _ in range(20):
        z, w = _pos_z(pz, vz, t, g, k)
        step = (z - r) / w if w != 0.0 else 0.0
        t -= step
        if abs(step) < 1e-13:
            break
    return t if t > t_start else math.inf


@numba.njit(cache=True)
def _put(rec: np.ndarray, i: int, x: float, y: float, z: float) -> None:  # pragma: no cover
    rec[i], rec[i + 1], rec[i + 2] = x, y, z


@numba.njit(cache=True)
def fly_linear(p: np.ndarray, v: np.ndarray, w: np.ndarray, prm: np.ndarray, rec: np.ndarray) -> None:  # pragma: no cover
    """``FlightModel._fly_linear`` from p, v, w (3,) each into the record ``rec`` (:data:`N_REC`)."""
    g, k, r = prm[G], prm[K_LIN], prm[R]
    nan = math.nan
    rec[:] = nan
    px, py, pz, vx, vy, vz = p[0], p[1], p[2], v[0], v[1], v[2]
    net_z = nan
    t_net = _t_at_x(px, vx, prm[NET_X], k)
    t_b = _t_at_floor(pz, vz, 0.0, g, k, r)
    t_plane = _t_at_x(px, vx, prm[PLANE_X], k)
    if math.isfinite(t_net) and t_net < t_b:
        net_z = _pos_z(pz, vz, t_net, g, k)[0]
    rec[8] = net_z
    if t_plane <= t_b:
        rec[9] = 0.0
        if not math.isfinite(t_plane):
            return
        q = _pos(px, py, pz, vx, vy, vz, t_plane, g, k)
        _put(rec, 4, q[0], q[1], q[2])
        rec[7] = t_plane
        _put(rec, 10, q[3], q[4], q[5])
        return
    q = _pos(px, py, pz, vx, vy, vz, t_b, g, k)
    bx, by, bz = q[0], q[1], r
    o = bounce_floats(q[3], q[4], q[5], w[0], w[1], w[2], prm[TB_R], prm[TB_MU], prm[TB_E], prm[TB_KAPPA],
                      prm[TB_CAP] != 0.0)
    ox, oy, oz = o[0], o[1], o[2]
    if math.isnan(net_z):
        t_n2 = _t_at_x(bx, ox, prm[NET_X], k)
        if math.isfinite(t_n2):
            net_z = _pos_z(bz, oz, t_n2, g, k)[0]
    _put(rec, 0, bx, by, bz)
    rec[3], rec[8], rec[9] = t_b, net_z, 1.0
    t2 = _t_at_x(bx, ox, prm[PLANE_X], k)
    if not math.isfinite(t2) or t_b + t2 > prm[T_MAX]:
        return
    if _t_at_floor(bz + 1e-12, oz, 1e-9, g, k, r) < t2:
        rec[9] = 2.0
        return
    q = _pos(bx, by, bz, ox, oy, oz, t2, g, k)
    _put(rec, 4, q[0], q[1], q[2])
    rec[7] = t_b + t2
    _put(rec, 10, q[3], q[4], q[5])


@numba.njit(cache=True)
def fly_rk4(p: np.ndarray, v: np.ndarray, w: np.ndarray, prm: np.ndarray, rec: np.ndarray) -> None:  # pragma: no cover
    """``FlightModel._fly_rk4`` into ``rec``: ``fly_segment`` to each event, the table's bounce between."""
    nan = math.nan
    rec[:] = nan
    s = np.empty(9)
    s[0:3], s[3:6], s[6:9] = p, v, w
    net_z, bounces, t = nan, 0, 0.0
    while True:
        out = fly_segment(s, t, net_z, prm)
        event, t, net_z = int(out[0]), out[1], out[11]
        if event == TABLE:
            bounces += 1
            if bounces > 1:
                break
            rec[0:3] = out[2:5]
            rec[3] = t
            o = bounce_floats(out[5], out[6], out[7], out[8], out[9], out[10], prm[TB_R], prm[TB_MU], prm[TB_E],
                              prm[TB_KAPPA], prm[TB_CAP] != 0.0)
            s[0], s[1], s[2] = out[2], out[3], prm[R]
            s[3], s[4], s[5], s[6], s[7], s[8] = o[0], o[1], o[2], o[3], o[4], o[5]
            continue
        if event == PLANE:
            rec[4:7] = out[2:5]
            rec[7] = t
            rec[10:13] = out[5:8]
        break
    rec[8], rec[9] = net_z, float(bounces)


@numba.njit(cache=True)
def _fill(rec: np.ndarray, goal: np.ndarray, F: np.ndarray) -> bool:  # pragma: no cover
    """``solve_launch``'s ``resid`` of a flown record into F (NaN unless one bounce); whether all of F is finite."""
    if rec[9] != 1.0:
        F[:] = math.nan
        return False
    F[0], F[1], F[2] = rec[0] - goal[0], rec[5] - goal[1], rec[6] - goal[2]
    return math.isfinite(F[0]) and math.isfinite(F[1]) and math.isfinite(F[2])


@numba.njit(cache=True)
def _nudge(v: np.ndarray, i: int, vd: np.ndarray) -> np.ndarray:  # pragma: no cover
    """``v + d`` with ``d`` zero but ``d[i]`` = :data:`EPS` (``_newton``'s Jacobian column i)."""
    for j in range(3):
        vd[j] = v[j] + (EPS if j == i else 0.0)
    return vd


@numba.njit(cache=True)
def _column(J: np.ndarray, i: int, Fi: np.ndarray, F: np.ndarray) -> None:  # pragma: no cover
    for j in range(3):
        J[j, i] = (Fi[j] - F[j]) / EPS


# Two entry points per use, one per air, so that the paper's world never compiles the RK4 flight (~5 s cold).
@numba.njit(cache=True)
def newton_eval_linear(v: np.ndarray, p: np.ndarray, w: np.ndarray, goal: np.ndarray, tol: float, prm: np.ndarray,
                       jac: bool, F: np.ndarray, J: np.ndarray, rec: np.ndarray) -> int:  # pragma: no cover
    """``_newton`` at v in the paper's air: the residual F (its flight's record into ``rec``) and, if ``jac``, the
    Jacobian J. :data:`BAD` where the reference returns None (F, or a Jacobian column's residual, not finite),
    :data:`DONE` where it returns (v, flight) (max |F| < tol), else :data:`MORE` (J filled when ``jac``)."""
    fly_linear(p, v, w, prm, rec)
    if not _fill(rec, goal, F):
        return BAD
    if max(abs(F[0]), abs(F[1]), abs(F[2])) < tol:
        return DONE
    if jac:
        vd, Fi, tmp = np.empty(3), np.empty(3), np.empty(N_REC)
        for i in range(3):
            fly_linear(p, _nudge(v, i, vd), w, prm, tmp)
            if not _fill(tmp, goal, Fi):
                return BAD
            _column(J, i, Fi, F)
    return MORE


@numba.njit(cache=True)
def newton_eval_rk4(v: np.ndarray, p: np.ndarray, w: np.ndarray, goal: np.ndarray, tol: float, prm: np.ndarray,
                    jac: bool, F: np.ndarray, J: np.ndarray, rec: np.ndarray) -> int:  # pragma: no cover
    """:func:`newton_eval_linear` in any other air (the RK4 flight)."""
    fly_rk4(p, v, w, prm, rec)
    if not _fill(rec, goal, F):
        return BAD
    if max(abs(F[0]), abs(F[1]), abs(F[2])) < tol:
        return DONE
    if jac:
        vd, Fi, tmp = np.empty(3), np.empty(3), np.empty(N_REC)
        for i in range(3):
            fly_rk4(p, _nudge(v, i, vd), w, prm, tmp)
            if not _fill(tmp, goal, Fi):
                return BAD
            _column(J, i, Fi, F)
    return MORE


@numba.njit(cache=True)
def _z_cross(t1: float, x0: float, y0: float, z0: float, bx: float, cy: float, cz: float, wx: float, wy: float,
             wz: float, prm: np.ndarray, v_out: np.ndarray) -> float:  # pragma: no cover
    """``_guesses``' ``z_cross``: the crossing's height error, the launch velocity into ``v_out``."""
    r, g, a_x = prm[R], prm[G], prm[PLANE_X]
    tr, mu, e, kappa, cap = prm[TB_R], prm[TB_MU], prm[TB_E], prm[TB_KAPPA], prm[TB_CAP] != 0.0
    vx = -(x0 - bx) / t1
    vz = (r - z0 + 0.5 * g * t1 * t1) / t1
    vy = (cy - y0) / (t1 * (1.0 + (bx - a_x) / (x0 - bx)))
    for _ in range(2):
        vo = bounce_floats(vx, vy, vz - g * t1, wx, wy, wz, tr, mu, e, kappa, cap)
        if vo[0] >= -1e-6:
            v_out[0], v_out[1], v_out[2] = 0.0, 0.0, 0.0
            return math.nan
        t2 = (bx - a_x) / -vo[0]
        vy = (cy - y0 - vo[1] * t2) / t1 if t1 > 0 else vy
        vy = 0.5 * (vy + (cy - y0) / (t1 + t2))
    vo = bounce_floats(vx, vy, vz - g * t1, wx, wy, wz, tr, mu, e, kappa, cap)
    t2 = (bx - a_x) / -vo[0] if vo[0] < 0 else math.nan
    v_out[0], v_out[1], v_out[2] = vx, vy, vz
    return r + vo[2] * t2 - 0.5 * g * t2 * t2 - cz


@numba.njit(cache=True)
def guesses(p0: np.ndarray, w0: np.ndarray, bx: float, cy: float, cz: float, grid: np.ndarray,
            prm: np.ndarray) -> np.ndarray:  # pragma: no cover
    """``_guesses``' launch velocities (k, 3), in the grid's order (unsorted)."""
    x0, y0, z0 = p0[0], p0[1], p0[2]
    if not prm[PLANE_X] < bx < x0:
        return np.empty((0, 3))
    wx, wy, wz = w0[0], w0[1], w0[2]
    n = grid.size
    vals, tmp = np.empty(n), np.empty(3)
    for i in range(n):
        vals[i] = _z_cross(grid[i], x0, y0, z0, bx, cy, cz, wx, wy, wz, prm, tmp)
    out = np.empty((n - 1, 3))
    m = 0
    for i in range(n - 1):
        fa, fb = vals[i], vals[i + 1]
        if not (math.isfinite(fa) and math.isfinite(fb)) or fa * fb > 0:
            continue
        lo, hi = grid[i], grid[i + 1]
        for _ in range(30):
            mid = 0.5 * (lo + hi)
            fm = _z_cross(mid, x0, y0, z0, bx, cy, cz, wx, wy, wz, prm, tmp)
            if not math.isfinite(fm):
                break
            if (fm > 0) == (fa > 0):
                lo, fa = mid, fm
            else:
                hi = mid
        _z_cross(0.5 * (lo + hi), x0, y0, z0, bx, cy, cz, wx, wy, wz, prm, out[m])
        m += 1
    return out[:m].copy()
