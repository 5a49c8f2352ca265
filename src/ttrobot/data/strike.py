"""Strike episodes and `ttrobot collect strike`: throw, wait at p_s, swing the wrist, see where the ball lands.

:func:`strike_episode` is the reusable loop of one strike (paper III-C, Algorithm 2's data): the
ball is launched, the robot estimates the striking point from the first two camera samples, the
arm is set at the contact-ready pose for it (allowed: before the launch, as if the contact-ready
module had already brought it there), a caller-supplied rule chooses the wrist velocities, and
from the launch on the arm moves only through the hitting controller's torques. The episode ends
at the landing: the first ball-table contact after the paddle, or where the ball's centre falls
through the playing surface's plane z = r away from the table.

The world has no way to know the striking point before the launch, so an episode runs the
launch twice in the same world, both times through the one episode loop
(:class:`ttrobot.episode.EpisodeRunner` and :func:`ttrobot.episode.play`): a short look-ahead with
the arm parked (a :class:`~ttrobot.episode.HoldPose` controller), which takes the first two camera
samples as delivered (latency honoured, as in play) and, when the strike point comes from the
simulator, the true crossing; then the real throw of the same seed (the same p0, v0, spin and
camera) with the arm set up at its contact-ready pose and the random striker (:class:`Striker`) as
the controller. The ball's flight is deterministic and the look-ahead touches nothing, so the two
flights are identical.

``ttrobot collect strike`` runs :func:`strike_episode` with random wrist velocities and writes one
Parquet row per throw (columns below, units in the names). Throws run in fixed batches of
``[strike] collect_batch_throws``, each in a fresh world, and every throw draws from its own seed:
the file is the same with any number of workers, and after ``--resume``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from ttrobot.config import Config
from ttrobot.data.collection import CollectionSpec, collect_to_parquet, column_counts
from ttrobot.data.parallel import available_cores
from ttrobot.data.parquet import dataset_schema, read_dataset, write_table  # noqa: F401  (callers write tables through here)
from ttrobot.errors import DataError, InputError, ModelError
from ttrobot.planning.hands import OMEGA_MIRROR, Hand
from ttrobot.rng import episode_streams
from ttrobot.strike.features import strike_hash

if TYPE_CHECKING:
    from ttrobot.sim.camera import Sample
    from ttrobot.sim.world import World

KIND = "ttrobot-strike-1"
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
        e = est.estimate(samples)
        return isinstance(e, Estimate) and float(samples[-1].t_s) >= float(e.t_s) - lead - 1.5 / cfg.camera.rate_hz

    def fn(samples: list[Sample], _truth: StrikePoint | None) -> StrikePoint | None:
        out = est.estimate(samples)
        if not isinstance(out, Estimate):
            return None
        return StrikePoint(np.asarray(out.p_s_m, float), float(out.t_s), np.asarray(out.v0_m_s, float))

    return StrikePointSource("tracking", fn, False, "tracking estimator (SpinEKF), every sample until the aim", until)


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


@dataclass
class StrikeOutcome:
    """What one strike episode did. Times in s after the launch; positions in the world frame (m)."""

    status: str
    """``ok`` (the swing ran), ``no_estimate``, ``unreachable`` (no IK for p_s), ``no_strike`` (rule said none)."""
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
    hand: Hand = Hand.FOREHAND
    """The pre-strike pose the arm waited in."""
    trace: dict[str, list[float]] | None = None


def contact_ready_q(cfg: Config, planner: Any, p_s: np.ndarray) -> tuple[np.ndarray | None, Hand]:
    """The contact-ready configuration for ``p_s`` and its hand, as the agent's contact-ready module chooses them.

    ``planner`` is the issue-4 ``planning.contact_ready.ContactReadyPlanner``: the hand of stage A
    (``ik_hand``) and its collision-free IK branch nearest ``[agent] ready_q_rad`` (the pose the agent
    plans from). None when there is none.
    """
    sol, hand = planner.ik_hand(np.asarray(p_s, float), np.asarray(cfg.agent.ready_q_rad, float))
    q = getattr(sol, "q_rad", None)
    return (None if q is None else np.asarray(q, float)), hand


class _Lookahead(NamedTuple):
    p0: np.ndarray
    v0: np.ndarray
    samples: list[Sample]
    truth: StrikePoint | None
    w0: np.ndarray


def _look_ahead(cfg: Config, world: World, seed: int, need_truth: bool,
                until: Callable[[list[Sample]], bool] | None = None) -> _Lookahead:
    """Throw ``seed`` through the episode runner with the arm parked; take the first camera samples.

    Runs until two camera samples are delivered (latency honoured, as in play), or to the true
    plane crossing when ``need_truth``.
    """
    from ttrobot.episode import EpisodeRunner, HoldPose, play
    from ttrobot.sim.throw import park_configuration

    park = park_configuration()
    runner = EpisodeRunner(cfg, world, seed, q_start_rad=park, target_pL_m=None)

    def enough(r: EpisodeRunner) -> bool:
        if need_truth:
            return (len(r.camera.delivered(r.world.t)) >= 2 and r.tracker.crossing is not None) or r.tracker.end is not None
        if until is not None:
            d = r.camera.delivered(r.world.t)
            if len(d) != seen[0]:
                seen[0] = len(d)
                seen[1] = until(list(d))
            return bool(seen[1]) or r.done
        return len(r.camera.delivered(r.world.t)) >= 2 or r.done

    seen: list[Any] = [-1, False]

    if not enough(runner):
        play(runner, HoldPose(cfg, world), park, stop=enough)
    c = runner.tracker.crossing
    truth = None if c is None else StrikePoint(np.asarray(c.p_m, float), float(c.t_s))
    return _Lookahead(runner.p0_m, runner.v0_m_s, list(runner.camera.delivered(world.t)), truth, runner.w0_rad_s)


def finite_difference_v0(samples: list[Sample]) -> np.ndarray:
    """The robot's v0 (paper eq. 1) from its first two camera samples (NaN when it has fewer)."""
    if len(samples) < 2 or samples[1].t_s <= samples[0].t_s:
        return np.full(3, _NAN)
    return (np.asarray(samples[1].p_m) - np.asarray(samples[0].p_m)) / (samples[1].t_s - samples[0].t_s)


def strike_streams(seed: int) -> tuple[np.random.Generator, np.random.Generator, np.random.Generator]:
    """The launch, camera and action generators of one strike: :func:`ttrobot.rng.episode_streams`.

    Throw ``seed`` of a strike run is the same throw as episode ``seed`` of an evaluation; the
    third stream draws the random wrist velocities (data) or the landing target (experiments).
    """
    return episode_streams(seed)


def strike_episode(
    cfg: Config,
    world: World,
    seed: int,
    choose_omega: OmegaRule,
    source: StrikePointSource,
    *,
    contact_ready: Any = None,
    record_trace: bool = False,
) -> StrikeOutcome:
    """One strike: launch, estimate p_s, wait at the contact-ready pose, swing at ``choose_omega``'s velocities.

    Args:
        cfg: the config.
        world: a world with the arm (reused across episodes; one per process).
        seed: the throw's seed: launch and camera come from :func:`strike_streams`.
        choose_omega: the wrist velocities for the robot's own v0 and p_s estimates (random ones
            for data, the striking velocity planner's in use); None means do not strike. It draws
            any randomness from its own generator (e.g. the third of :func:`strike_streams`).
        source: where p_s and t_s come from (:func:`truth_source` or :func:`estimator_source`).
        contact_ready: the issue-4 ``ContactReadyPlanner`` used for the IK (made when None).
        record_trace: keep per-step time, paddle speed and phase (for Fig. 7; slower).

    The loop, step by step, is the control loop of the agent's stage D: read the encoders,
    ask :class:`~ttrobot.control.hitting.HittingController` for torques, command them, step.
    """
    from ttrobot.control.hitting import HittingController
    from ttrobot.planning.contact_ready import ContactReadyPlanner

    arm = world.arm
    if arm is None:
        raise InputError("strike_episode needs a World built with with_arm=True")
    contact_ready = contact_ready if contact_ready is not None else ContactReadyPlanner(cfg)
    look = _look_ahead(cfg, world, seed, source.needs_truth, source.until)
    v0_est = finite_difference_v0(look.samples)
    nan3 = np.full(3, _NAN)
    truth = look.truth
    out = StrikeOutcome(
        status="no_estimate", p0_true_m=look.p0, v0_true_m_s=look.v0, samples=look.samples[:2], v0_est_m_s=v0_est,
        p_s_est_m=nan3, t_s_est_s=_NAN, p_s_true_m=truth.p_s_m if truth else nan3,
        t_s_true_s=truth.t_s_s if truth else _NAN, q_ready_rad=np.full(6, _NAN),
        omega_requested_rad_s=nan3, omega_cmd_rad_s=nan3, omega_limited=np.zeros(3, bool),
    )
    est = source.fn(look.samples if source.until is not None else look.samples[:2], truth)
    if est is None or not np.all(np.isfinite(est.p_s_m)) or not math.isfinite(est.t_s_s):
        return out
    if est.v0_m_s is not None:
        v0_est = out.v0_est_m_s = np.asarray(est.v0_m_s, float)
    out.p_s_est_m, out.t_s_est_s = np.asarray(est.p_s_m, float), float(est.t_s_s)
    q_ready, out.hand = contact_ready_q(cfg, contact_ready, out.p_s_est_m)
    if q_ready is None:
        out.status = "unreachable"
        return out
    out.q_ready_rad = q_ready
    omega = choose_omega(v0_est, out.p_s_est_m)
    if omega is None:
        out.status = "no_strike"
        return out
    # the rule's velocities are a forehand's; a backhand swings their mirror (planning/hands.py)
    out.omega_requested_rad_s = np.asarray(omega, float) * (OMEGA_MIRROR if out.hand is Hand.BACKHAND else 1.0)
    ctrl = HittingController(cfg, arm.inverse_dynamics)
    sched = ctrl.schedule(q_ready, out.omega_requested_rad_s, out.t_s_est_s)
    if not hasattr(sched, "omega_rad_s"):
        out.status = "no_strike"
        return out
    out.omega_cmd_rad_s = sched.omega_rad_s  # type: ignore[union-attr]
    out.omega_limited = sched.limited  # type: ignore[union-attr]
    out.status = "ok"
    _run_strike(cfg, world, seed, ctrl, q_ready, out, record_trace)
    return out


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


class _StrikeScore:
    """The strike data's own record of one episode, step by step; its ``__call__`` says when the strike is over."""

    _PHASES = {"wait": 0.0, "swing": 1.0, "brake": 2.0, "rest": 3.0}

    def __init__(self, cfg: Config, runner: Any, striker: Striker, out: StrikeOutcome, record_trace: bool) -> None:
        self.cfg, self.striker, self.out = cfg, striker, out
        self.arm = runner.arm
        self.r = cfg.ball.radius_m
        self.plane_x = cfg.strike_window.plane_x_m
        # a ball that has not met the paddle this long after the predicted crossing has gone past it
        self.give_up_s = out.t_s_est_s + cfg.control.strike_lead_s
        self.trace: dict[str, list[float]] | None = {"t_s": [], "paddle_speed_m_s": [], "phase": []} if record_trace else None
        self.n_seen = len(runner.world.contacts)
        self.t_contact: float | None = None
        self.max_q = np.abs(self.arm.state().q_rad)
        self.prev_ball = runner.world.ball_truth()[0]

    def __call__(self, runner: Any) -> bool:
        world, arm, out, r, tab = runner.world, self.arm, self.out, self.r, self.cfg.table
        st = arm.state()
        self.max_q = np.maximum(self.max_q, np.abs(st.q_rad))
        if self.trace is not None:
            self.trace["t_s"].append(world.t)
            self.trace["paddle_speed_m_s"].append(float(np.linalg.norm(arm.paddle_velocity())))
            self.trace["phase"].append(self._PHASES[self.striker.ctrl.phase])
        p_ball = world.ball_truth()[0]
        new = world.contacts[self.n_seen:]
        self.n_seen = len(world.contacts)
        done = False
        for e in new:
            if e.kind == "ball-paddle":
                out.paddle_contacts += 1
                if self.t_contact is None:
                    self.t_contact = e.t_s
                    out.contact = True
                    out.t_contact_s = e.t_s
                    # the encoders' last reading before the impact (the ball's impulse slows the
                    # light wrist by up to ~0.7 rad/s within the contact step)
                    out.qd_contact_rad_s = self.striker.joints.qd_rad_s.copy()
                    out.paddle_speed_contact_m_s = float(np.linalg.norm(arm.paddle_velocity()))
            elif self.t_contact is None:
                if e.kind in ("ball-arm", "ball-floor", "ball-pedestal"):
                    out.end_reason, done = "no_contact_" + e.kind[5:], True
                    break
            else:
                if e.kind == "ball-net":
                    out.net = True
                elif e.kind == "ball-table":
                    out.landing_kind, out.p_landing_m, out.t_landing_s = "table", np.asarray(e.p_m, float), e.t_s
                    out.end_reason, done = "landed", True
                    break
                elif e.kind in ("ball-arm", "ball-floor", "ball-pedestal"):
                    out.end_reason, done = "hit_" + e.kind[5:], True
                    break
        prev = self.prev_ball
        if not done and self.t_contact is not None and prev[2] >= r > p_ball[2]:
            on_table = 0.0 <= p_ball[0] <= tab.length_m and 0.0 <= p_ball[1] <= tab.width_m
            if not on_table:
                s = (prev[2] - r) / (prev[2] - p_ball[2])
                out.p_landing_m = prev + s * (p_ball - prev)
                out.t_landing_s = world.t - (1.0 - s) * world.dt
                out.landing_kind, out.end_reason, done = "off_table", "off_table", True
        if not done and self.t_contact is None and (world.t > self.give_up_s or p_ball[0] < self.plane_x - 2 * r):
            out.end_reason, done = "no_contact", True
        if not done and world.t >= self.cfg.sim.max_episode_s:
            out.end_reason, done = "timeout", True
        self.prev_ball = p_ball
        return done


def _run_strike(cfg: Config, world: World, seed: int, ctrl: Any, q_ready: np.ndarray, out: StrikeOutcome,
                record_trace: bool) -> None:
    """Throw ``seed`` again through the episode runner, the arm set up at ``q_ready``, the striker playing."""
    from ttrobot.episode import EpisodeRunner, play

    runner = EpisodeRunner(cfg, world, seed, q_start_rad=q_ready, target_pL_m=None)
    striker = Striker(ctrl)
    score = _StrikeScore(cfg, runner, striker, out, record_trace)
    play(runner, striker, q_ready, stop=score)
    arm = runner.arm
    out.on_opponent_half = out.landing_kind == "table" and bool(out.p_landing_m[0] > cfg.table.length_m / 2)
    out.violations = len(arm.violations)
    out.guard_tripped = bool(ctrl.guard_tripped.any())
    out.max_abs_q_rad = score.max_q
    out.trace = score.trace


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


COLUMNS: dict[str, str] = {
    "throw": "index of the throw in the run",
    "throw_seed": "seed of the throw's generator",
    "status": "ok | no_estimate | unreachable | no_strike",
    **{f"t{k}_s": f"time of camera sample {k} after the launch (s)" for k in (0, 1)},
    **{f"p{k}_{a}_m": f"camera sample {k}, {a} (m)" for k in (0, 1) for a in "xyz"},
    **{f"v0_{a}_m_s": f"robot's v0 from the two samples (eq. 1), {a} (m/s)" for a in "xyz"},
    **{f"ps_{a}_m": f"striking point p_s the robot used, {a} (m)" for a in "xyz"},
    "ts_s": "predicted plane crossing time t_s the robot used (s after launch)",
    **{f"ps_true_{a}_m": f"simulator's true plane crossing, {a} (m; NaN when not computed)" for a in "xyz"},
    "ts_true_s": "simulator's true crossing time (s; NaN when not computed)",
    **{f"q_ready_j{i + 1}_rad": f"contact-ready pose, joint {i + 1} (rad)" for i in range(6)},
    **{f"omega_req{j}_rad_s": f"requested J{j} velocity (rad/s)" for j in (4, 5, 6)},
    **{f"omega{j}_rad_s": f"commanded J{j} velocity after the range check (rad/s): the planner's target" for j in (4, 5, 6)},
    "omega_limited": "the range check reduced a commanded velocity",
    "contact": "the ball met the paddle",
    "t_contact_s": "first ball-paddle contact (s after launch)",
    "contact_minus_ts_s": "t_contact - t_s (s)",
    **{f"qd{j}_contact_rad_s": f"measured J{j} velocity at contact (rad/s)" for j in (4, 5, 6)},
    "paddle_speed_contact_m_s": "blade centre speed at contact (m/s)",
    "paddle_contacts": "number of ball-paddle contacts",
    "landing_kind": "table | off_table | none",
    "pL_x_m": "landing point p_L, x (m): first table contact after the paddle, or z = r crossing off the table",
    "pL_y_m": "landing point p_L, y (m)",
    "t_landing_s": "time of the landing (s after launch)",
    "net": "the ball touched the net after the paddle",
    "off_table": "the ball fell past the table",
    "on_opponent_half": "first table contact after the paddle on the opponent's half",
    "end_reason": "why the episode ended",
    "violations": "joint limit violations during the episode (ArmHandle.violations)",
    "guard_tripped": "the hitting controller's range guard braked a joint early",
    **{f"max_abs_q{j}_rad": f"largest |q_{j}| during the episode (rad)" for j in (5, 6)},
    "hand": "forehand | backhand: the pre-strike pose (planning/hands.py); a backhand's omega is the mirror of a forehand's",
}


def outcome_row(index: int, seed: int, o: StrikeOutcome) -> dict[str, Any]:
    """One Parquet row (see :data:`COLUMNS`) for episode ``o``."""
    row: dict[str, Any] = {"throw": index, "throw_seed": seed, "status": o.status}
    for k in (0, 1):
        s = o.samples[k] if len(o.samples) > k else None
        row[f"t{k}_s"] = float(s.t_s) if s is not None else _NAN
        for a, x in zip("xyz", s.p_m if s is not None else (_NAN,) * 3):
            row[f"p{k}_{a}_m"] = float(x)
    for a, i in zip("xyz", range(3)):
        row[f"v0_{a}_m_s"] = float(o.v0_est_m_s[i])
        row[f"ps_{a}_m"] = float(o.p_s_est_m[i])
        row[f"ps_true_{a}_m"] = float(o.p_s_true_m[i])
    row["ts_s"], row["ts_true_s"] = float(o.t_s_est_s), float(o.t_s_true_s)
    for i in range(6):
        row[f"q_ready_j{i + 1}_rad"] = float(o.q_ready_rad[i])
    for i, j in enumerate((4, 5, 6)):
        row[f"omega_req{j}_rad_s"] = float(o.omega_requested_rad_s[i])
        row[f"omega{j}_rad_s"] = float(o.omega_cmd_rad_s[i])
        row[f"qd{j}_contact_rad_s"] = float(o.qd_contact_rad_s[3 + i])
    row["omega_limited"] = bool(o.omega_limited.any())
    row["contact"] = o.contact
    row["t_contact_s"] = float(o.t_contact_s)
    row["contact_minus_ts_s"] = float(o.t_contact_s - o.t_s_est_s)
    row["paddle_speed_contact_m_s"] = o.paddle_speed_contact_m_s
    row["paddle_contacts"] = o.paddle_contacts
    row["landing_kind"] = o.landing_kind
    row["pL_x_m"], row["pL_y_m"] = float(o.p_landing_m[0]), float(o.p_landing_m[1])
    row["t_landing_s"] = float(o.t_landing_s)
    row["net"] = o.net
    row["off_table"] = o.landing_kind == "off_table"
    row["on_opponent_half"] = o.on_opponent_half
    row["end_reason"] = o.end_reason
    row["violations"] = o.violations
    row["guard_tripped"] = o.guard_tripped
    row["max_abs_q5_rad"], row["max_abs_q6_rad"] = float(o.max_abs_q_rad[4]), float(o.max_abs_q_rad[5])
    row["hand"] = str(o.hand)
    return row


_INT = ("throw", "throw_seed", "paddle_contacts", "violations")
_BOOL = ("omega_limited", "contact", "net", "off_table", "on_opponent_half", "guard_tripped")
_STR = ("status", "landing_kind", "end_reason", "hand")


@dataclass(frozen=True)
class CollectJob:
    """What every worker needs: the config and where p_s comes from."""

    cfg: Config
    source_choice: str
    models_dir: Path


def collect_batch(job: CollectJob, batch: Sequence[tuple[int, int]]) -> list[dict[str, Any]]:
    """Random strikes ``(index, seed)`` of one batch in a fresh world (runs in a worker process)."""
    from ttrobot.planning.contact_ready import ContactReadyPlanner
    from ttrobot.sim.world import World

    cfg = job.cfg
    source = resolve_source(job.source_choice, job.models_dir, cfg)
    crp = ContactReadyPlanner(cfg)
    rows = []
    with World(cfg, with_arm=True) as world:
        for i, s in batch:
            rng_action = strike_streams(s)[2]
            o = strike_episode(cfg, world, s, random_omega_rule(cfg, rng_action), source, contact_ready=crp)
            rows.append(outcome_row(i, s, o))
    return rows


def spec(cfg: Config, throws: int, seed: int, out: Path, source: StrikePointSource) -> CollectionSpec:
    """What ``ttrobot collect strike`` writes for these arguments (p_s from ``source``)."""
    return CollectionSpec(out=Path(out), schema=strike_schema(cfg, seed=seed, throws=throws, source=source),
                          throws=throws, seed=seed, batch_throws=cfg.strike.collect_batch_throws,
                          command="ttrobot collect strike")


def collect_file(cfg: Config, throws: int, seed: int, out: Path, *, workers: int = 1, source: str = "auto",
                 models_dir: Path = Path("models/residual"), resume: bool = False, show_progress: bool = True,
                 backend: str = "local", ray_address: str | None = None) -> None:
    """``throws`` random strikes of run ``seed`` into the Parquet file ``out``, streamed and resumable."""
    resolved = resolve_source(source, models_dir, cfg)  # fail here, not in a worker
    job = CollectJob(cfg, resolved.name, models_dir)
    s = spec(cfg, throws, seed, out, resolved)

    def interrupted(done: int, total: int) -> None:
        print(f"interrupted: {done} of {total} strikes are kept in {s.partial}; continue by running the same "
              f"`ttrobot collect strike` again with --resume", file=sys.stderr)

    collect_to_parquet(s, collect_batch, job, workers=workers, resume=resume, description="strike throws",
                       show_progress=show_progress, on_interrupt=interrupted, backend=backend, ray_address=ray_address)


def collect(cfg: Config, throws: int, seed: int, *, workers: int = 1, source: str = "auto",
            models_dir: Path = Path("models/residual"), show_progress: bool = True,
            backend: str = "local", ray_address: str | None = None) -> Any:
    """``throws`` random strikes for run ``seed`` as a pyarrow Table (the file :func:`collect_file` writes, read back)."""
    import pyarrow.parquet as pq

    with tempfile.TemporaryDirectory(prefix="ttrobot_collect_") as d:
        out = Path(d) / "strike.parquet"
        collect_file(cfg, throws, seed, out, workers=workers, source=source, models_dir=models_dir,
                     show_progress=show_progress, backend=backend, ray_address=ray_address)
        return pq.read_table(str(out))


def _types() -> dict[str, Any]:
    import pyarrow as pa

    def typ(c: str) -> Any:
        return pa.int64() if c in _INT else pa.bool_() if c in _BOOL else pa.string() if c in _STR else pa.float64()

    return {c: typ(c) for c in COLUMNS}


def _extra(cfg: Config, source: StrikePointSource) -> dict[str, str]:
    lo, hi = omega_bounds(cfg)
    return {
        "ttrobot.strike_point_source": source.name,
        "ttrobot.strike_point_detail": source.detail,
        "ttrobot.omega_sampling": json.dumps({"mode": cfg.strike.omega_sampling, "low_rad_s": lo.tolist(), "high_rad_s": hi.tolist()}),
        "ttrobot.strike_hash": strike_hash(cfg),
    }


def strike_schema(cfg: Config, *, seed: int, throws: int, source: StrikePointSource) -> Any:
    """The strike data set's pyarrow schema with its metadata (config, seed, p_s source)."""
    return dataset_schema(_types(), COLUMNS, cfg, kind=KIND, seed=seed, throws=throws, extra=_extra(cfg, source))


def strike_table(cfg: Config, rows: list[dict[str, Any]], *, seed: int, throws: int, source: StrikePointSource) -> Any:
    """Rows (see :data:`COLUMNS`) as a pyarrow Table with the data set's metadata (config, seed, p_s source)."""
    import pyarrow as pa

    return pa.Table.from_pylist(rows, schema=strike_schema(cfg, seed=seed, throws=throws, source=source))


def read_strike_data(path: Path, cfg: Config) -> tuple[Any, dict[str, str]]:
    """Read a strike data set as a pandas-free dict of numpy columns plus its metadata.

    Raises DataError when the file is missing, is not a strike data set, lacks columns, or was
    collected in another world config.
    """
    table, meta = read_dataset(path, cfg, kind=KIND, what="strike data set", columns=list(COLUMNS),
                               command="ttrobot collect strike")
    if meta.get("ttrobot.strike_hash") != strike_hash(cfg):
        raise DataError(
            f"{path} was collected with other hitting-controller or pre-strike settings (strike hash "
            f"{meta.get('ttrobot.strike_hash')}, this config's is {strike_hash(cfg)}); collect it again with this config"
        )
    cols = {c: table.column(c).to_numpy(zero_copy_only=False) for c in table.column_names}
    return cols, meta


def cli_collect(args: argparse.Namespace, cfg: Config) -> int:
    out = Path(args.out)
    source = getattr(args, "strike_point", "auto")
    est = getattr(args, "estimator", None)
    models_dir = Path(est) if est is not None else Path(getattr(args, "models", "models")) / "residual"
    t0 = time.perf_counter()
    from ttrobot.data.parallel import pool_options  # noqa: PLC0415

    collect_file(cfg, args.throws, args.seed, out, source=source, models_dir=models_dir,
                 resume=getattr(args, "resume", False), **pool_options(args))
    wall = time.perf_counter() - t0
    import pyarrow.parquet as pq

    meta = {k.decode(): v.decode() for k, v in (pq.read_schema(str(out)).metadata or {}).items()}
    contact, kind, opp = column_counts(out, "contact"), column_counts(out, "landing_kind"), column_counts(out, "on_opponent_half")
    n = sum(contact.values())
    print(f"wrote {out}: {n} strikes (seed {args.seed}), p_s from {meta['ttrobot.strike_point_source']}")
    print(f"  paddle contact {contact.get(True, 0) / n:.1%}, landed on the table {kind.get('table', 0) / n:.1%}, "
          f"on the opponent's half {opp.get(True, 0) / n:.1%}")
    print(f"collection: {wall:.1f} s with {min(args.workers, available_cores())} worker(s), {n / wall:.1f} strikes/s")
    return 0
