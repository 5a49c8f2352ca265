"""The aim search's cost of its actions and its Gauss-Newton steps, compiled with numba (our own: one pass instead of ~20
numpy calls per batch, and a 3x3-5x5 damped solve without numpy's per-call overhead).

The cost: the same formulas, in the same order, as :meth:`ttrobot.strike.aim.AimPlanner._cost_numpy` (the readable
reference; ``tests/strike/test_aim.py`` holds the two equal bit for bit): float64 element-wise arithmetic, sums in index
order (numpy's over these rows' few columns), NaN kept where numpy keeps it. The cost is a sum of squares, and
:func:`search_cost` can write its terms (the residuals) too, for :func:`damped_steps`.

Stage C's Gauss-Newton whole (:func:`held_newton`): the prior's kernel, the networks and the cost in one compiled
call. In play a decision's part costs several times its hot time, because the simulator's steps between two
decisions evict its code and data from the core's caches (README "Stage C by Gauss-Newton"); one compiled call
touches a fraction of the memory that ~40 numpy and Python calls do. Its networks (:func:`mlp_stack`) are float32
loops, not numpy's BLAS, and tanh a rational approximation (Eigen's): within ~1e-6 of :class:`StackedNets` (a test).
(Stage A's guided search as one such call was measured too: 25% slower hot, 10% faster after 100 physics steps; its
145 actions' prior, not the glue, is most of it, and it stays in numpy.)
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ttrobot.strike._prior_kernel import prior_batch


@numba.njit(cache=True)
def search_cost(pri: np.ndarray, outs: np.ndarray, net: np.ndarray, A: np.ndarray, t_x: float, t_y: float,
                center: np.ndarray, half: np.ndarray, z_net_min: float, net_cost: float, spread_cost: float,
                tie_cost: float, res: np.ndarray) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover (compiled)
    """The cost (n,) of actions ``A`` (n, 5) and their landing (n, 2): the prior ``pri`` (n, 3) plus the landing
    ensemble's mean residual (its members' ``outs`` (k, n, 2), float32: :meth:`ttrobot.strike.aim.Ensemble.spread`'s
    mean and variance, in float32 as there) and the net model's ``net`` (n, 1, float32). A cost that is not finite is
    inf (never the argmin).

    ``res`` (n, 3 + 2k + 5) or (0, .): with n rows, each row's cost as a sum of squares is written there (the landing's
    miss in x and y; the net's shortfall; each member's deviation from the ensemble's mean, x and y; the action's
    distance from the box's centre), each term scaled by the root of its weight; their squares sum to the cost up to
    rounding (the cost itself is the formula above, not their sum)."""
    n, k = A.shape[0], outs.shape[0]
    kf = np.float32(k)
    w_net, w_spread, w_tie = math.sqrt(net_cost), math.sqrt(spread_cost / k), math.sqrt(tie_cost)  # the terms' scales
    cost = np.empty(n)
    pred = np.empty((n, 2))
    for i in range(n):
        m0, m1 = outs[0, i, 0], outs[0, i, 1]
        for e in range(1, k):
            m0, m1 = m0 + outs[e, i, 0], m1 + outs[e, i, 1]
        m0, m1 = m0 / kf, m1 / kf
        var = np.float32(0.0)
        for e in range(k):
            d0, d1 = outs[e, i, 0] - m0, outs[e, i, 1] - m1
            s = d0 * d0 + d1 * d1
            var = s if e == 0 else var + s
        var = var / kf
        px = pri[i, 0] + np.float64(m0)
        py = pri[i, 1] + np.float64(m1)
        pz = pri[i, 2] + np.float64(net[i, 0])
        dx, dy = px - t_x, py - t_y
        low = z_net_min - pz
        if low < 0.0:  # np.maximum(., 0): NaN stays NaN
            low = 0.0
        reg = 0.0
        for j in range(A.shape[1]):
            u = (A[i, j] - center[j]) / half[j]
            reg += u * u
        c = (0.0 + dx * dx + dy * dy) + net_cost * low * low + spread_cost * np.float64(var) + tie_cost * reg
        cost[i] = c if math.isfinite(c) else math.inf
        pred[i, 0], pred[i, 1] = px, py
        if res.shape[0] == n:
            res[i, 0], res[i, 1], res[i, 2] = dx, dy, w_net * low
            for e in range(k):
                res[i, 3 + 2 * e] = w_spread * np.float64(outs[e, i, 0] - m0)
                res[i, 4 + 2 * e] = w_spread * np.float64(outs[e, i, 1] - m1)
            for j in range(A.shape[1]):
                res[i, 3 + 2 * k + j] = w_tie * ((A[i, j] - center[j]) / half[j])
    return cost, pred


@numba.njit(cache=True)
def damped_steps(r0: np.ndarray, R: np.ndarray, a: np.ndarray, dims: np.ndarray, h: np.ndarray, lams: np.ndarray,
                 lo: np.ndarray, hi: np.ndarray) -> np.ndarray:  # pragma: no cover (compiled)
    """Levenberg-Marquardt's candidates from action ``a`` (na,): one per damping ``lams`` (L,), in the box [lo, hi].

    ``r0`` (m,): the residuals at ``a`` (:func:`search_cost`'s ``res``); ``R`` (d, m): at ``a`` moved by ``h[j]`` along
    its free dimension ``dims[j]`` (a forward difference each: the Jacobian J, m x d). Each candidate is ``a`` plus the
    step s that solves (J'J + lam diag(J'J)) s = -J'r0 (Marquardt's scaling: each dimension damped by its own
    curvature), by Cholesky; clipped to the box. Returns (L, na); no rows when a residual is not finite (the caller
    keeps ``a``)."""
    d, m = R.shape[0], R.shape[1]
    J = np.empty((m, d))
    for j in range(d):
        for i in range(m):
            J[i, j] = (R[j, i] - r0[i]) / h[j]
    for i in range(m):
        if not math.isfinite(r0[i]):
            return np.empty((0, a.shape[0]))
        for j in range(d):
            if not math.isfinite(J[i, j]):
                return np.empty((0, a.shape[0]))
    H = np.zeros((d, d))  # J'J and J'r0 in loops (a few dozen products: less than a BLAS call's overhead)
    g = np.zeros(d)
    for i in range(m):
        for p in range(d):
            g[p] += J[i, p] * r0[i]
            for q in range(p + 1):
                H[p, q] += J[i, p] * J[i, q]
    for p in range(d):
        for q in range(p):
            H[q, p] = H[p, q]
    out = np.empty((lams.shape[0], a.shape[0]))
    L = np.empty((d, d))
    s = np.empty(d)
    for c in range(lams.shape[0]):
        for p in range(d):  # the damped normal matrix's Cholesky factor, L L' = H + lam diag(H) (+ a floor for a flat dim)
            for q in range(p + 1):
                v = H[p, q] + (lams[c] * H[p, p] + 1e-12 if p == q else 0.0)
                for r in range(q):
                    v -= L[p, r] * L[q, r]
                L[p, q] = math.sqrt(v) if p == q else v / L[q, q]
        for p in range(d):  # L y = -g, then L' s = y
            v = -g[p]
            for r in range(p):
                v -= L[p, r] * s[r]
            s[p] = v / L[p, p]
        for p in range(d - 1, -1, -1):
            v = s[p]
            for r in range(p + 1, d):
                v -= L[r, p] * s[r]
            s[p] = v / L[p, p]
        for j in range(a.shape[0]):
            out[c, j] = a[j]
        for j in range(d):
            k = dims[j]
            out[c, k] = min(max(a[k] + s[j], lo[k]), hi[k])
    return out


@numba.njit(cache=True)
def difference_rows(a: np.ndarray, dims: np.ndarray, h_box: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Newton's batch at action ``a`` (na,): ``a`` itself, then ``a`` moved along each free dimension ``dims[j]``
    by its step ``h_box[dims[j]]`` (negative where that would pass the box's top ``hi``: the difference inward).
    Returns the rows (1 + d, na) and the signed steps (d,): one call for what numpy did in ten."""
    d, na = dims.shape[0], a.shape[0]
    A = np.empty((d + 1, na))
    h = np.empty(d)
    for r in range(d + 1):
        for j in range(na):
            A[r, j] = a[j]
    for j in range(d):
        k = dims[j]
        s = h_box[k]
        if a[k] + s > hi[k]:
            s = -s
        h[j] = s
        A[1 + j, k] = a[k] + s
    return A, h


@numba.njit(cache=True, fastmath=True)
def _tanh(x: np.float32) -> np.float32:  # pragma: no cover (compiled)
    """tanh of a float32 by Eigen's rational approximation (within 3e-7 of tanh; ~3 ns against libm's ~18)."""
    x = min(max(x, np.float32(-7.90531110763549805)), np.float32(7.90531110763549805))
    x2 = x * x
    p = np.float32(-2.76076847742355e-16)
    p = p * x2 + np.float32(2.00018790482477e-13)
    p = p * x2 + np.float32(-8.60467152213735e-11)
    p = p * x2 + np.float32(5.12229709037114e-08)
    p = p * x2 + np.float32(1.48572235717979e-05)
    p = p * x2 + np.float32(6.37261928875436e-04)
    p = p * x2 + np.float32(4.89352455891786e-03)
    q = np.float32(1.19825839466702e-06)
    q = q * x2 + np.float32(1.18534705686654e-04)
    q = q * x2 + np.float32(2.26843463243900e-03)
    q = q * x2 + np.float32(4.89352518554385e-03)
    return p * x / q


@numba.njit(cache=True, fastmath=True)
def mlp_stack(X: np.ndarray, W1: np.ndarray, b1: np.ndarray, W2: np.ndarray, b2: np.ndarray, W3: np.ndarray,
              b3: np.ndarray, W3n: np.ndarray, b3n: np.ndarray, outs: np.ndarray, net: np.ndarray) -> None:  # pragma: no cover
    """:class:`ttrobot.strike.aim.StackedNets` in float32 loops: the K networks' two tanh layers (``W1`` (K, d, H), ``b1``
    (K, H), ``W2`` (K, H, H), ``b2`` (K, H)), the k = K - 1 landing members' outputs (``W3`` (k, H, 2), ``b3`` (k, 2))
    into ``outs`` (k, n, 2) and the net model's (``W3n`` (H, 1), ``b3n`` (1,)) into ``net`` (n, 1), for rows ``X`` (n, d)."""
    n, d = X.shape
    K, H = W1.shape[0], W1.shape[2]
    k = W3.shape[0]
    h1 = np.empty(H, np.float32)
    h2 = np.empty(H, np.float32)
    for i in range(n):
        for m in range(K):
            for j in range(H):
                h1[j] = b1[m, j]
            for a in range(d):
                x = X[i, a]
                for j in range(H):
                    h1[j] += x * W1[m, a, j]
            for j in range(H):
                h1[j] = _tanh(h1[j])
                h2[j] = b2[m, j]
            for a in range(H):
                x = h1[a]
                for j in range(H):
                    h2[j] += x * W2[m, a, j]
            for j in range(H):
                h2[j] = _tanh(h2[j])
            if m < k:
                for o in range(2):
                    acc = b3[m, o]
                    for a in range(H):
                        acc += h2[a] * W3[m, a, o]
                    outs[m, i, o] = acc
            else:
                acc = b3n[0]
                for a in range(H):
                    acc += h2[a] * W3n[a, 0]
                net[i, 0] = acc


@numba.njit(cache=True)
def _held_cost(A: np.ndarray, v: np.ndarray, p: np.ndarray, feats: np.ndarray, q_cr: np.ndarray, pa: tuple,
               nets: tuple, cost_args: tuple, res: np.ndarray) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover
    """The search's cost and landing of rows ``A`` that all hold the pose ``q_cr`` (1, 6) at one ball (``v``, ``p``
    (1, 3), its model features ``feats``): the prior's kernel (``pa``: its arguments after the poses), the networks
    (``nets``: :func:`mlp_stack`'s weights) and :func:`search_cost`."""
    pri = prior_batch(v, p, A, q_cr, True, pa[0], pa[1], pa[2], pa[3], pa[4], pa[5], pa[6], pa[7], pa[8], pa[9],
                      pa[10], pa[11], pa[12], pa[13], pa[14], pa[15], pa[16], pa[17], pa[18], pa[19], pa[20], pa[21],
                      pa[22], pa[23])
    n, nf, na = A.shape[0], feats.shape[0], A.shape[1]
    X = np.empty((n, nf + na + 3), np.float32)
    for i in range(n):
        for j in range(nf):
            X[i, j] = feats[j]
        for j in range(na):
            X[i, nf + j] = np.float32(A[i, j])
        for j in range(3):
            X[i, nf + na + j] = np.float32(pri[i, j])
    W1, b1, W2, b2, W3, b3, W3n, b3n = nets
    outs = np.empty((W3.shape[0], n, 2), np.float32)
    net = np.empty((n, 1), np.float32)
    mlp_stack(X, W1, b1, W2, b2, W3, b3, W3n, b3n, outs, net)
    tx, ty, center, half, z_net_min, net_cost, spread_cost, tie_cost = cost_args
    return search_cost(pri, outs, net, A, tx, ty, center, half, z_net_min, net_cost, spread_cost, tie_cost, res)


@numba.njit(cache=True)
def held_newton(a: np.ndarray, v: np.ndarray, p: np.ndarray, feats: np.ndarray, q_cr: np.ndarray, pa: tuple,
                nets: tuple, cost_args: tuple, dims: np.ndarray, h_box: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                lams: np.ndarray, steps: int, n_res: int) -> tuple[np.ndarray, np.ndarray, float]:  # pragma: no cover
    """:meth:`ttrobot.strike.aim.AimPlanner._newton` at a held pose ``q_cr`` in one call: ``steps`` iterations over
    ``dims`` from the action ``a`` (1, na) (each the batch of the action and its forward differences, then
    :func:`damped_steps`' candidates); the action, its landing and its cost (inf: it has none, nothing was tried).

    ``a`` (m, na) with m > 1: candidates that all hold the pose (a base pose's, where no stage A search chose it),
    scored first, the best of them refined: one function for both, for numba's compile time (~3 s each)."""
    no_res = np.empty((0, n_res))
    if a.shape[0] > 1:
        c, _ = _held_cost(a, v, p, feats, q_cr, pa, nets, cost_args, no_res)
        i = int(np.argmin(c))
        if not math.isfinite(c[i]):
            return a[i].copy(), np.full(2, np.nan), math.inf
        best = a[i].copy()
    else:
        best = a[0].copy()
    best_c = math.inf
    best_p = np.full(2, np.nan)
    for it in range(steps):
        A, h = difference_rows(best, dims, h_box, hi)
        R = np.empty((A.shape[0], n_res))
        c, pr = _held_cost(A, v, p, feats, q_cr, pa, nets, cost_args, R)
        if it == 0:
            best_c = c[0]
            best_p[0], best_p[1] = pr[0, 0], pr[0, 1]
            if not math.isfinite(best_c):
                break
        C = damped_steps(R[0], R[1:], best, dims, h, lams, lo, hi)
        if C.shape[0] == 0:
            break
        c, pr = _held_cost(C, v, p, feats, q_cr, pa, nets, cost_args, no_res)
        i = int(np.argmin(c))
        if not c[i] < best_c:
            break
        best = C[i].copy()
        best_c = c[i]
        best_p[0], best_p[1] = pr[i, 0], pr[i, 1]
    return best, best_p, best_c


