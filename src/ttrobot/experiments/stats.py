"""Wraps scipy: the sampling error of a rate, so that a figure measured on fewer samples says how sure it is."""

from __future__ import annotations


def binomial_ci(k: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """The exact (Clopper-Pearson) ``level`` interval of a rate of ``k`` successes in ``n`` trials
    (``scipy.stats.binomtest``'s ``proportion_ci(method="exact")``).

    Exact rather than normal: the rates here sit at or near 0 and 1, where the normal interval leaves [0, 1].
    """
    from scipy.stats import binomtest  # noqa: PLC0415

    if n <= 0 or not 0 <= k <= n:
        raise ValueError(f"a rate needs 0 <= k <= n and n > 0, got k={k}, n={n}")
    ci = binomtest(k, n).proportion_ci(confidence_level=level, method="exact")
    return float(ci.low), float(ci.high)


def ci_text(k: int, n: int) -> str:
    """``k/n``'s 95% interval as ``[a%, b%]``."""
    lo, hi = binomial_ci(k, n)
    return f"[{100 * lo:.1f}%, {100 * hi:.1f}%]"
