"""The random striker of the strike data (paper Algorithm 2): its controller, its random actions, where its p_s comes from.

One strike (:func:`ttrobot.episode.strike_episode`, on the one episode loop): the ball is launched,
the robot estimates the striking point (:class:`StrikePointSource`), the arm is set at the
contact-ready pose for it with this strike's paddle orientation (the base pre-strike rotation turned
by an aim offset, :func:`ttrobot.planning.kinematics.offset_rotation`), and :class:`Striker` swings
the wrist at the chosen velocities through the hitting controller. The random strikes of the data
set draw their velocities (:func:`random_omega_rule`) and orientation offsets
(:func:`random_offset_rule`) from the throw's own action stream (:func:`strike_streams`). What one
strike did is a :class:`StrikeOutcome`; the data set of them is :mod:`ttrobot.data.strike`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from ttrobot.config import Config
from ttrobot.errors import InputError, ModelError
from ttrobot.planning.hands import Hand, data_backhand_below_y_m
from ttrobot.rng import episode_streams

if TYPE_CHECKING:
    from ttrobot.sim.camera import Sample

_NAN = float("nan")
# ------------------------------------------------------------------------------------------------
# Where the robot thinks the ball will cross the plane
# ------------------------------------------------------------------------------------------------


class StrikePoint(NamedTuple):
    """A predicted plane crossing: where (m, world frame) and when (s after the launch)."""

    p_s_m: np.ndarray
    t_s_s: float
    v0_m_s: np.ndarray | None = None
    """The estimator's own v0 where it gives one (the tracking estimator's fitted flight); None: eq. 1's."""
    v_s_m_s: np.ndarray | None = None
    """The estimator's incoming velocity at the crossing (the tracking estimator's); None: not estimated."""
    w_s_rad_s: np.ndarray | None = None
    """The estimator's spin at the crossing (the spin EKF's); None: not estimated."""


StrikePointFn = Callable[["list[Sample]", "StrikePoint | None"], "StrikePoint | None"]
"""``(camera samples so far, true crossing or None) -> predicted crossing or None``."""


@dataclass(frozen=True)
class StrikePointSource:
    """Where an episode's p_s and t_s come from.

    ``name`` is ``estimator`` (the robot's own estimate from the first two camera samples) or
    ``truth`` (the simulator's crossing: only for data when no estimator is trained, and flagged
    in the file's metadata). ``needs_truth``: the look-ahead must run to the true crossing.
    """

    name: str
    fn: StrikePointFn
    needs_truth: bool
    detail: str = ""
    until: Callable[[list[Sample]], bool] | None = None
    """The look-ahead runs until this says the samples delivered are enough (None: two samples)."""


def truth_source() -> StrikePointSource:
    """p_s and t_s from the simulator's true crossing of the striking plane."""
    return StrikePointSource("truth", lambda _samples, truth: truth, True, "simulator's true plane crossing")


def estimator_source(models_dir: Path, cfg: Config) -> StrikePointSource:
    """p_s and t_s from the trained striking point estimator (issue 3) in ``models_dir``.

    Raises ModelError when there is none (or it is for another config).
    """
    from ttrobot.estimation.estimator import Estimate, StrikePointEstimator  # the issue-3 module

    est = StrikePointEstimator.load(models_dir, cfg)

    def fn(samples: list[Sample], _truth: StrikePoint | None) -> StrikePoint | None:
        out = est.estimate(samples[:2])
        if not isinstance(out, Estimate):
            return None
        return StrikePoint(np.asarray(out.p_s_m, float), float(out.t_s))

    return StrikePointSource("estimator", fn, False, str(models_dir))


def tracking_source(cfg: Config) -> StrikePointSource:
    """p_s, t_s and v0 from the tracking estimator (:class:`ttrobot.estimation.ekf.SpinEKF`) over every sample
    delivered until the tracking agent would fix its strike velocity (``t_s - strike_lead_s - strike_budget_s
    - aim_margin_s``, as :meth:`ttrobot.agent.Agent._t_aim`): the strike data then sees what the agent sees.
    """
    from ttrobot.estimation.ekf import SpinEKF
    from ttrobot.estimation.estimator import Estimate

    est = SpinEKF(cfg)
    lead = cfg.control.strike_lead_s + cfg.agent.strike_budget_s + cfg.agent.aim_margin_s

    def until(samples: list[Sample]) -> bool:
        if len(samples) < est.s.min_samples:
            return False
        e = est.estimate(samples, spread=False)  # (t_s alone: no covariance carried to the plane, the same t_s)
        return isinstance(e, Estimate) and float(samples[-1].t_s) >= float(e.t_s) - lead - 1.5 / cfg.camera.rate_hz

    def fn(samples: list[Sample], _truth: StrikePoint | None) -> StrikePoint | None:
        out = est.estimate(samples)
        if not isinstance(out, Estimate):
            return None
        return StrikePoint(np.asarray(out.p_s_m, float), float(out.t_s), np.asarray(out.v0_m_s, float),
                           _vec(out.v_s_m_s), _vec(out.w_s_rad_s))

    return StrikePointSource("tracking", fn, False, "tracking estimator (SpinEKF), every sample until the aim", until)


def _vec(x: Any) -> np.ndarray | None:
    return None if x is None else np.asarray(x, float).copy()


def resolve_source(choice: str, models_dir: Path, cfg: Config) -> StrikePointSource:
    """``estimator``, ``tracking``, ``truth`` or ``auto`` (the estimator when one is trained for this config, else truth)."""
    if choice == "truth":
        return truth_source()
    if choice == "tracking":
        return tracking_source(cfg)
    if choice == "estimator":
        return estimator_source(models_dir, cfg)
    if choice == "auto":
        try:
            return estimator_source(models_dir, cfg)
        except (ModelError, ImportError, AttributeError):
            return truth_source()
    raise InputError(f"strike point source {choice!r} is not one of estimator, tracking, truth, auto")


# ------------------------------------------------------------------------------------------------
# One strike episode
# ------------------------------------------------------------------------------------------------

OmegaRule = Callable[[np.ndarray, np.ndarray], "np.ndarray | None"]
"""``(v0 estimated (3,), p_s estimated (3,)) -> J4-J6 velocities (3,) rad/s``, or None for no strike."""
OffsetRule = Callable[[np.ndarray, np.ndarray], "tuple[float, float]"]
"""``(v0 estimated (3,), p_s estimated (3,)) -> (yaw, tilt)`` offset (rad) of the paddle from the base pre-strike rotation."""
OFFSET_TRIES = 8
"""An offset rule is asked this many times for an orientation the arm reaches at p_s before the strike is unreachable."""


@dataclass
class StrikeOutcome:
    """What one strike episode did. Times in s after the launch; positions in the world frame (m)."""

    status: str
    """``ok`` (the swing ran), ``no_estimate``, ``unreachable`` (no IK for p_s with any drawn orientation),
    ``no_strike`` (rule said none)."""
    p0_true_m: np.ndarray
    v0_true_m_s: np.ndarray
    samples: list[Sample]
    v0_est_m_s: np.ndarray
    p_s_est_m: np.ndarray
    t_s_est_s: float
    p_s_true_m: np.ndarray
    t_s_true_s: float
    q_ready_rad: np.ndarray
    omega_requested_rad_s: np.ndarray
    omega_cmd_rad_s: np.ndarray
    omega_limited: np.ndarray
    contact: bool = False
    t_contact_s: float = _NAN
    qd_contact_rad_s: np.ndarray = field(default_factory=lambda: np.full(6, _NAN))
    paddle_speed_contact_m_s: float = _NAN
    paddle_contacts: int = 0
    landing_kind: str = "none"
    """``table`` (first ball-table contact after the paddle), ``off_table`` (fell through z = r), ``none``."""
    p_landing_m: np.ndarray = field(default_factory=lambda: np.full(3, _NAN))
    t_landing_s: float = _NAN
    net: bool = False
    end_reason: str = ""
    violations: int = 0
    guard_tripped: bool = False
    max_abs_q_rad: np.ndarray = field(default_factory=lambda: np.full(6, _NAN))
    on_opponent_half: bool = False
    """The landing is a table contact beyond the net (x > length / 2)."""
    z_net_m: float = _NAN
    """The ball centre's height at the net's front plane after the paddle (:attr:`ttrobot.episode.EpisodeRunner.z_net_m`)."""
    aim_offset_rad: tuple[float, float] = (0.0, 0.0)
    """The paddle's orientation offset (yaw, tilt) from the hand's base pre-strike rotation (see :func:`offset_rotation`)."""
    hand: Hand = Hand.FOREHAND
    """The pre-strike pose the arm waited in (:mod:`ttrobot.planning.hands`)."""
    v_s_est_m_s: np.ndarray = field(default_factory=lambda: np.full(3, _NAN))
    """The estimator's incoming velocity at the plane (NaN where the source gives none)."""
    w_s_est_rad_s: np.ndarray = field(default_factory=lambda: np.full(3, _NAN))
    """The estimator's spin at the plane (NaN where the source gives none)."""
    contact_advance_s: float = _NAN
    """Where the blade waited (:func:`ttrobot.strike.aim_prior.blade_point`): NaN at p_s, else this advance (s)."""
    trace: dict[str, list[float]] | None = None




def contact_ready_q(cfg: Config, planner: Any, p_s: np.ndarray, rotation: np.ndarray | None = None,
                    hand: Hand | None = None) -> tuple[np.ndarray | None, Hand]:
    """The contact-ready configuration for ``p_s`` and its hand, as the agent's contact-ready module chooses them.

    ``planner`` is the issue-4 ``planning.contact_ready.ContactReadyPlanner``: its collision-free
    IK branch nearest ``[agent] ready_q_rad`` (the pose the agent plans from). Without ``hand`` and
    ``rotation`` the hand is stage A's choice (``ik_hand``) by the strike data's split of the hands
    (:func:`ttrobot.planning.hands.data_backhand_below_y_m`); otherwise the paddle is at ``rotation``
    (default ``hand``'s base pre-strike rotation), which belongs to ``hand``. None when there is none.
    """
    p, q_ref = np.asarray(p_s, float), np.asarray(cfg.agent.ready_q_rad, float)
    if hand is None and rotation is None:
        sol, hand = planner.ik_hand(p, q_ref, below_y_m=data_backhand_below_y_m(cfg))
    else:
        hand = Hand.FOREHAND if hand is None else hand
        sol = planner.ik(p, q_ref, hand=hand, rotation=rotation)
    q = getattr(sol, "q_rad", None)
    return (None if q is None else np.asarray(q, float)), hand


def finite_difference_v0(samples: list[Sample]) -> np.ndarray:
    """The robot's v0 (paper eq. 1) from its first two camera samples (NaN when it has fewer)."""
    if len(samples) < 2 or samples[1].t_s <= samples[0].t_s:
        return np.full(3, _NAN)
    return (np.asarray(samples[1].p_m) - np.asarray(samples[0].p_m)) / (samples[1].t_s - samples[0].t_s)


def strike_streams(seed: int) -> tuple[np.random.Generator, np.random.Generator, np.random.Generator]:
    """The launch, camera and action generators of one strike: :func:`ttrobot.rng.episode_streams`.

    Throw ``seed`` of a strike run is the same throw as episode ``seed`` of an evaluation; the
    third stream draws the random wrist velocities and orientation (data) or the landing target (experiments).
    """
    return episode_streams(seed)


class Striker:
    """The random striker (or any fixed strike) as an :class:`ttrobot.episode.EpisodeAgent`.

    It waits at the contact-ready pose and swings J4-J6 by the hitting controller's schedule (made
    before the launch): the controller of the agent's stage D, run on the same loop as the agent.
    """

    def __init__(self, ctrl: Any) -> None:
        self.ctrl = ctrl
        self.joints: Any = None
        """The encoders' reading this step's torques were computed from."""

    def begin(self, q_rad: np.ndarray, target_pL_m: np.ndarray | None) -> None:
        self.joints = None  # the schedule is already set (HittingController.schedule holds q_ready)

    def control(self, t_s: float, samples: Sequence[Sample], joints: Any) -> np.ndarray:
        self.joints = joints
        return np.asarray(self.ctrl.torques(t_s, joints.q_rad, joints.qd_rad_s))

    def record(self) -> dict[str, Any]:
        return {"guard_tripped": bool(self.ctrl.guard_tripped.any())}


# ------------------------------------------------------------------------------------------------
# Random strikes for the data set
# ------------------------------------------------------------------------------------------------


def omega_bounds(cfg: Config) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper ends (rad/s, (3,) each) of the uniform draw of J4-J6 velocities (``[strike] omega_sampling``).

    ``uniform``: +-``omega_fraction`` of each top speed (the paper's random actions);
    ``family``: ``omega_low_rad_s`` .. ``omega_high_rad_s`` (``whole_table_omega_*`` under the whole-table
    launcher; a forehand's, mirrored for a backhand). ConfigError if beyond a top speed.
    """
    from ttrobot.errors import ConfigError

    sc = cfg.strike
    vmax = cfg.arm.max_velocity_rad_s[3:6]
    if sc.omega_sampling == "uniform":
        return -sc.omega_fraction * vmax, sc.omega_fraction * vmax
    if cfg.launcher.mode == "whole_table":  # the whole window's balls need faster swings and a tilted face at its edges
        lo, hi = np.array(sc.whole_table_omega_low_rad_s), np.array(sc.whole_table_omega_high_rad_s)
    else:
        lo, hi = np.array(sc.omega_low_rad_s), np.array(sc.omega_high_rad_s)
    if np.any(np.abs(lo) > vmax) or np.any(np.abs(hi) > vmax):
        raise ConfigError(f"strike.omega_low_rad_s {lo.tolist()} / omega_high_rad_s {hi.tolist()} exceed the J4-J6 "
                          f"top speeds {vmax.tolist()} rad/s; keep every |omega| within them")
    return lo, hi


def random_omega_rule(cfg: Config, rng: np.random.Generator) -> OmegaRule:
    """Uniform random J4-J6 velocities within :func:`omega_bounds`, drawn from ``rng``."""
    lo, hi = omega_bounds(cfg)

    def rule(_v0: np.ndarray, _p_s: np.ndarray) -> np.ndarray:
        return rng.uniform(lo, hi)

    return rule


def offset_bounds(cfg: Config) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper ends (rad, (2,) each: yaw, tilt) of the random orientation offsets (``[strike] aim_*_rad``)."""
    sc = cfg.strike
    return np.array([sc.aim_yaw_rad[0], sc.aim_tilt_rad[0]]), np.array([sc.aim_yaw_rad[1], sc.aim_tilt_rad[1]])


def random_offset_rule(cfg: Config, rng: np.random.Generator, *, base: bool) -> OffsetRule:
    """Uniform random (yaw, tilt) offsets within :func:`offset_bounds` from ``rng``; ``base``: always (0, 0) (the paper's fixed θ_d)."""
    lo, hi = offset_bounds(cfg)

    def rule(_v0: np.ndarray, _p_s: np.ndarray) -> tuple[float, float]:
        if base:
            return 0.0, 0.0
        y, t = rng.uniform(lo, hi)
        return float(y), float(t)

    return rule
