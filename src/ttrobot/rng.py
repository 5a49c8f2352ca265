"""The one place that turns seeds into random generators (every draw in ttrobot comes from these)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import overload

import numpy as np


def make_rng(seed: int) -> np.random.Generator:
    """Return a PCG64 generator for ``seed`` (a non-negative integer)."""
    if seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed}")
    return np.random.default_rng(np.random.SeedSequence(seed))


def throw_seed(seed: int, index: int) -> int:
    """The seed of throw ``index`` of run ``seed``: child ``index`` of ``SeedSequence(seed)``, made on demand.

    Equal to ``SeedSequence(seed).spawn(n)[index]``'s first word for any n > index, without making
    the other n - 1 children: a run of 10^9 throws costs no memory up front.
    """
    if index < 0:
        raise ValueError(f"throw index must be non-negative, got {index}")
    child = np.random.SeedSequence(seed, spawn_key=(index,))
    return int(child.generate_state(1, dtype=np.uint32)[0])


class ThrowSeeds(Sequence[int]):
    """The per-throw seeds of a run as a lazy sequence: ``ThrowSeeds(seed, n)[i] == throw_seed(seed, i)``.

    Throw ``i`` of a run always gets the same seed whatever the number of workers, which is what
    makes a parallel collection byte-identical to a serial one.
    """

    def __init__(self, seed: int, n: int) -> None:
        if n < 0:
            raise ValueError(f"number of throws must be non-negative, got {n}")
        self.seed, self.n = seed, n

    def __len__(self) -> int:
        return self.n

    @overload
    def __getitem__(self, i: int) -> int: ...
    @overload
    def __getitem__(self, i: slice) -> list[int]: ...

    def __getitem__(self, i: int | slice) -> int | list[int]:
        if isinstance(i, slice):
            return [throw_seed(self.seed, k) for k in range(*i.indices(self.n))]
        k = i + self.n if i < 0 else i
        if not 0 <= k < self.n:
            raise IndexError(f"throw {i} of {self.n}")
        return throw_seed(self.seed, k)


class IndexedSeeds(Sequence[tuple[int, int]]):
    """``(i, seed_i)`` for every throw of a run, lazily: what a batch of a collection or an experiment gets."""

    def __init__(self, seeds: ThrowSeeds) -> None:
        self._seeds = seeds

    def __len__(self) -> int:
        return len(self._seeds)

    @overload
    def __getitem__(self, i: int) -> tuple[int, int]: ...
    @overload
    def __getitem__(self, i: slice) -> list[tuple[int, int]]: ...

    def __getitem__(self, i: int | slice) -> tuple[int, int] | list[tuple[int, int]]:
        if isinstance(i, slice):
            return list(zip(range(*i.indices(len(self))), self._seeds[i]))
        k = i + len(self) if i < 0 else i
        return (k, self._seeds[k])


def throw_seeds(seed: int, n: int) -> ThrowSeeds:
    """Independent per-throw seeds derived from one run seed, made lazily (see :class:`ThrowSeeds`)."""
    return ThrowSeeds(seed, n)


def episode_streams(seed: int) -> tuple[np.random.Generator, np.random.Generator, np.random.Generator]:
    """Independent generators for the launch, the camera and the third draw (landing target or random strike) of one throw.

    Throw ``seed`` of a strike collection is the same throw as episode ``seed`` of an evaluation.
    """
    ss = np.random.SeedSequence(seed).spawn(3)
    return (np.random.default_rng(ss[0]), np.random.default_rng(ss[1]), np.random.default_rng(ss[2]))
