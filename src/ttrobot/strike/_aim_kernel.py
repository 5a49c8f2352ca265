"""The aim search's cost of its actions compiled with numba (our own): one pass instead of ~20 numpy calls per batch.

The same formulas, in the same order, as :meth:`ttrobot.strike.aim.AimPlanner._cost_numpy` (the readable reference;
``tests/strike/test_aim.py`` holds the two equal bit for bit): float64 element-wise arithmetic, sums in index order
(numpy's over these rows' few columns), NaN kept where numpy keeps it.
"""

from __future__ import annotations

import math

import numba
import numpy as np


@numba.njit(cache=True)
def search_cost(pri: np.ndarray, outs: np.ndarray, net: np.ndarray, A: np.ndarray, t_x: float, t_y: float,
                center: np.ndarray, half: np.ndarray, z_net_min: float, net_cost: float, spread_cost: float,
                tie_cost: float) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover (compiled)
    """The cost (n,) of actions ``A`` (n, 5) and their landing (n, 2): the prior ``pri`` (n, 3) plus the landing
    ensemble's mean residual (its members' ``outs`` (k, n, 2), float32: :meth:`ttrobot.strike.aim.Ensemble.spread`'s
    mean and variance, in float32 as there) and the net model's ``net`` (n, 1, float32). A cost that is not finite is
    inf (never the argmin)."""
    n, k = A.shape[0], outs.shape[0]
    kf = np.float32(k)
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
    return cost, pred
