"""The aim planner's search, its small steps compiled with numba (the matmuls and ``tanh`` stay numpy's).

In play every numpy call of the search pays its own cold-cache cost (10-25 us each between two decisions, against
1-3 us in a hot loop), so the dozen small ones around the MLP's three matmuls (the context column, the perturbed
actions and their clip, the ensemble's sum, the cost's terms) are one kernel call each here. Same formulas and the same
order of operations as :meth:`ttrobot.strike.aim.AimPlanner._fast_cost`'s numpy form, which ``tests/strike/test_aim.py``
compares them with.
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True)
def context_column(W1c: np.ndarray, ctx: np.ndarray, b1: np.ndarray) -> np.ndarray:  # pragma: no cover (compiled)
    """The first layers' context part plus their biases (4, H, 1), float32: ``W1c @ ctx + b1``."""
    n_m, h, k = W1c.shape
    out = np.empty((n_m, h, 1), dtype=np.float32)
    for m in range(n_m):
        for i in range(h):
            s = 0.0
            for j in range(k):
                s += W1c[m, i, j] * ctx[j]
            out[m, i, 0] = s + b1[m, i, 0]
    return out


@numba.njit(cache=True)
def perturbed(best: np.ndarray, step: np.ndarray, free: np.ndarray, lo: np.ndarray,
              hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover (compiled)
    """``clip(best + step * free, lo, hi)`` (N, d) float64, and the same transposed (d, N) in float32 for the matmul."""
    n, d = step.shape
    A = np.empty((n, d))
    At = np.empty((d, n), dtype=np.float32)
    for r in range(n):
        for j in range(d):
            v = best[j] + step[r, j] * free[j]
            v = min(max(v, lo[j]), hi[j])
            A[r, j] = v
            At[j, r] = v
    return A, At


@numba.njit(cache=True)
def search_cost(o: np.ndarray, b3: np.ndarray, target: np.ndarray, z_min: float, net_cost: float, tie_cost: float,
                reg: np.ndarray, A: np.ndarray, center: np.ndarray, half: np.ndarray) -> np.ndarray:  # pragma: no cover
    """Each action's cost (N,) from the last layers' outputs ``o`` (4, 3, N) float32 (summed over the models in
    float64, plus ``b3``): squared landing error, the net clearance's shortfall, and the tie-break on the distance from
    the action box's centre (``reg`` when given, of length N, else computed from ``A``)."""
    n_m, _, n = o.shape
    out = np.empty(n)
    have_reg = len(reg) == n
    for r in range(n):
        x = 0.0
        y = 0.0
        z = 0.0
        for m in range(n_m):
            x += o[m, 0, r]
            y += o[m, 1, r]
            z += o[m, 2, r]
        x += b3[0, 0]
        y += b3[1, 0]
        z += b3[2, 0]
        dx = x - target[0]
        dy = y - target[1]
        low = max(z_min - z, 0.0)
        if have_reg:
            g = reg[r]
        else:
            g = 0.0
            for j in range(A.shape[1]):
                u = (A[r, j] - center[j]) / half[j]
                g += u * u
        out[r] = dx * dx + dy * dy + net_cost * low * low + tie_cost * g
    return out
