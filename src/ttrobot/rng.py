"""The one place that turns seeds into random generators (every draw in ttrobot comes from these)."""

from __future__ import annotations

import numpy as np


def make_rng(seed: int) -> np.random.Generator:
    """Return a PCG64 generator for ``seed`` (a non-negative integer)."""
    if seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed}")
    return np.random.default_rng(np.random.SeedSequence(seed))


def throw_seeds(seed: int, n: int) -> list[int]:
    """Independent per-throw seeds derived from one run seed.

    Throw ``i`` of a run always gets the same seed whatever the number of workers, which is what
    makes a parallel collection byte-identical to a serial one.
    """
    children = np.random.SeedSequence(seed).spawn(n)
    return [int(c.generate_state(1, dtype=np.uint32)[0]) for c in children]
