"""The spin EKF's compiled continuation (a camera's rows that continue those it kept) gives the general way's estimates."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ttrobot.config import Config
from ttrobot.estimation.ekf import SpinEKF
from ttrobot.sim.camera import Delivered, Sample


def _flight(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 240.0
    p = np.column_stack([2.7 - 5.8 * t, 0.7 + 0.3 * t, 0.5 + 1.0 * t - 4.9 * t * t]) + rng.normal(0, 1e-3, (n, 3))
    return np.column_stack([t, p])


def _answers(ekf: SpinEKF, views: list[object]) -> list[tuple[object, ...]]:
    out = []
    for v in views:
        e = ekf.estimate(v)  # type: ignore[arg-type]
        out.append((e.ok, getattr(e, "reason", None)) if not e.ok else
                   (tuple(e.p_s_m.tolist()), e.t_s, tuple(e.p_s_std_m.tolist()), tuple(e.v0_m_s.tolist())))
    return out


def _counted(f: Callable[[np.ndarray], int], calls: list[int]) -> Callable[[np.ndarray], int]:
    def g(r: np.ndarray) -> int:
        n = f(r)
        calls[0] += n >= 0
        return n

    return g


def test_the_compiled_continuation_gives_the_general_estimates(cfg: Config) -> None:
    rows = _flight(40, 3)
    bad = rows.copy()
    bad[25, 2] = np.nan  # a sample that is not a number, then one out of order
    bad[31, 0] = bad[30, 0] - 1e-4
    for R in (rows, bad):
        samples = [Sample(float(r[0]), r[1:].copy()) for r in R]
        buf = R.copy()
        views = [Delivered(samples, n, buf) for n in range(1, len(R) + 1)]
        lists = [samples[:n] for n in range(1, len(R) + 1)]
        a, b = SpinEKF(cfg), SpinEKF(cfg)
        calls = [0]
        a._continue_rows = _counted(a._continue_rows, calls)  # type: ignore[method-assign]
        fast = _answers(a, views)
        assert calls[0] > 20  # the views' rows were continued in the compiled call (the test could fail)
        assert fast == _answers(b, lists)
