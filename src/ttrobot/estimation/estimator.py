"""The striking point estimator: two camera samples -> where and when the ball crosses x = a (paper III-A).

``p_s = p_k + delta`` (eq. 3): the physics prior p_k (eqs. 1-2, :mod:`ttrobot.physics.prior`)
plus the residual delta that the trained MLP predicts from (p0, v0, d, p_k) (eq. 4). The
estimator also predicts the arrival time ``t_s = t_k + delta_t``, which the paper does not: the
robot needs it to time its strike. With ``use_residual=False`` it is the prior alone (p_s = p_k,
t_s = t_k), the paper's ablation.

In the control loop a bad input is an answer, not an exception: too few samples, malformed or
non-finite ones, a time step that is not positive, a ball moving away from the robot or already
past the plane, or a striking point outside the strike window each give :class:`NoStrike` with
one of :data:`REASONS`. The estimate is a pure function of its samples and does no lazy work:
everything is loaded and folded in :meth:`StrikePointEstimator.load`, so a caller can time one
call (``time.perf_counter`` around :meth:`~StrikePointEstimator.estimate`) and charge it to its clock.
This module does not import the simulator: a sample is anything with ``.t_s`` and ``.p_m`` (such
as ``ttrobot.sim.camera.Sample``), a ``(t, p)`` pair, or a row ``(t, x, y, z)``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, Literal

import numpy as np

from ttrobot.config import Config
from ttrobot.errors import InputError, Refusal
from ttrobot.estimation.model import ResidualMLP, load_mlp
from ttrobot.physics.prior import prior_scalar

DEFAULT_MODEL_DIR = Path("models/residual")
"""Where ``ttrobot train residual`` puts the model the agent loads by default."""

REASONS: tuple[str, ...] = (
    "too_few_samples",   # fewer than two samples
    "malformed",         # a sample is not (t, p) with a 3-vector p
    "non_finite",        # NaN or infinite time or position
    "bad_time_step",     # t1 - t0 <= 0
    "moving_away",       # v0_x >= 0: the ball does not come toward the robot
    "past_plane",        # the first sample is already at or behind the striking plane
    "outside_window",    # the predicted p_s lies outside the strike window
)
"""The reasons a :class:`NoStrike` may give."""


@dataclass(frozen=True, slots=True)
class Estimate:
    """Where and when the ball will cross the striking plane, and what that rests on.

    Times are in the clock of the samples (e.g. simulated seconds since the launch).
    """

    p_s_m: np.ndarray
    """Predicted striking point p_s = p_k + delta, shape (3,); p_s_m[0] == a."""
    t_s: float
    """Predicted time of the crossing, t_k + delta_t."""
    v0_m_s: np.ndarray
    """The finite-difference velocity (p1 - p0) / dt of eq. 1, shape (3,)."""
    p0_m: np.ndarray
    """The first sample's position, where the prior starts, shape (3,)."""
    p_k_m: np.ndarray
    """The prior's crossing point, shape (3,)."""
    t_k: float
    """The prior's crossing time."""
    delta_m: np.ndarray
    """The residual p_s - p_k, shape (3,) (x component 0); zeros without the residual."""
    delta_t_s: float
    """The residual t_s - t_k; 0 without the residual."""
    t_data_s: float
    """Time of the latest sample the estimate uses (the estimate exists from then on)."""
    used_residual: bool
    p_s_std_m: np.ndarray | None = None
    """Standard deviation of p_s (3,) (x component 0), from the estimator's own error model; None: not known (the paper's)."""
    t_s_std_s: float | None = None
    """Standard deviation of t_s; None: not known."""
    v_s_m_s: np.ndarray | None = None
    """The incoming velocity at the crossing (3,); None: not estimated (the paper's)."""
    w_s_rad_s: np.ndarray | None = None
    """The ball's spin at the crossing (3,, world frame; the spin EKF's, zero where the air has no lift); None: not
    estimated (the paper's estimator, the batch fit)."""
    n_samples: int = 2
    """Samples the estimate rests on (after outliers were set aside)."""
    n_rejected: int = 0
    """Samples set aside as outliers."""
    method: str = "paper"
    """``paper`` (two samples) or ``tracking`` (every sample: the flight fit)."""

    ok: ClassVar[Literal[True]] = True
    """Always True (and False on :class:`NoStrike`), for ``if est.ok`` without isinstance."""


NoStrike = Refusal
"""The estimator's answer when it cannot or should not predict a strike: the one refusal type
(:class:`ttrobot.errors.Refusal`) with ``reason`` one of :data:`REASONS`."""


class StrikePointEstimator:
    """Prior plus residual MLP; build with :meth:`load` (trained model) or :meth:`prior_only`."""

    def __init__(self, cfg: Config, mlp: ResidualMLP | None, *, use_residual: bool = True, card: dict[str, Any] | None = None) -> None:
        if use_residual and mlp is None:
            raise InputError("use_residual=True needs a trained model: use StrikePointEstimator.load(dir, cfg)")
        self.cfg = cfg
        self.mlp = mlp
        self.use_residual = use_residual
        self.card = card or {}
        sw = cfg.strike_window
        self._a = float(sw.plane_x_m)
        self._window = (float(sw.y_min_m), float(sw.y_max_m), float(sw.z_min_m), float(sw.z_max_m))
        self._g = float(cfg.sim.gravity_m_s2)
        self._r = float(cfg.ball.radius_m)
        self._base = tuple(float(x) for x in cfg.arm.base_xyz_m)

    @classmethod
    def load(cls, model_dir: str | Path, cfg: Config, *, use_residual: bool = True) -> StrikePointEstimator:
        """The estimator with the trained residual in ``model_dir`` (default folder: ``models/residual/``).

        Raises ModelError when the model is missing, damaged, or made for another world config.
        """
        mlp, card = load_mlp(model_dir, cfg.world_hash())
        return cls(cfg, mlp, use_residual=use_residual, card=card)

    @classmethod
    def prior_only(cls, cfg: Config) -> StrikePointEstimator:
        """The physics prior alone (p_s = p_k, t_s = t_k): the paper's no-residual ablation."""
        return cls(cfg, None, use_residual=False)

    def estimate(self, samples: Sequence[Any] | np.ndarray) -> Estimate | NoStrike:
        """Predict the crossing from the first two of ``samples``; never raises on bad samples."""
        try:
            n = len(samples)
        except TypeError:
            return NoStrike("malformed", f"samples must be a sequence, got {type(samples).__name__}")
        if n < 2:
            return NoStrike("too_few_samples", f"need two samples, got {n}")
        try:
            t0, x0, y0, z0 = _unpack(samples[0])
            t1, x1, y1, z1 = _unpack(samples[1])
        except (TypeError, ValueError, IndexError) as exc:
            return NoStrike("malformed", f"a sample must be (t_s, p_m) with a 3-vector p_m: {exc}")
        isf = math.isfinite
        if not (isf(t0) and isf(x0) and isf(y0) and isf(z0) and isf(t1) and isf(x1) and isf(y1) and isf(z1)):
            return NoStrike("non_finite", f"samples hold NaN or infinity: t = ({t0}, {t1}), "
                                          f"p0 = ({x0}, {y0}, {z0}), p1 = ({x1}, {y1}, {z1})")
        dt = t1 - t0
        if not dt > 0.0:
            return NoStrike("bad_time_step", f"t1 - t0 = {dt} s must be positive")
        if not x1 < x0:
            return NoStrike("moving_away", f"v0_x = {(x1 - x0) / dt:.4g} m/s: the ball does not come toward the robot "
                                           "(needs v0_x < 0)")
        a = self._a
        if not x0 > a:
            return NoStrike("past_plane", f"p0_x = {x0:.4g} m is not beyond the striking plane x = {a} m")
        bx, by, bz = self._base
        prior = prior_scalar(t0, x0, y0, z0, t1, x1, y1, z1, a, self._g, self._r, bx, by, bz)
        if prior is None:  # not reached with v0_x < 0 and p0_x > a; kept as a guard
            return NoStrike("past_plane", "the ideal flight does not reach the striking plane")
        vx, vy, vz, d, yk, zk, tk, _, _ = prior
        if self.use_residual:
            assert self.mlp is not None  # __init__ refuses use_residual without a model
            dy, dz, dts = self.mlp.predict_one(np.array((x0, y0, z0, vx, vy, vz, d, a, yk, zk, 1.0)))
        else:
            dy = dz = dts = 0.0
        ys, zs = yk + dy, zk + dz
        y_lo, y_hi, z_lo, z_hi = self._window
        if not (y_lo <= ys <= y_hi and z_lo <= zs <= z_hi):
            return NoStrike(
                "outside_window",
                f"predicted p_s = ({ys:.4f}, {zs:.4f}) (y, z) m is outside the strike window "
                f"y [{y_lo}, {y_hi}], z [{z_lo}, {z_hi}]",
            )
        # one allocation for every vector of the answer; the fields are views of it
        buf = np.array((a, ys, zs, vx, vy, vz, x0, y0, z0, a, yk, zk, 0.0, dy, dz))
        buf.flags.writeable = False  # the answer is frozen, its vectors too
        t_k = t0 + tk
        return Estimate(buf[0:3], t_k + dts, buf[3:6], buf[6:9], buf[9:12], t_k, buf[12:15], dts, t1, self.use_residual)


def _unpack(s: Any) -> tuple[float, float, float, float]:
    """(t, x, y, z) from a Sample-like object, a (t, p) pair, or a (t, x, y, z) row."""
    t = getattr(s, "t_s", None)
    if t is not None:
        p = s.p_m
    elif len(s) == 2:
        t, p = s[0], s[1]
    elif len(s) == 4:
        t, p = s[0], s[1:4]
    else:
        raise ValueError(f"got a sequence of length {len(s)}")
    if len(p) != 3:
        raise ValueError(f"p_m has {len(p)} components")
    x, y, z = p
    return float(t), float(x), float(y), float(z)
