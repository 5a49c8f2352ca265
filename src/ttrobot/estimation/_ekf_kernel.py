"""The spin EKF's inner loops compiled with numba: flight (RK4 of BallAero's law), the table bounce, updates, prediction.

Written out in scalar loops because each call is small (a 9-vector, a 9 x 9 covariance) and called
hundreds of times per throw: numpy's per-call overhead (~1-5 µs a call) was the whole cost of the
batch fit this replaces. Everything here mirrors :class:`ttrobot.physics.forces.BallAero` and
:class:`ttrobot.physics.bounce.TableBounce` (tested against both in ``tests/estimation/test_ekf.py``).

``prm`` holds, in order: g, k_lin (1/s), k_drag (1/m), k_lift, k_spin (1/s), table restitution e,
friction mu, ball radius r, kappa (1 + m r^2 / I), rolling cap (1.0 or 0.0).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, cast

import numba
import numpy as np
from numba.core import types
from numba.extending import intrinsic

N = 9


def _fma_typing(typingctx: Any, a: Any, b: Any, c: Any) -> tuple[Any, Any]:  # pragma: no cover (compiled)
    """a * b + c rounded once (LLVM's fma): the step of OpenBLAS's matrix product where it runs FMA kernels (this
    machine's: numba's and numpy's ``@`` on the filter's small products give the same floats as these fused sums)."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        return builder.fma(*args)

    return sig, codegen


_fma: Callable[[float, float, float], float] = cast(Any, intrinsic(_fma_typing))


@numba.njit(cache=True, inline="always")
def _deriv(x: np.ndarray, prm: np.ndarray, out: np.ndarray) -> None:
    g, kl, kd, kL, ks = prm[0], prm[1], prm[2], prm[3], prm[4]
    vx, vy, vz = x[3], x[4], x[5]
    wx, wy, wz = x[6], x[7], x[8]
    s = math.sqrt(vx * vx + vy * vy + vz * vz)
    out[0] = vx
    out[1] = vy
    out[2] = vz
    out[3] = -kl * vx - kd * s * vx + kL * (wy * vz - wz * vy)
    out[4] = -kl * vy - kd * s * vy + kL * (wz * vx - wx * vz)
    out[5] = -g - kl * vz - kd * s * vz + kL * (wx * vy - wy * vx)
    out[6] = -ks * wx
    out[7] = -ks * wy
    out[8] = -ks * wz


@numba.njit(cache=True)
def _rk4_into(x: np.ndarray, h: float, prm: np.ndarray, out: np.ndarray, w: np.ndarray) -> None:
    """One RK4 step of length ``h`` (may be negative) from state ``x`` (9,) into ``out`` (may be ``x`` itself); ``w``
    (5, 9): scratch rows (not ``x`` or ``out``). Nothing allocated: a prediction makes ~100 steps."""
    k1, k2, k3, k4, tmp = w[0], w[1], w[2], w[3], w[4]
    _deriv(x, prm, k1)
    for i in range(N):
        tmp[i] = x[i] + 0.5 * h * k1[i]
    _deriv(tmp, prm, k2)
    for i in range(N):
        tmp[i] = x[i] + 0.5 * h * k2[i]
    _deriv(tmp, prm, k3)
    for i in range(N):
        tmp[i] = x[i] + h * k3[i]
    _deriv(tmp, prm, k4)
    for i in range(N):
        out[i] = x[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


@numba.njit(cache=True)
def flow(x: np.ndarray, dt: float, hmax: float, prm: np.ndarray) -> np.ndarray:
    """The state ``dt`` s on (no bounce), in RK4 steps of at most ``hmax``."""
    n = max(1, int(math.ceil(abs(dt) / hmax - 1e-9)))
    h = dt / n
    y = x.copy()
    w = np.empty((5, N))
    for _ in range(n):
        _rk4_into(y, h, prm, y, w)
    return y


@numba.njit(cache=True)
def _jac_f(x: np.ndarray, prm: np.ndarray) -> np.ndarray:
    """df/dx (9, 9) of the flight law."""
    A = np.empty((N, N))
    _jac_f_into(x, prm, A)
    return A


@numba.njit(cache=True)
def _jac_f_into(x: np.ndarray, prm: np.ndarray, A: np.ndarray) -> None:
    """:func:`_jac_f` written into ``A`` (9, 9)."""
    kl, kd, kL, ks = prm[1], prm[2], prm[3], prm[4]
    vx, vy, vz = x[3], x[4], x[5]
    wx, wy, wz = x[6], x[7], x[8]
    A[:, :] = 0.0
    A[0, 3] = 1.0
    A[1, 4] = 1.0
    A[2, 5] = 1.0
    s = math.sqrt(vx * vx + vy * vy + vz * vz)
    v = (vx, vy, vz)
    for i in range(3):
        for j in range(3):
            A[3 + i, 3 + j] = -kd * (v[i] * v[j] / s if s > 0.0 else 0.0)
        A[3 + i, 3 + i] += -kl - kd * s
    # + kL [w]x on v
    A[3, 4] += -kL * wz
    A[3, 5] += kL * wy
    A[4, 3] += kL * wz
    A[4, 5] += -kL * wx
    A[5, 3] += -kL * wy
    A[5, 4] += kL * wx
    # d(kL w x v)/dw = -kL [v]x
    A[3, 7] = kL * vz
    A[3, 8] = -kL * vy
    A[4, 6] = -kL * vz
    A[4, 8] = kL * vx
    A[5, 6] = kL * vy
    A[5, 7] = -kL * vx
    for i in range(3):
        A[6 + i, 6 + i] = -ks


@numba.njit(cache=True, inline="always")
def _nz(i: int) -> tuple[int, int, int]:
    """Row ``i``'s nonzero columns of Phi = I + A h + (A h)^2 / 2 (any state, any world): ``first`` (or -1), then
    ``lo..hi-1``. Position rows: themselves and the velocity and spin columns; velocity rows: velocity and spin; spin
    rows: themselves (A's rows: a position row has its velocity's column only, the others as Phi's)."""
    if i < 3:
        return i, 3, N
    if i < 6:
        return -1, 3, N
    return i, 0, 0


@numba.njit(cache=True)
def _cov_step(P: np.ndarray, x: np.ndarray, h: float, prm: np.ndarray, qa: float, qw: float) -> np.ndarray:
    """P after ``h`` s from state ``x``: Phi P Phi^T + Q, Phi = I + A h + (A h)^2 / 2, white acceleration noise.

    Written as loops: numba's ``@`` on 9 x 9 arrays goes through BLAS and cost more than the arithmetic. Each product
    sums only the terms whose factor of A or Phi can be nonzero (:func:`_nz`), in the same order as the full products
    (``tests/estimation/test_ekf.py``): a term left out is an exact zero, and a sum from 0.0 is the same floats without it
    (a test holds the two equal bit for bit), at ~40% of the multiplications.
    """
    Pn = np.empty((N, N))
    _cov_step_into(P, x, h, prm, qa, qw, Pn, np.empty((3, N, N)))
    return Pn


@numba.njit(cache=True)
def _cov_step_into(P: np.ndarray, x: np.ndarray, h: float, prm: np.ndarray, qa: float, qw: float, Pn: np.ndarray,
                   M: np.ndarray, nc: int = N) -> None:
    """:func:`_cov_step` written into ``Pn`` (may be ``P`` itself: ``P`` is read before ``Pn`` is written); ``M`` (3, 9,
    9): scratch.

    ``nc`` 6: only the (p, v) block (:func:`_cov_step6_into`), for a world without lift (k_lift 0), where Phi's (p, v)
    rows have exact zeros in the spin columns: the block is then the same floats as with ``nc`` 9 (the terms left out
    are exact zeros, summed after the others), and ``Pn``'s spin rows and columns are left as they were (``Pn`` is
    ``P``: unchanged). ``nc`` 3: the same block where there is no quadratic drag either (:func:`_cov_step_axes_into`).
    """
    if nc == 6:
        _cov_step6_into(P, x, h, prm, qa, Pn, M)
        return
    if nc == 3:
        _cov_step_axes_into(P, x, h, prm, qa, Pn, M)
        return
    A, Phi, T = M[0], M[1], M[2]
    _jac_f_into(x, prm, A)
    hh = 0.5 * h * h
    for i in range(N):
        for j in range(N):
            acc = 0.0
            if i < 3:
                acc += A[i, i + 3] * A[i + 3, j]
            elif i < 6:
                for k in range(3, N):
                    acc += A[i, k] * A[k, j]
            else:
                acc += A[i, i] * A[i, j]
            Phi[i, j] = A[i, j] * h + hh * acc
        Phi[i, i] += 1.0
    for i in range(N):
        first, lo, hi = _nz(i)
        for j in range(N):
            acc = 0.0
            if first >= 0:
                acc += Phi[i, first] * P[first, j]
            for k in range(lo, hi):
                acc += Phi[i, k] * P[k, j]
            T[i, j] = acc
    for j in range(N):
        first, lo, hi = _nz(j)
        for i in range(j + 1):
            acc = 0.0
            if first >= 0:
                acc += T[i, first] * Phi[j, first]
            for k in range(lo, hi):
                acc += T[i, k] * Phi[j, k]
            Pn[i, j] = acc
            Pn[j, i] = acc
    _add_noise(Pn, h, qa, qw)


@numba.njit(cache=True)
def _cov_step6_into(P: np.ndarray, x: np.ndarray, h: float, prm: np.ndarray, qa: float, Pn: np.ndarray,
                    M: np.ndarray) -> None:
    """The (p, v) block of :func:`_cov_step_into` (``nc`` 6), its sums written out: each the same terms from 0.0 in the
    same order as the loops' (a position row of Phi: itself and the velocity columns; a velocity row: the velocity
    columns), in two thirds of their time (measured: 0.27 against 0.41 µs; the whole 9 x 9 step 0.69 µs)."""
    A, Phi, T = M[0], M[1], M[2]
    _jac_f_into(x, prm, A)
    hh = 0.5 * h * h
    for i in range(3):
        for j in range(6):
            Phi[i, j] = A[i, j] * h + hh * (0.0 + A[i, i + 3] * A[i + 3, j])
        Phi[i, i] += 1.0
    for i in range(3, 6):
        for j in range(6):
            Phi[i, j] = A[i, j] * h + hh * (0.0 + A[i, 3] * A[3, j] + A[i, 4] * A[4, j] + A[i, 5] * A[5, j])
        Phi[i, i] += 1.0
    for i in range(3):
        for j in range(6):
            T[i, j] = 0.0 + Phi[i, i] * P[i, j] + Phi[i, 3] * P[3, j] + Phi[i, 4] * P[4, j] + Phi[i, 5] * P[5, j]
    for i in range(3, 6):
        for j in range(6):
            T[i, j] = 0.0 + Phi[i, 3] * P[3, j] + Phi[i, 4] * P[4, j] + Phi[i, 5] * P[5, j]
    for j in range(3):
        for i in range(j + 1):
            acc = 0.0 + T[i, j] * Phi[j, j] + T[i, 3] * Phi[j, 3] + T[i, 4] * Phi[j, 4] + T[i, 5] * Phi[j, 5]
            Pn[i, j] = acc
            Pn[j, i] = acc
    for j in range(3, 6):
        for i in range(j + 1):
            acc = 0.0 + T[i, 3] * Phi[j, 3] + T[i, 4] * Phi[j, 4] + T[i, 5] * Phi[j, 5]
            Pn[i, j] = acc
            Pn[j, i] = acc
    _add_pv_noise(Pn, h, qa)


@numba.njit(cache=True)
def _cov_step_axes_into(P: np.ndarray, x: np.ndarray, h: float, prm: np.ndarray, qa: float, Pn: np.ndarray,
                        M: np.ndarray) -> None:
    """:func:`_cov_step6_into` where there is neither lift nor quadratic drag (k_drag 0: the paper's world): the flight's
    Jacobian couples each axis's position and velocity only (its velocity block -k_lin I, the rest exact zeros), so
    Phi's (p, v) block is I on the positions, diagonal elsewhere; each sum keeps its nonzero terms in their order (a sum
    from 0.0 never turns -0.0, so the exact zeros left out change no float), in about a third of the loops' time.

    The Jacobian's entries it reads are made here as :func:`_jac_f_into` makes them (its position rows' 1 and the
    zeros, the velocity diagonal), and Phi's three per axis are kept in ``M[1]``'s first rows (a third of the time
    again: the whole Jacobian and the matrices' views cost more than the sums)."""
    kl, kd = prm[1], prm[2]
    vx, vy, vz = x[3], x[4], x[5]
    s = math.sqrt(vx * vx + vy * vy + vz * vz)
    hh = 0.5 * h * h
    for i in range(3):  # Phi[i, i], Phi[i, i + 3], Phi[i + 3, i + 3] into M[1, 0:3, i]
        v = x[3 + i]
        a = -kd * (v * v / s if s > 0.0 else 0.0)
        a += -kl - kd * s
        M[1, 0, i] = 0.0 * h + hh * (0.0 + 1.0 * 0.0) + 1.0
        M[1, 1, i] = 1.0 * h + hh * (0.0 + 1.0 * a)
        M[1, 2, i] = a * h + hh * (0.0 + a * a) + 1.0
    for j in range(6):  # T = Phi P into M[2]
        for i in range(3):
            M[2, i, j] = 0.0 + M[1, 0, i] * P[i, j] + M[1, 1, i] * P[i + 3, j]
            M[2, i + 3, j] = 0.0 + M[1, 2, i] * P[i + 3, j]
    for j in range(3):
        for i in range(j + 1):
            acc = 0.0 + M[2, i, j] * M[1, 0, j] + M[2, i, j + 3] * M[1, 1, j]
            Pn[i, j] = acc
            Pn[j, i] = acc
    for j in range(3, 6):
        for i in range(j + 1):
            acc = 0.0 + M[2, i, j] * M[1, 2, j - 3]
            Pn[i, j] = acc
            Pn[j, i] = acc
    _add_pv_noise(Pn, h, qa)


@numba.njit(cache=True)
def _add_pv_noise(Pn: np.ndarray, h: float, qa: float) -> None:  # pragma: no cover (compiled)
    """:func:`_add_noise`'s (p, v) terms, the white acceleration noise of ``h`` s (in place, the same operations)."""
    ah = abs(h)
    for i in range(3):
        Pn[i, i] += qa * ah * ah * ah / 3.0
        Pn[i, 3 + i] += qa * ah * ah / 2.0
        Pn[3 + i, i] += qa * ah * ah / 2.0
        Pn[3 + i, 3 + i] += qa * ah


@numba.njit(cache=True)
def _add_noise(Pn: np.ndarray, h: float, qa: float, qw: float) -> None:
    """The white acceleration (and spin) noise of ``h`` s added to ``Pn`` (in place; each entry its one term)."""
    _add_pv_noise(Pn, h, qa)
    ah = abs(h)
    for i in range(3):
        Pn[6 + i, 6 + i] += qw * ah


@numba.njit(cache=True)
def bounce(x: np.ndarray, prm: np.ndarray) -> np.ndarray:
    """The state just after a table bounce (TableBounce.apply on v and w; z set to r)."""
    e, mu, r, kappa, cap = prm[5], prm[6], prm[7], prm[8], prm[9]
    y = x.copy()
    vz = x[5]
    ux = x[3] - r * x[7]
    uy = x[4] + r * x[6]
    u = math.sqrt(ux * ux + uy * uy)
    slide = mu * (1.0 + e) * abs(vz)
    roll = u / kappa if cap > 0.5 else u
    mag = min(slide, roll)
    scale = mag / u if u > 0.0 else 0.0
    jx = -scale * ux
    jy = -scale * uy
    y[3] = x[3] + jx
    y[4] = x[4] + jy
    y[5] = -e * vz
    k = (kappa - 1.0) / r
    y[6] = x[6] + k * jy
    y[7] = x[7] - k * jx
    y[2] = r
    return y


@numba.njit(cache=True)
def _saltation(xm: np.ndarray, prm: np.ndarray) -> np.ndarray:
    """The bounce's saltation matrix at the pre-contact state ``xm`` (z = r): the map's Jacobian plus its timing term."""
    J = np.eye(N)
    for j in range(3, 9):
        hh = 1e-6 * max(1.0, abs(xm[j]))
        a = xm.copy()
        b = xm.copy()
        a[j] += hh
        b[j] -= hh
        ya = bounce(a, prm)
        yb = bounce(b, prm)
        for i in range(3, 9):
            J[i, j] = (ya[i] - yb[i]) / (2.0 * hh)
    fm = np.empty(N)
    fp = np.empty(N)
    _deriv(xm, prm, fm)
    _deriv(bounce(xm, prm), prm, fp)
    d = fp - J @ fm
    vz = xm[5] if xm[5] < -1e-6 else -1e-6
    for i in range(N):
        J[i, 2] -= d[i] / vz
    return J


@numba.njit(cache=True)
def _advance_into(x: np.ndarray, P: np.ndarray, dt: float, hmax: float, prm: np.ndarray, qa: float, qw: float,
                  bounced: bool, Qb: np.ndarray, xm_out: np.ndarray, spread: bool, w: np.ndarray,
                  M: np.ndarray, nc: int = N, nc_after: int = 0) -> tuple[bool, float]:
    """State ``x`` (9,) and covariance ``P`` (9, 9) moved ``dt`` s on in place, through the table bounce if the flight
    meets z = r on the way down. Returns (bounced, time of the bounce from the start or -1); ``xm_out`` receives the
    state just before the bounce when there is one. ``spread`` False: ``P`` is not carried (the state is the same
    floats: its path never reads the covariance). ``nc``: the covariance's block carried between bounces
    (:func:`_cov_step_into`), ``nc_after`` after a bounce met on the way (0: ``nc``; the filter's: all of it, the
    bounce fills the spin rows); the bounce's saltation maps all of ``P``. ``w`` (8, 9) and ``M`` (3, 9, 9): scratch."""
    r = prm[7]
    n = max(1, int(math.ceil(dt / hmax - 1e-9)))
    h = dt / n
    tb = -1.0
    x1, xt = w[5], w[6]
    rw = w[0:5]
    for i in range(n):
        _rk4_into(x, h, prm, x1, rw)
        if (not bounced) and x1[2] < r and x1[5] < 0.0:
            tau = h * (x[2] - r) / (x[2] - x1[2]) if x[2] > x1[2] else h
            tau = min(max(tau, 0.0), h)
            for _ in range(4):
                _rk4_into(x, tau, prm, xt, rw)
                vz = xt[5] if xt[5] < -1e-6 else -1e-6
                tau = min(max(tau - (xt[2] - r) / vz, 0.0), h)
            _rk4_into(x, tau, prm, xt, rw)
            if spread:
                _cov_step_into(P, x, tau, prm, qa, qw, P, M, nc)
            xt[2] = r
            for j in range(N):
                xm_out[j] = xt[j]
            if spread:
                S = _saltation(xt, prm)
                P[:, :] = S @ P @ S.T + Qb
            xp = bounce(xt, prm)
            bounced = True
            tb = i * h + tau
            if nc_after > 0:
                nc = nc_after
            if spread:
                _cov_step_into(P, xp, h - tau, prm, qa, qw, P, M, nc)
            _rk4_into(xp, h - tau, prm, x, rw)
        else:
            if spread:
                _cov_step_into(P, x, h, prm, qa, qw, P, M, nc)
            for j in range(N):
                x[j] = x1[j]
    return bounced, tb


@numba.njit(cache=True)
def _inv3(S: np.ndarray) -> np.ndarray:
    a, b, c = S[0, 0], S[0, 1], S[0, 2]
    d, e, f = S[1, 0], S[1, 1], S[1, 2]
    g, h, k = S[2, 0], S[2, 1], S[2, 2]
    A = e * k - f * h
    B = -(d * k - f * g)
    C = d * h - e * g
    det = a * A + b * B + c * C
    out = np.empty((3, 3))
    out[0, 0] = A / det
    out[1, 0] = B / det
    out[2, 0] = C / det
    out[0, 1] = -(b * k - c * h) / det
    out[1, 1] = (a * k - c * g) / det
    out[2, 1] = -(a * h - b * g) / det
    out[0, 2] = (b * f - c * e) / det
    out[1, 2] = -(a * f - c * d) / det
    out[2, 2] = (a * e - b * d) / det
    return out


@numba.njit(cache=True)
def _run_into(T: np.ndarray, Y: np.ndarray, start: int, stop: int, x: np.ndarray, P: np.ndarray, st: np.ndarray,
              xm: np.ndarray, prm: np.ndarray, cfg: np.ndarray, Qb: np.ndarray) -> None:
    """Filter samples ``start:stop`` (times ``T``, positions ``Y`` (M, 3)) from state ``x``, ``P`` at time ``st[0]``
    (both moved on in place).

    ``st`` (in/out): [time of the state, bounced (0/1), bounce time (or -1), rejected, consecutive rejections].
    ``xm`` (out): the state just before the bounce (at st[2]).
    ``cfg``: [measurement variance, gate (Mahalanobis, squared), gate floor (m), qa, qw, hmax, max consecutive
    rejections, covariance inflation on a lost track, ...] (:data:`CFG`).
    """
    R, gate2, floor, qa, qw, hmax = cfg[0], cfg[1], cfg[2], cfg[3], cfg[4], cfg[5]
    max_consec, inflate = int(cfg[6]), cfg[7]
    w = np.empty((8, N))
    M = np.empty((3, N, N))
    G = np.empty((N, 3))
    Q = np.empty((N, N))
    for k in range(start, stop):
        dt = T[k] - st[0]
        if dt > 0.0:
            # the block carried: (p, v) where there is no lift while the spin's rows are zero (before the bounce: the
            # same floats, :func:`_carried_block`), all of it from a bounce on
            nc = _carried_block(P, prm, False)
            _, tb = _advance_into(x, P, dt, hmax, prm, qa, qw, st[1] > 0.5, Qb, xm, True, w, M, nc, N)
            if tb >= 0.0:
                st[1] = 1.0
                st[2] = st[0] + tb
            st[0] = T[k]
        y0 = Y[k, 0] - x[0]
        y1 = Y[k, 1] - x[1]
        y2 = Y[k, 2] - x[2]
        S = P[0:3, 0:3].copy()
        for i in range(3):
            S[i, i] += R
        Si = _inv3(S)
        d2 = 0.0
        yv = (y0, y1, y2)
        for i in range(3):
            for j in range(3):
                d2 += yv[i] * Si[i, j] * yv[j]
        norm = math.sqrt(y0 * y0 + y1 * y1 + y2 * y2)
        if d2 > gate2 and norm > floor:
            st[3] += 1.0
            st[4] += 1.0
            if st[4] >= max_consec:  # the track is lost more likely than every sample is wrong: loosen it
                for i in range(6):
                    for j in range(6):
                        P[i, j] *= inflate
                st[4] = 0.0
            continue
        st[4] = 0.0
        _gain_into(P, Si, G)
        for i in range(N):
            x[i] += G[i, 0] * y0 + G[i, 1] * y1 + G[i, 2] * y2
        _update_into(P, G, Q)


@numba.njit(cache=True)
def _gain_into(P: np.ndarray, Si: np.ndarray, G: np.ndarray) -> None:
    """The Kalman gain ``P[:, 0:3] @ Si`` (9, 3) into ``G``: each entry's sum as OpenBLAS's kernel makes it (numba's ``@``
    goes to it: fused, in order from the first term), the same floats without its call (:func:`_update_reference`)."""
    for i in range(N):
        for j in range(3):
            G[i, j] = _fma(P[i, 2], Si[2, j], _fma(P[i, 1], Si[1, j], P[i, 0] * Si[0, j]))


@numba.njit(cache=True)
def _update_into(P: np.ndarray, G: np.ndarray, Q: np.ndarray) -> None:
    """``P`` (in place) after the update with gain ``G``: ``P - G @ P[0:3, :]``, then its symmetric part
    ``0.5 * (P + P.T)``; ``Q`` (9, 9): scratch. The same floats as the two products in numpy form
    (:func:`_update_reference`)."""
    for i in range(N):
        for j in range(N):
            Q[i, j] = P[i, j] - _fma(G[i, 2], P[2, j], _fma(G[i, 1], P[1, j], G[i, 0] * P[0, j]))
    for i in range(N):
        for j in range(i, N):
            v = 0.5 * (Q[i, j] + Q[j, i])
            P[i, j] = v
            P[j, i] = v


@numba.njit(cache=True)
def _project_into(G: np.ndarray, P: np.ndarray, C: np.ndarray, W: np.ndarray) -> None:
    """``G @ P @ G.T`` (G (3, 9), P (9, 9)) into ``C`` (3, 3); ``W`` (3, 9): scratch. Each sum fused in order from its
    first term as OpenBLAS's kernel makes it, zeros of G too: the same floats as numba's ``@`` without its two calls
    (0.4 µs warm, more cold in the loop; :func:`_project_reference`)."""
    for i in range(3):
        for j in range(N):
            acc = G[i, 0] * P[0, j]
            for k in range(1, N):
                acc = _fma(G[i, k], P[k, j], acc)
            W[i, j] = acc
    for i in range(3):
        for j in range(3):
            acc = W[i, 0] * G[j, 0]
            for k in range(1, N):
                acc = _fma(W[i, k], G[j, k], acc)
            C[i, j] = acc


@numba.njit(cache=True)
def _project_reference(G: np.ndarray, P: np.ndarray) -> np.ndarray:
    """``G @ P @ G.T`` by numba's matrix products (BLAS), :func:`_project_into`'s reference."""
    return G @ P @ G.T


@numba.njit(cache=True)
def _update_reference(P: np.ndarray, Si: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The gain and the updated covariance by numba's matrix products (BLAS), the reference of :func:`_gain_into` and
    :func:`_update_into` (``tests/estimation/test_ekf.py`` holds them equal bit for bit)."""
    G = P[:, 0:3].copy() @ Si
    Pn = P - G @ P[0:3, :].copy()
    return G, 0.5 * (Pn + Pn.T)


@numba.njit(cache=True)
def _carried_block(P: np.ndarray, prm: np.ndarray, bounced: bool) -> int:
    """The covariance block a prediction carries (:func:`_cov_step_into`'s ``nc``): 6 in a world without lift when the
    spin's rows and columns cannot change the (p, v) block on the way, i.e. after the bounce (no other is ahead) or when
    they are zero (the filter's in a world without lift, before the bounce: zero they stay zero), 3 for that block
    without quadratic drag either; else 9."""
    if prm[3] != 0.0:
        return N
    if not bounced:
        for i in range(N):
            for j in range(6, N):
                if P[i, j] != 0.0 or P[j, i] != 0.0:
                    return N
    return 3 if prm[2] == 0.0 else 6


@numba.njit(cache=True)
def predict(x: np.ndarray, P: np.ndarray, plane_x: float, bounced: bool, hmax: float, t_max: float,
            prm: np.ndarray, qa: float, qw: float, Qb: np.ndarray, spread: bool = True, carried: int = 0) -> np.ndarray:
    """Where, when and how fast the flight from (x, P) crosses x = plane_x (through the bounce if one is ahead).

    Returns [ok, y, z, t (from now), vx, vy, vz, then the covariance of (y, z, t) row by row (9), bounce time
    from now or -1, then the spin wx, wy, wz at the crossing]: 20 numbers. ``spread`` False: the covariance is not
    carried (NaN in the answer; ~85% of the call's time is its 9 x 9 products), the rest the same floats.

    Steps in place between two buffers (the step's start is kept for the crossing's Newton), without allocations.
    ``carried``: the covariance block carried between bounces, 0 for :func:`_carried_block`'s (9: all of it, for the
    test that holds the two the same floats).
    """
    out = np.zeros(20)
    out[16] = -1.0
    if x[3] >= 0.0 or x[0] <= plane_x:
        return out
    xm = np.empty(N)
    w = np.empty((8, N))
    M = np.empty((3, N, N))
    xa, xb = x.copy(), np.empty(N)  # the step's start and its end
    Pa = P.copy()
    nc = _carried_block(P, prm, bounced) if carried == 0 else carried
    Pb = np.empty((N, N)) if spread else Pa
    t = 0.0
    n = int(math.ceil(t_max / hmax))
    for _ in range(n):
        for i in range(N):
            xb[i] = xa[i]
        if spread:
            for i in range(N):
                for j in range(N):
                    Pb[i, j] = Pa[i, j]
        b1, tb = _advance_into(xb, Pb, hmax, hmax, prm, qa, qw, bounced, Qb, xm, spread, w, M, nc)
        if tb >= 0.0:
            out[16] = t + tb
        if xb[0] <= plane_x:
            # Newton for the crossing inside this step (from xa, without a bounce in it; a bounce inside the
            # same step as the crossing is not met: the bounce is ~0.2 s before the plane)
            tau = hmax * (xa[0] - plane_x) / (xa[0] - xb[0])
            xs = w[6]
            rw = w[0:5]
            for _ in range(4):
                _rk4_into(xa, tau, prm, xs, rw)
                vx = xs[3] if xs[3] < -1e-9 else -1e-9
                tau = tau - (xs[0] - plane_x) / vx
            _rk4_into(xa, tau, prm, xs, rw)
            if spread:
                Ps = Pa.copy()  # every entry finite: G's zero columns meet the block left as it was
                _cov_step_into(Ps, xa, tau, prm, qa, qw, Ps, M, nc)
                vx = xs[3]
                G = np.zeros((3, N))
                G[0, 1] = 1.0
                G[0, 0] = -xs[4] / vx
                G[1, 2] = 1.0
                G[1, 0] = -xs[5] / vx
                G[2, 0] = -1.0 / vx
                C = np.empty((3, 3))
                _project_into(G, Ps, C, np.empty((3, N)))
            else:
                C = np.full((3, 3), np.nan)
            out[0] = 1.0
            out[1] = xs[1]
            out[2] = xs[2]
            out[3] = t + tau
            out[4] = xs[3]
            out[5] = xs[4]
            out[6] = xs[5]
            for i in range(3):
                for j in range(3):
                    out[7 + 3 * i + j] = C[i, j]
            out[17] = xs[6]
            out[18] = xs[7]
            out[19] = xs[8]
            return out
        if xb[3] >= 0.0:
            return out
        xa, xb = xb, xa
        Pa, Pb = Pb, Pa
        bounced = b1
        t += hmax
    return out


@numba.njit(cache=True)
def _answer_into(buf: np.ndarray, x: np.ndarray, P: np.ndarray, plane_x: float, bounced: bool, hmax: float,
                 t_max: float, prm: np.ndarray, qa: float, qw: float, Qb: np.ndarray, spread: bool, window: np.ndarray,
                 xb: np.ndarray, dt_back: float, step_s: float, dt_half: float, flows: bool) -> None:
    """:func:`predict`, and when its crossing is inside ``window`` (y_lo, y_hi, z_lo, z_hi) and ``flows``, the first
    sample's position and velocity (``xb`` flown ``dt_back`` s, then ``dt_half`` s on, by :func:`flow` at ``step_s``):
    an estimate's numbers in ``buf[0:28]`` (zeros before; the estimate's vectors views of it).

    [p_s (3), p_k (3), delta (3, zeros), v0 (3), p0 (3), std of p_s (0, y, z), v_s (3), w_s (3), reached (0/1), t_s from
    now, std of t_s, inside the window (0/1)]; the std's zeros without ``spread``, v0 and p0 zeros without the flows."""
    out = predict(x, P, plane_x, bounced, hmax, t_max, prm, qa, qw, Qb, spread)
    if out[0] < 0.5:
        return
    y, z = out[1], out[2]
    buf[0] = plane_x
    buf[1] = y
    buf[2] = z
    buf[3] = plane_x
    buf[4] = y
    buf[5] = z
    for i in range(3):
        buf[18 + i] = out[4 + i]
        buf[21 + i] = out[17 + i]
    if spread:
        buf[16] = math.sqrt(max(out[7], 0.0))
        buf[17] = math.sqrt(max(out[11], 0.0))
        buf[26] = math.sqrt(max(out[15], 0.0))
    buf[24] = 1.0
    buf[25] = out[3]
    inside = window[0] <= y and y <= window[1] and window[2] <= z and z <= window[3]
    if inside:
        buf[27] = 1.0
        if flows:
            x0 = flow(xb, dt_back, step_s, prm)
            xv = flow(x0, dt_half, step_s, prm)
            for i in range(3):
                buf[9 + i] = xv[3 + i]
                buf[12 + i] = x0[i]


CFG = ("R", "gate2", "floor", "qa", "qw", "hmax", "max_consec", "inflate", "start_gate", "n_init", "plane_x",
       "predict_step", "horizon", "dt_half")
""":func:`estimate`'s ``cfg``, in order: :func:`_run_into`'s eight, then the robust start's gate (m) and samples, the
striking plane's x, the prediction's RK4 step and horizon, and half a camera frame (s)."""

NB = 33
"""An estimate's buffer: :func:`_answer_into`'s 28, then the time of the state, the first sample's and the latest
sample's times, the samples set aside, and why there is no crossing (0: there may be one, 1: moving away, 2: at or past
the plane)."""


@numba.njit(cache=True)
def estimate(T: np.ndarray, Y: np.ndarray, n: int, done: int, x: np.ndarray, P: np.ndarray, st: np.ndarray,
             xm: np.ndarray, kept: np.ndarray, kept_bits: np.ndarray, prm: np.ndarray, cfg: np.ndarray, Qb: np.ndarray,
             P0: np.ndarray, w_mean: np.ndarray, window: np.ndarray, spread: bool) -> np.ndarray:
    """The filter's estimate in one call: the robust start when none of the ``n`` samples is filtered yet (``done``
    0: :func:`start`), samples ``done:n`` filtered (:func:`_run_into`; ``x``, ``P``, ``st``, ``xm`` moved on in
    place), the crossing predicted (:func:`_answer_into`) -> the estimate's buffer (:data:`NB`).

    After the bounce the pre-bounce flows (v0, p0) do not change while the pre-bounce state and its time do not:
    ``kept`` [made (0/1), the first sample's time, the bounce's, v0 (3), p0 (3)] and ``kept_bits`` (the pre-bounce
    state's bits) hold the last ones flown, reused while they are the same (the same floats), made anew otherwise."""
    if done == 0:
        start(T, Y, int(cfg[9]), cfg[8], w_mean, P0, x, P, st, xm)
    _run_into(T, Y, done, n, x, P, st, xm, prm, cfg, Qb)
    buf = np.zeros(NB)
    buf[28] = st[0]
    buf[29] = T[0]
    buf[30] = T[n - 1]
    buf[31] = st[3]
    plane_x = cfg[10]
    if x[3] >= 0.0:
        buf[32] = 1.0
        return buf
    if x[0] <= plane_x:
        buf[32] = 2.0
        return buf
    bounced = st[1] > 0.5
    flows = False
    if bounced:
        bits = xm.view(np.int64)
        flows = not (kept[0] > 0.5 and kept[1] == T[0] and kept[2] == st[2])
        for i in range(N):
            flows = flows or bits[i] != kept_bits[i]
        _answer_into(buf, x, P, plane_x, True, cfg[11], cfg[12], prm, cfg[3], cfg[4], Qb, spread, window, xm,
                     T[0] - st[2], cfg[5], cfg[13], flows)
        if buf[24] > 0.5 and buf[27] > 0.5:
            if flows:
                kept[0] = 1.0
                kept[1] = T[0]
                kept[2] = st[2]
                for i in range(N):
                    kept_bits[i] = bits[i]
                for i in range(6):
                    kept[3 + i] = buf[9 + i]
            else:
                for i in range(6):
                    buf[9 + i] = kept[3 + i]
    else:
        _answer_into(buf, x, P, plane_x, False, cfg[11], cfg[12], prm, cfg[3], cfg[4], Qb, spread, window, x,
                     T[0] - st[0], cfg[5], cfg[13], False)
    return buf


@numba.njit(cache=True)
def _fit_rows(A: np.ndarray, B: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """The least-squares c (3, 3) of ``A[keep] c = B[keep]`` (A: m x 3 of full rank, m >= 3) by Householder QR.

    numpy's ``lstsq`` (LAPACK's gelsd, an SVD) gives the same c to rounding (~1e-13 relative on p and v), not the same
    bits; LAPACK's call (numpy's or numba's) cost ~30 µs of CPU in the control loop (its code cold after the physics
    steps), this under 1 µs."""
    m = 0
    for i in range(keep.shape[0]):
        m += keep[i]
    R = np.empty((m, 3))
    C = np.empty((m, 3))
    r = 0
    for i in range(keep.shape[0]):
        if keep[i]:
            for j in range(3):
                R[r, j] = A[i, j]
                C[r, j] = B[i, j]
            r += 1
    for k in range(3):  # the reflection of column k's rows k: onto alpha e_k, applied to the columns after it and C
        nrm = 0.0
        for i in range(k, m):
            nrm += R[i, k] * R[i, k]
        alpha = -math.sqrt(nrm) if R[k, k] >= 0.0 else math.sqrt(nrm)
        v0 = R[k, k] - alpha  # the reflection's vector: (v0, R[k + 1:, k])
        vv = v0 * v0
        for i in range(k + 1, m):
            vv += R[i, k] * R[i, k]
        if vv > 0.0:
            for j in range(k + 1, 6):
                M, jj = (R, j) if j < 3 else (C, j - 3)
                acc = v0 * M[k, jj]
                for i in range(k + 1, m):
                    acc += R[i, k] * M[i, jj]
                f = 2.0 * acc / vv
                M[k, jj] -= f * v0
                for i in range(k + 1, m):
                    M[i, jj] -= f * R[i, k]
            R[k, k] = alpha
    c = np.empty((3, 3))
    for j in range(3):  # R c = Q^T B, upper triangular
        for k in range(2, -1, -1):
            acc = C[k, j]
            for i in range(k + 1, 3):
                acc -= R[k, i] * c[i, j]
            c[k, j] = acc / R[k, k]
    return c


@numba.njit(cache=True)
def _misfit(A: np.ndarray, Y: np.ndarray, c: np.ndarray, i: int) -> float:
    """``np.linalg.norm(Y[i] - A[i] @ c)``: the product's sums as OpenBLAS's kernel makes them (fused, in order from the
    first term), the norm's in numpy's order."""
    acc = 0.0
    for j in range(3):
        d = Y[i, j] - _fma(A[i, 2], c[2, j], _fma(A[i, 1], c[1, j], A[i, 0] * c[0, j]))
        acc += d * d
    return math.sqrt(acc)


@numba.njit(cache=True)
def start_fit(T: np.ndarray, Y: np.ndarray, n: int, gate: float) -> tuple[np.ndarray, np.ndarray]:
    """The robust quadratic fit of the first ``n`` samples (times ``T``, positions ``Y``: at least ``n`` rows) ->
    (its coefficients c (3, 3): p(t) = c[0] + c[1] t + c[2] t^2 from ``T[0]``, the samples kept (n,)).

    The median of three of each inner sample (its middle value), the first fit on those (the inner samples only, when
    there are 5 or more), then the samples within ``gate`` of it refit, and at most twice the worst beyond the gate of
    the refit set aside, while more than 4 are kept: :func:`ttrobot.estimation.ekf._start_fit_reference` (numpy) in
    one call: the same samples kept, p and v within 1e-12 m and 1e-11 m/s (its fits by QR, :func:`_fit_rows`;
    ``tests/estimation/test_ekf.py``)."""
    A = np.empty((n, 3))
    Ym = np.empty((n, 3))
    for i in range(n):
        t = T[i] - T[0]
        A[i, 0] = 1.0
        A[i, 1] = t
        A[i, 2] = t * t
        for j in range(3):
            Ym[i, j] = Y[i, j]
    for i in range(1, n - 1):
        for j in range(3):
            a, b, c = Y[i - 1, j], Y[i, j], Y[i + 1, j]
            Ym[i, j] = max(min(a, b), min(max(a, b), c))
    keep = np.ones(n, np.bool_)
    if n >= 5:
        keep[0] = False
        keep[n - 1] = False
    c = _fit_rows(A, Ym, keep)
    m = 0
    for i in range(n):
        keep[i] = _misfit(A, Y, c, i) <= gate
        m += keep[i]
    if m >= 4:
        c = _fit_rows(A, Y, keep)
        for _ in range(2):
            worst, r_worst = 0, -1.0
            for i in range(n):
                r = _misfit(A, Y, c, i) if keep[i] else -1.0
                if r > r_worst or i == 0:
                    worst, r_worst = i, r
            if r_worst <= gate or m <= 4:
                break
            keep[worst] = False
            m -= 1
            c = _fit_rows(A, Y, keep)
    return c, keep


@numba.njit(cache=True)
def start(T: np.ndarray, Y: np.ndarray, n: int, gate: float, w_mean: np.ndarray, P0: np.ndarray, x: np.ndarray,
          P: np.ndarray, st: np.ndarray, xm: np.ndarray) -> None:
    """The filter's state at the first sample, in place: p and v of :func:`start_fit` of the first ``n`` samples, the
    spin ``w_mean``, the covariance ``P0``; ``st`` (:func:`run`'s) at ``T[0]``, ``xm`` zeros."""
    c = start_fit(T, Y, n, gate)[0]
    for j in range(3):
        x[j] = c[0, j]
        x[3 + j] = c[1, j]
        x[6 + j] = w_mean[j]
    for i in range(N):
        xm[i] = 0.0
        for j in range(N):
            P[i, j] = P0[i, j]
    st[0] = T[0]
    st[1] = 0.0
    st[2] = -1.0
    st[3] = 0.0
    st[4] = 0.0


@numba.njit(cache=True)
def continue_rows(rows: np.ndarray, n: int, k: int, edges: np.ndarray, T: np.ndarray,
                  Y: np.ndarray) -> int:  # pragma: no cover (compiled)
    """The camera's rows (t, x, y, z) ``rows[:n]`` when they continue the ``k`` kept so far (their first and latest row
    ``edges`` (2, 4), and the first new one later than the latest): the new ones, all finite and in time order, put
    into ``T`` and ``Y`` (room for ``n``) after the ``k``; returns how many (>= 0). -2: they do not continue them; -1:
    a new row is not finite or out of order (nothing put: the filter's Python path then takes the whole rows)."""
    for j in range(4):
        if rows[0, j] != edges[0, j] or rows[k - 1, j] != edges[1, j]:
            return -2
    if n > k and not rows[k, 0] > edges[1, 0]:
        return -2
    t_prev = -math.inf
    for i in range(k, n):
        for j in range(4):
            if not math.isfinite(rows[i, j]):
                return -1
        if not rows[i, 0] > t_prev:
            return -1
        t_prev = rows[i, 0]
    for i in range(k, n):
        T[i] = rows[i, 0]
        Y[i, 0] = rows[i, 1]
        Y[i, 1] = rows[i, 2]
        Y[i, 2] = rows[i, 3]
    return n - k
