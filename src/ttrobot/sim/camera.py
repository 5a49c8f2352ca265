"""The camera: ball positions at F_s with configurable noise, latency, dropped frames, outliers and clock jitter.

Its samples ``(t, p)`` are the only ball information any robot code may receive.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from typing import NamedTuple, overload

import numpy as np

from ttrobot.config import CameraConfig


class Sample(NamedTuple):
    """One camera sample: exposure time (s) and measured ball centre (m, world frame)."""

    t_s: float
    p_m: np.ndarray


class Delivered(Sequence[Sample]):
    """A read-only view of the first ``n`` samples a camera took (those delivered by some time).

    Made in O(1) every control step; it never copies the samples, and later samples the camera
    takes do not appear in it.
    """

    __slots__ = ("_samples_list", "_n", "_rows", "_lazy")

    def __init__(self, samples: list[Sample], n: int, rows: np.ndarray | None = None, lazy: bool = False) -> None:
        self._samples_list = samples
        self._n = n
        self._rows = rows
        self._lazy = lazy and rows is not None
        """``samples`` is a prefix of the samples the rows hold (the camera's own: they are made when first read, so a
        reader of :attr:`rows` never needs them)."""

    @property
    def _samples(self) -> list[Sample]:
        s = self._samples_list
        if self._lazy and len(s) < self._n:
            assert self._rows is not None
            _make_samples(s, self._rows, self._n)
        return s

    def __len__(self) -> int:
        return self._n

    @property
    def rows(self) -> np.ndarray | None:
        """The same samples as rows ``(t_s, x, y, z)`` (n, 4), a read-only view of the camera's own copy (for an
        estimator that reads arrays: no sample unpacked), or None when the view was made without one."""
        if self._rows is None:
            return None
        v = self._rows[: self._n]
        v.flags.writeable = False
        return v

    @overload
    def __getitem__(self, i: int) -> Sample: ...

    @overload
    def __getitem__(self, i: slice) -> list[Sample]: ...

    def __getitem__(self, i: int | slice) -> Sample | list[Sample]:
        if isinstance(i, slice):
            return self._samples[: self._n][i]
        if not -self._n <= i < self._n:
            raise IndexError(f"sample {i} of {self._n} delivered")
        return self._samples[i % self._n]

    def __iter__(self) -> Iterator[Sample]:
        return iter(self._samples[: self._n])

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Sequence) and list(self) == list(other)

    def __repr__(self) -> str:
        return f"Delivered({list(self)!r})"


def _make_samples(samples: list[Sample], rows: np.ndarray, n: int) -> None:
    """``samples`` made up to ``n`` from ``rows`` (t, x, y, z): each the stamp and a new array of the centre."""
    for i in range(len(samples), n):
        r = rows[i].tolist()
        samples.append(Sample(r[0], np.array(r[1:])))


class Camera:
    """Samples the ball at ``rate_hz`` from the launch on; samples are delivered ``latency_s`` late.

    The exposure times are the physics steps at or just after each frame time ``t0 + k / rate``;
    a sample's time stamp is the true exposure time.
    """

    def __init__(self, cfg: CameraConfig, rng: np.random.Generator) -> None:
        self.cfg = cfg
        self._rng = rng
        self._period = 1.0 / cfg.rate_hz
        self._clean = not (cfg.drop_probability > 0.0 or cfg.noise_std_m > 0.0 or cfg.outlier_probability > 0.0
                           or cfg.clock_jitter_s > 0.0)
        """No drops, noise, outliers nor jitter (the paper's camera): a frame is the true position at its step."""
        self._latency = cfg.latency_s
        self._t0 = 0.0
        self._next_k = 0
        self.next_frame_s = 0.0
        """When the next frame falls due (``t0 + k / rate``): :meth:`observe` at an earlier time takes none, so a
        caller may skip the call (the physics steps between frames)."""
        self._stamps: list[float] = []
        """The samples' time stamps, one per sample taken (what the deliveries are counted by)."""
        self._rows = np.empty((64, 4))
        """The samples taken as rows ``(t, x, y, z)`` (the first ``len(_stamps)``; a new array when it grows, so a view
        given out keeps its rows)."""
        self._taken: list[Sample] = []
        """The samples as :class:`Sample`, made from the rows when first read: a prefix of them."""
        self._n_delivered = 0
        self._t_asked = -np.inf
        self._view = Delivered(self._taken, 0, self._rows, lazy=True)
        """The last view :meth:`delivered` gave (the same samples: given again while no new one is delivered)."""

    def start(self, t0: float) -> None:
        """Start the frame clock at ``t0`` (the launch)."""
        self._t0 = t0
        self._next_k = 0
        self.next_frame_s = self._t0 + self._next_k * self._period
        self._stamps = []
        self._taken = []
        self._rows = np.empty((64, 4))  # (a new one: views of the last throw keep theirs)
        self._n_delivered = 0
        self._t_asked = -np.inf
        self._view = Delivered(self._taken, 0, self._rows, lazy=True)

    def observe(self, t: float, p_true: np.ndarray | tuple[float, float, float], step_dt: float) -> None:
        """Offer the world's state at time ``t``; the camera takes a frame when one is due."""
        if t + 1e-9 * step_dt < self.next_frame_s:
            return
        # a frame falls due at most once per step: the camera is slower than the physics
        self._next_k += 1
        self.next_frame_s = self._t0 + self._next_k * self._period
        if not self._clean:
            self._take_imperfect(t, p_true)
            return
        self._take(float(t), np.array(p_true, dtype=float))  # (the paper's camera: no draw)

    def _take(self, stamp: float, p: np.ndarray) -> None:
        """Keep the sample ``(stamp, p)`` as its row (its :class:`Sample` made when first read)."""
        n = len(self._stamps)
        self._stamps.append(stamp)
        rows = self._rows
        if n == len(rows):
            grown = np.empty((2 * n, 4))
            grown[:n] = rows
            rows = self._rows = grown
        rows[n, 0] = stamp
        rows[n, 1:] = p

    def _take_imperfect(self, t: float, p_true: np.ndarray | tuple[float, float, float]) -> None:
        """A frame due at ``t`` with the config's drops, noise, outliers and clock jitter."""
        if self.cfg.drop_probability > 0.0 and self._rng.random() < self.cfg.drop_probability:
            return
        p = np.array(p_true, dtype=float)
        if self.cfg.noise_std_m > 0.0:
            p = p + self._rng.normal(0.0, self.cfg.noise_std_m, size=3)
        # each draw only when its effect is on, so the paper's world keeps its random streams
        if self.cfg.outlier_probability > 0.0 and self._rng.random() < self.cfg.outlier_probability:
            u = self._rng.normal(size=3)
            lo, hi = self.cfg.outlier_distance_m
            p = np.asarray(p_true, float) + u / np.linalg.norm(u) * self._rng.uniform(lo, hi)
        stamp = float(t)
        if self.cfg.clock_jitter_s > 0.0:
            stamp += float(self._rng.normal(0.0, self.cfg.clock_jitter_s))
        self._take(stamp, p)

    def delivered(self, t_now: float) -> Delivered:
        """Samples whose delivery time (exposure + latency) has come by ``t_now``, oldest first.

        Samples are taken in time order and share one latency, so the delivered ones are a prefix
        of those taken: the count only moves forward as the clock does (O(1) per control step).
        """
        lat = self._latency
        stamps = self._stamps
        if t_now < self._t_asked:  # asked about an earlier time: count again from the start
            self._n_delivered = 0
        self._t_asked = t_now
        n = self._n_delivered
        while n < len(stamps) and stamps[n] + lat <= t_now + 1e-12:
            n += 1
        self._n_delivered = n
        view = self._view
        if view._n != n or view._samples_list is not self._taken or view._rows is not self._rows:
            view = self._view = Delivered(self._taken, n, self._rows, lazy=True)
        return view

    def has_new(self, t_now: float) -> bool:
        """Whether :meth:`delivered` at ``t_now`` (not earlier than the last time asked) would give a sample it has not
        given yet: the first undelivered one's delivery time has come. O(1), no view made (the episode loop's test at
        a quiet tick, :func:`ttrobot.episode.play`)."""
        return self._next_delivery_s() <= t_now + 1e-12

    def _next_delivery_s(self) -> float:
        """When the first sample not yet delivered (when last asked) is delivered; inf: none is taken."""
        n = self._n_delivered
        stamps = self._stamps
        return stamps[n] + self._latency if n < len(stamps) else math.inf

    def frames(self) -> tuple[float, int, np.ndarray, int, float, float, float, float, bool]:
        """What a compiled loop needs to take frames as :meth:`observe` takes them (the paper's camera only: ``clean``):
        the next frame's time and count, the rows buffer and the samples in it, the next delivery time (inf: every
        sample taken was delivered when last asked), the frame clock's start and period, the latency, ``clean``."""
        return (self.next_frame_s, self._next_k, self._rows, len(self._stamps), self._next_delivery_s(), self._t0,
                self._period, self._latency, self._clean)

    def frames_taken(self, next_k: int, n_taken: int) -> None:
        """A compiled loop took the frames up to ``next_k`` and wrote their samples into the rows buffer up to
        ``n_taken``: kept as :meth:`observe` keeps them (their stamps; the rows are there)."""
        stamps = self._stamps
        stamps.extend(self._rows[len(stamps):n_taken, 0].tolist())
        self._next_k = next_k
        self.next_frame_s = self._t0 + self._next_k * self._period

    @property
    def all_samples(self) -> list[Sample]:
        _make_samples(self._taken, self._rows, len(self._stamps))
        return list(self._taken)
