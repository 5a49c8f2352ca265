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


def episode_streams(seed: int) -> tuple[np.random.Generator, np.random.Generator, np.random.Generator]:
    """Independent generators for the launch, the camera and the third draw (landing target or random strike) of one throw.

    Throw ``seed`` of a strike collection is the same throw as episode ``seed`` of an evaluation.
    """
    ss = np.random.SeedSequence(seed).spawn(3)
    return (np.random.default_rng(ss[0]), np.random.default_rng(ss[1]), np.random.default_rng(ss[2]))
