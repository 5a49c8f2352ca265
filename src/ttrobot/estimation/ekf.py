"""The spin EKF: the tracking estimator as a per-sample extended Kalman filter with spin in the state, compiled.

After MPI Tübingen's ``ball_prediction`` (a 9-state EKF with spin, started after ~10 samples) and
Achterhold et al. 2023 (a gray-box EKF): state (p, v, ω) in the world frame, propagated by the force
law of :class:`ttrobot.physics.forces.BallAero` (RK4) and through the table bounce of
:class:`ttrobot.physics.bounce.TableBounce` (with its saltation matrix: the bounce's time moves with
the state), updated by every camera sample. We wrote our own rather than use filterpy because the
filter must go through the bounce (an event inside a propagation step) and must cost microseconds
per sample in the control loop: the loops are in :mod:`ttrobot.estimation._ekf_kernel` (numba).

* **Start**: a robust quadratic fit of the first ``n_init`` samples (median-filtered, then gated)
  gives p and v at the first sample; ω starts at the launcher's range mean with its spread as
  prior (the robot knows its launcher's settings, never a throw's spin). Where the air has no lift
  (the paper's world) the spin has no effect on the flight and is held at zero (no variance).
* **Outliers**: a sample whose innovation is beyond ``gate_sigmas`` (Mahalanobis) and
  ``gate_floor_m`` is set aside; after ``max_consecutive`` set aside in a row the track's position
  and velocity variance are inflated (a lost track, not a run of wrong detections).
  **Drops** are simply a longer propagation.
* **Incremental**: the filter keeps its state between calls; called with the samples of the same
  throw plus new ones, it filters only the new ones (the same arithmetic as from scratch, so the
  answer is a pure function of the samples). The calls with too few samples keep their rows, so a
  throw's first estimate reads only its new one. Another throw's samples start it again.
* **One call**: start, filter and prediction are one kernel call (:func:`_ekf_kernel.estimate`): a
  throw's first estimate, which half the decisions are made on, cost ~0.65 ms of CPU in play as numpy
  calls (median of three, 2-4 ``lstsq``, checks) around three kernels, ~0.13 ms as one.
* **Answer**: the same :class:`~ttrobot.estimation.estimator.Estimate` as the other estimators, with
  p_s, t_s, the incoming velocity v_s and the spin w_s at the plane (through the bounce model) and the
  standard deviations of p_s and t_s from the covariance carried to the crossing.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any

import numpy as np

from ttrobot.config import Config
from ttrobot.estimation import _ekf_kernel as K
from ttrobot.estimation.estimator import Estimate, NoStrike, _unpack
from ttrobot.physics.bounce import TableBounce
from ttrobot.physics.forces import BallAero


def _finite_increasing(rows: list[tuple[float, ...]]) -> bool:
    """Every number of ``rows`` finite and their times (first) strictly increasing (a few rows: plain floats)."""
    t_prev = -math.inf
    for r in rows:
        if not all(map(math.isfinite, r)) or not r[0] > t_prev:
            return False
        t_prev = r[0]
    return True


class _FlownLater(Estimate):
    """An estimate before the bounce whose ``v0_m_s`` and ``p0_m`` are flown when first read: the filtered state carried
    back to the first sample and half a frame on (:func:`_ekf_kernel.flow`, ~150 RK4 steps: 10-30 µs), which the
    agent's corrections read only for the estimate the strike is aimed from. The same floats as flown at once (the same
    kernel on a copy of the same state); any read of the two (a field, ``==``, ``dataclasses.replace``, a pickle) flies
    them first."""

    def __init__(self, _flow_args: tuple[Any, ...] | None = None, **fields: Any) -> None:
        super().__init__(**fields)
        if _flow_args is not None:  # (else: made by ``dataclasses.replace``, every field given)
            object.__delattr__(self, "v0_m_s")
            object.__delattr__(self, "p0_m")
            object.__setattr__(self, "_flow_args", _flow_args)

    def __getattr__(self, name: str) -> Any:  # only for an attribute not set: the two before their first read
        args = self.__dict__.get("_flow_args")
        if name not in ("v0_m_s", "p0_m") or args is None:
            raise AttributeError(name)
        xb, dt_back, step_s, dt_half, prm = args
        x0 = K.flow(xb, dt_back, step_s, prm)
        xv = K.flow(x0, dt_half, step_s, prm)
        buf = np.concatenate([xv[3:6], x0[0:3]])
        buf.flags.writeable = False
        object.__setattr__(self, "v0_m_s", buf[0:3])
        object.__setattr__(self, "p0_m", buf[3:6])
        object.__delattr__(self, "_flow_args")
        return object.__getattribute__(self, name)

    def __reduce__(self) -> tuple[Any, tuple[Any, ...]]:
        return _estimate, (tuple((f.name, getattr(self, f.name)) for f in dataclasses.fields(Estimate)),)


_PUT = tuple(getattr(Estimate, f.name).__set__ for f in dataclasses.fields(Estimate))
"""Each field's slot setter, in the fields' order (:func:`_made`)."""


def _made(cls: type[Estimate], values: tuple[Any, ...], flow_args: tuple[Any, ...] | None = None) -> Estimate:
    """``cls(*values)`` (every field of :class:`Estimate`, in order), set slot by slot: the frozen dataclass's
    ``__init__`` (an ``object.__setattr__`` a field) and the dict of fields by name cost ~7 µs of an estimate's ~25
    (warm; ~3 times that in play), this ~2 (``tests/estimation/test_ekf.py`` holds the two the same). With
    ``flow_args``, a :class:`_FlownLater` whose ``v0_m_s`` and ``p0_m`` are flown when read."""
    est = object.__new__(cls)
    for put, v in zip(_PUT, values):
        put(est, v)
    if flow_args is not None:
        object.__delattr__(est, "v0_m_s")
        object.__delattr__(est, "p0_m")
        object.__setattr__(est, "_flow_args", flow_args)
    return est


def _estimate(items: tuple[tuple[str, Any], ...]) -> Estimate:
    """A plain :class:`Estimate` of ``items`` (an unpickled :class:`_FlownLater`)."""
    return Estimate(**dict(items))


def _start_fit_reference(T: np.ndarray, Y: np.ndarray, n: int, gate: float) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_ekf_kernel.start_fit` in numpy, its reference (the same floats): the robust quadratic fit of the first
    ``n`` samples -> (c (3, 3), the samples kept)."""
    Tn, Yn = T[:n] - T[0], Y[:n]
    Ym = Yn.copy()
    Ym[1:-1] = np.median(np.stack([Yn[:-2], Yn[1:-1], Yn[2:]]), axis=0)
    A = np.column_stack([np.ones_like(Tn), Tn, Tn * Tn])
    # the first guess from the filtered inner samples only: an end sample has no median of three, and a wrong first
    # detection left in pulled the fit by centimetres (measured in lab.toml: v_x +11 m/s, 14 good samples set aside
    # before the track was given up and found again, 0.35 s before the plane)
    inner = slice(1, n - 1) if n >= 5 else slice(0, n)
    c = np.linalg.lstsq(A[inner], Ym[inner], rcond=None)[0]
    keep = np.linalg.norm(Yn - A @ c, axis=1) <= gate
    if keep.sum() >= 4:
        c = np.linalg.lstsq(A[keep], Yn[keep], rcond=None)[0]
        for _ in range(2):  # then the worst sample beyond the gate of the refit, while one is
            res = np.where(keep, np.linalg.norm(Yn - A @ c, axis=1), -1.0)
            worst = int(np.argmax(res))
            if res[worst] <= gate or keep.sum() <= 4:
                break
            keep[worst] = False
            c = np.linalg.lstsq(A[keep], Yn[keep], rcond=None)[0]
    return c, keep


@dataclass(frozen=True)
class EKFSettings:
    """The filter's own constants (what a real tracker would be configured with)."""

    min_samples: int = 8
    """Samples of the robust start (fewer: ``too_few_samples``)."""
    noise_floor_m: float = 0.0003
    """Smallest per-axis noise σ assumed (the model's own error with a noise-free camera)."""
    gate_sigmas: float = 6.0
    gate_floor_m: float = 0.004
    """Innovations under this are never set aside (a noise-free camera's bounce misfit)."""
    max_consecutive: int = 6
    lost_inflation: float = 100.0
    accel_noise_m2_s3: float = 0.02 ** 2
    """White acceleration noise's density (m²/s³): the model's error between the physics steps."""
    spin_noise_rad2_s3: float = 1.0
    spin_floor_rad_s: float = 2.0
    """Spin prior's smallest σ per axis where there is lift (a launcher range of zero width)."""
    init_position_std_m: float = 0.003
    init_velocity_std_m_s: float = 0.3
    bounce_position_std_m: float = 0.003
    """The simulated contact falls on a physics step (1/960 s)."""
    bounce_velocity_std_m_s: float = 0.015
    """Outgoing velocity of the bounce model, per axis (measured: the simulator's impact is 0.019 m/s high in v_z)."""
    bounce_spin_std_rad_s: float = 10.0
    step_s: float = 1.0 / 480.0
    """RK4 step between samples."""
    predict_step_s: float = 1.0 / 120.0
    """RK4 step of the prediction to the plane (RK4 at 8 ms is within 1 µm of 2 ms on these flights; the bounce is met inside a step)."""
    horizon_s: float = 2.0

    def __post_init__(self) -> None:
        if self.min_samples < 3:
            raise ValueError(f"min_samples = {self.min_samples}: the robust start fits a quadratic to at least 3 samples")


class SpinEKF:
    """Every sample so far, filtered -> p_s, t_s, the incoming velocity and their standard deviations.

    Args:
        cfg: the config (air, ball, table, camera noise, launcher spin ranges, strike window, gravity).
        settings: the filter's constants.
    """

    tracks = True
    """The agent reads this: decide from the estimate's uncertainty and keep correcting."""
    spread_optional = True
    """:meth:`estimate` takes ``spread=False`` (the agent's corrections, which read no standard deviation)."""

    def __init__(self, cfg: Config, settings: EKFSettings | None = None, card: dict[str, Any] | None = None) -> None:
        self.cfg = cfg
        self.card = card or {}
        self.s = s = settings or EKFSettings()
        aero, tb = BallAero.from_config(cfg), TableBounce.from_config(cfg)
        self.prm = np.array([aero.g_m_s2, aero.k_lin_1_s, aero.k_drag_1_m, aero.k_lift, aero.k_spin_1_s,
                             tb.restitution, tb.friction, tb.radius_m, tb.kappa, 1.0 if tb.rolling_cap else 0.0])
        self.spin = aero.k_lift != 0.0
        self.sigma = max(float(cfg.camera.noise_std_m), s.noise_floor_m)
        self.frame_s = 1.0 / float(cfg.camera.rate_hz)
        self.qw = s.spin_noise_rad2_s3 if self.spin else 0.0
        self._gate = s.gate_sigmas * self.sigma + s.gate_floor_m
        """The robust start's gate (m): a sample farther from the fit is set aside."""
        sw = cfg.strike_window
        self._a = float(sw.plane_x_m)
        self.kcfg = np.array([self.sigma ** 2, s.gate_sigmas ** 2, s.gate_floor_m, s.accel_noise_m2_s3, self.qw,
                              s.step_s, float(s.max_consecutive), s.lost_inflation, self._gate, float(s.min_samples),
                              self._a, s.predict_step_s, s.horizon_s, 0.5 * self.frame_s])
        """:func:`_ekf_kernel.estimate`'s constants (:data:`_ekf_kernel.CFG`)."""
        qb = np.r_[np.full(3, s.bounce_position_std_m ** 2), np.full(3, s.bounce_velocity_std_m_s ** 2),
                   np.full(3, s.bounce_spin_std_rad_s ** 2 if self.spin else 0.0)]
        self.Qb = np.diag(qb)
        la = cfg.launcher
        lo = np.array([la.spin_x_rad_s[0], la.spin_y_rad_s[0], la.spin_z_rad_s[0]], float)
        hi = np.array([la.spin_x_rad_s[1], la.spin_y_rad_s[1], la.spin_z_rad_s[1]], float)
        self.w_mean = 0.5 * (lo + hi) if self.spin else np.zeros(3)
        self.w_std = np.maximum((hi - lo) / np.sqrt(12.0), s.spin_floor_rad_s) if self.spin else np.zeros(3)
        self._P0 = np.diag(np.r_[np.full(3, max(s.init_position_std_m, 2 * self.sigma) ** 2),
                                 np.full(3, s.init_velocity_std_m_s ** 2), self.w_std ** 2])
        """The covariance at the first sample (the robust start's, :func:`_ekf_kernel.start`)."""
        self._window = (float(sw.y_min_m), float(sw.y_max_m), float(sw.z_min_m), float(sw.z_max_m))
        self._window_arr = np.array(self._window)
        self._key: tuple[float, ...] | None = None
        self._n = 0
        self._x = np.zeros(K.N)
        self._P = np.eye(K.N)
        self._st = np.zeros(5)
        self._xm = np.zeros(K.N)
        self._T, self._Y = np.empty(0), np.empty((0, 3))
        """The rows so far: their times and positions (the first ``_m``; capacity doubled as they come)."""
        self._m = 0
        self._edges = np.zeros((2, 4))
        """The first and the latest row kept (t, x, y, z): a call whose samples hold both continues from them."""
        self._kept = np.zeros(9)
        self._kept_bits = np.zeros(K.N, np.int64)
        """The kept flows (v0, p0) after the bounce and what they were flown from (:func:`_ekf_kernel.estimate`)."""
        self._warm()

    def _warm(self) -> None:
        """Compile (or load) the kernels now, so that no estimate pays for it in the control loop."""
        t = np.arange(self.s.min_samples + 2) / 240.0
        p = np.column_stack([2.7 - 5.8 * t, 0.7 + 0.0 * t, 0.5 - 4.9 * t * t])
        rows = np.column_stack([t, p])
        est = self.estimate(rows[:-1])
        if est.ok:
            est.v0_m_s  # noqa: B018 -- flown when first read (_FlownLater): its kernel too
        rows.flags.writeable = False  # as a camera hands its rows (a view's ``rows``): the compiled continuation's kernel
        self.estimate(SimpleNamespace(rows=rows))  # type: ignore[arg-type]
        self._key = None

    # ------------------------------------------------------------------ the estimate
    def estimate(self, samples: Sequence[Any] | np.ndarray, *, spread: bool = True) -> Estimate | NoStrike:
        """Filter the samples not yet filtered and predict the crossing; never raises on bad samples.

        ``spread`` False: the prediction carries no covariance to the plane (``p_s_std_m``, ``t_s_std_s`` None), for
        a caller that does not read them (the agent's corrections): the same estimate otherwise, in ~40% of the time
        (the filter itself is unchanged: its covariance is the state's)."""
        D: np.ndarray | None = None
        rows = getattr(samples, "rows", None)  # a camera's view (``Delivered``): its rows, no sample unpacked
        n = -1
        if isinstance(rows, np.ndarray):
            samples = rows
            n = self._continue_rows(rows)
        if n < 0:  # (not the camera's rows continuing those kept: the general way, which gives the same answer)
            try:
                n = len(samples)
                new = self._continued(samples, n)
                if new is None:
                    D = self._rows(samples, 0, n)
                    self._key = None
            except (TypeError, ValueError, IndexError) as exc:
                return NoStrike("malformed", f"a sample must be (t_s, p_m) with a 3-vector p_m: {exc}")
            if new is not None:
                # the rows kept so far were finite and in order, and the first new one comes after them: only the new
                # ones are checked (a continuation that fails the check takes the whole rows' way below, as it did)
                if _finite_increasing(new):
                    self._append(np.asarray(new, float).reshape(len(new), 4))
                else:
                    D = np.vstack([self._rows_so_far(), np.asarray(new, float).reshape(len(new), 4)])
                    self._key = None
        if n < self.s.min_samples:
            if D is not None and n and np.all(np.isfinite(D)) and not np.any(np.diff(D[:, 0]) <= 0.0):
                self._keep(D)  # kept for the next call, which then reads its new samples only
            return NoStrike("too_few_samples", f"the tracker needs {self.s.min_samples} samples, got {n}")
        if D is not None:
            if not np.all(np.isfinite(D)):
                self._key = None
                return NoStrike("non_finite", "samples hold NaN or infinity")
            if np.any(np.diff(D[:, 0]) <= 0.0):
                D = D[np.argsort(D[:, 0], kind="stable")]
                if np.any(np.diff(D[:, 0]) <= 0.0):
                    self._key = None
                    return NoStrike("bad_time_step", "two samples carry the same time stamp")
            self._keep(D)  # (out of order: filtered again in order)
        buf = K.estimate(self._T, self._Y, n, self._n, self._x, self._P, self._st, self._xm, self._kept,
                         self._kept_bits, self.prm, self.kcfg, self.Qb, self._P0, self.w_mean, self._window_arr, spread)
        self._n = n
        return self._answer(buf, n, spread)

    def _continue_rows(self, rows: np.ndarray) -> int:
        """:meth:`_continued` and :meth:`_append` in one compiled call (:func:`_ekf_kernel.continue_rows`) for a camera's
        rows that continue those kept, their new rows finite and in order: how many rows there are now. -1: not so
        (nothing changed: the general way then)."""
        k, n = self._m, len(rows)
        if self._key is None or k == 0 or n < k or rows.ndim != 2 or rows.shape[1] != 4 or rows.dtype != np.float64:
            return -1
        if n > len(self._T):
            self._reserve(n)
        got = K.continue_rows(rows, n, k, self._edges, self._T, self._Y)
        if got < 0:
            return -1
        if got:
            self._m = n
            self._edges[1] = rows[n - 1]
        return n

    def _reserve(self, total: int) -> None:
        """Room for ``total`` rows in the time and position buffers (their capacity doubled, at least 64)."""
        m = self._m
        cap = max(2 * len(self._T), total, 64)
        T, Y = np.empty(cap), np.empty((cap, 3))
        T[:m], Y[:m] = self._T[:m], self._Y[:m]
        self._T, self._Y = T, Y

    def _keep(self, D: np.ndarray) -> None:
        """A new throw's rows ``D`` (finite, in order), kept as the only ones; none filtered yet."""
        self._key = tuple(float(v) for v in D[0])
        self._m = self._n = 0
        self._append(D)

    def _append(self, rows: np.ndarray) -> None:
        """Rows (t, x, y, z) after the ``_m`` kept so far, into the growing time and position buffers."""
        m, k = self._m, len(rows)
        if m + k > len(self._T):
            self._reserve(m + k)
        self._T[m:m + k] = rows[:, 0]
        self._Y[m:m + k] = rows[:, 1:4]
        self._m = m + k
        if m == 0 and k:
            self._edges[0] = rows[0]
        if k:
            self._edges[1] = rows[k - 1]

    def _rows_so_far(self) -> np.ndarray:
        """The rows kept so far, (t, x, y, z)."""
        return np.column_stack([self._T[:self._m], self._Y[:self._m]])

    @staticmethod
    def _rows(samples: Sequence[Any] | np.ndarray, i0: int, i1: int) -> np.ndarray:
        """Samples ``i0:i1`` as rows (t, x, y, z)."""
        if isinstance(samples, np.ndarray) and samples.ndim == 2 and samples.shape[1] == 4:
            return np.asarray(samples[i0:i1], float)
        return np.asarray([_unpack(samples[i]) for i in range(i0, i1)], float).reshape(i1 - i0, 4)

    def _continued(self, samples: Sequence[Any] | np.ndarray, n: int) -> list[tuple[float, ...]] | None:
        """The new rows (t, x, y, z), when ``samples`` are those kept so far (same first and last) plus new ones; else
        None."""
        k = self._m
        if self._key is None or k == 0 or n < k:
            return None
        if isinstance(samples, np.ndarray) and samples.ndim == 2 and samples.shape[1] == 4:
            if samples.dtype == np.float64:  # (tolist: the same Python floats as float() of each)
                first, last = tuple(samples[0].tolist()), tuple(samples[k - 1].tolist())
                new = [tuple(r) for r in samples[k:n].tolist()]
            else:
                first, last = tuple(map(float, samples[0])), tuple(map(float, samples[k - 1]))
                new = [tuple(map(float, r)) for r in samples[k:n]]
        else:
            first, last = _unpack(samples[0]), _unpack(samples[k - 1])
            new = [_unpack(samples[i]) for i in range(k, n)]
        first_kept, last_kept = self._edges.tolist()
        if not (first == tuple(first_kept) and last == tuple(last_kept)):
            return None
        if new and new[0][0] <= last[0]:
            return None
        return new

    def _answer(self, buf: np.ndarray, n: int, spread: bool) -> Estimate | NoStrike:
        """The estimate of :func:`_ekf_kernel.estimate`'s buffer ``buf`` (its vectors views of it), or why there is none.

        p0 and v0 as the paper's estimator gives them (the strike planner learnt on them): the filtered flight before
        the bounce carried back to the first sample and half a frame after it (each RK4 at ``step_s``: ~200 steps from
        the bounce). After the bounce the pre-bounce state and its time no longer change between samples: the kernel
        keeps the two (the same floats) until they do; before it they are flown when first read (:class:`_FlownLater`).
        """
        x = self._x
        if buf[32] > 0.5:
            if buf[32] < 1.5:
                return NoStrike("moving_away", f"filtered v_x = {x[3]:.4g} m/s: the ball does not come toward the robot")
            return NoStrike("past_plane", f"the ball is at x = {x[0]:.4g} m, not beyond the plane x = {self._a} m")
        if buf[24] < 0.5:
            return NoStrike("past_plane", "the filtered flight does not reach the striking plane")
        if buf[27] < 0.5:
            y_lo, y_hi, z_lo, z_hi = self._window
            return NoStrike("outside_window", f"predicted p_s = ({buf[1]:.4f}, {buf[2]:.4f}) (y, z) m is outside the "
                                              f"strike window y [{y_lo}, {y_hi}], z [{z_lo}, {z_hi}]")
        buf.flags.writeable = False  # the answer is frozen, its vectors (views of one buffer) too
        t_now = float(buf[28])
        t_s = t_now + float(buf[25])
        n_rej = int(buf[31])
        values = (buf[0:3], t_s, buf[9:12], buf[12:15], buf[3:6], t_s, buf[6:9], 0.0, float(buf[30]), False,  # (p_s,
                  buf[15:18] if spread else None, float(buf[26]) if spread else None,  # t_s, v0, p0, p_k, t_k, delta,
                  buf[18:21], buf[21:24], n - n_rej, n_rej, "tracking")  # delta_t, t_data, used_residual, the stds, ...)
        if self._st[1] > 0.5:
            return _made(Estimate, values)
        return _made(_FlownLater, values, (x.copy(), float(buf[29]) - t_now, self.s.step_s, 0.5 * self.frame_s, self.prm))

    @property
    def spin_rad_s(self) -> np.ndarray:
        """The filter's current spin estimate (3,) (zeros where the air has no lift)."""
        return self._x[6:9].copy()
