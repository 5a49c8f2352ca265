"""The robot: the paper's three modules as one state machine over camera samples and joint encoders (Fig. 7).

Stages (the paper's Fig. 7 letters):

* ``wait`` — at the ready pose, holding it, until two camera samples have arrived;
* ``A`` — estimate p_s and t_s from the first two samples (:mod:`ttrobot.estimation`), then IK,
  RRT-Connect and the time parameterisation (:mod:`ttrobot.planning.contact_ready`). The decision is
  computed at once but takes effect only ``agent.decision_budget_s`` later on the simulated clock: the
  arm keeps holding meanwhile. The measured wall time is recorded beside the budget, and a decision
  that took longer than its budget is flagged (``over_budget``). No decision reads a clock: stage A's
  guard counts its work (:meth:`Agent._spent`), so the same inputs give the same decision on any machine;
* ``B`` — track the trajectory to the contact-ready pose (:mod:`ttrobot.control.tracking`);
* ``C`` — compute the wrist velocities with the striking velocity planner (charged
  ``agent.strike_budget_s``) and wait, holding, for the trigger ``t_s - control.strike_lead_s``;
* ``D`` — strike with the hitting controller (:mod:`ttrobot.control.hitting`), then brake;
* ``return`` — plan and track back to the ready pose; then ``wait`` again for the next ball;
* ``safe`` — after any failure (no strike, unreachable, plan failed, too late): hold where the arm is.

Each stage is a :class:`Stage` with one handler (``Agent._on_wait`` ... ``Agent._on_safe``); a handler that moves
the agent on lets the next stage's handler run in the same physics step, in the order above.

Every failure is a recorded outcome, never an exception: the arm is always commanded by a
controller that holds or tracks within the torque limits.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from enum import StrEnum
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, cast

import numpy as np

from ttrobot.config import Config
from ttrobot.errors import ModelError, Refusal
from ttrobot.planning.hands import Hand, hand_order
from ttrobot.seams import ContactReady, InverseDynamics, OrientationAimer, StrikePlanner, StrikePointEstimator

if TYPE_CHECKING:
    from ttrobot.estimation.estimator import Estimate
    from ttrobot.planning.contact_ready import ContactReadyOutcome, PlanResult
    from ttrobot.planning.timing import Trajectory

_ZERO6 = np.zeros(6)
_ZERO6.flags.writeable = False  # shared by every hold: read-only
RESIDUAL_DIR = "residual"
STRIKE_DIR = "strike"
AIM_DIR = "aim"


def _largest_of_yz(std: np.ndarray) -> float:
    """``float(np.max(std[1:]))`` (the larger of y and z) in Python floats for a (3,) vector (NaN when either is NaN,
    as numpy's; ~1 us, numpy's ~4 at every sample the agent waits on)."""
    v = std.tolist() if isinstance(std, np.ndarray) and std.shape == (3,) else None
    if v is None:
        return float(np.max(np.asarray(std, float)[1:]))
    y, z = v[1], v[2]
    return y if y >= z or y != y else z


@dataclass(frozen=True)
class _Hold:
    """A trajectory that stays at ``q`` (for the tracker's hold)."""

    q: np.ndarray
    duration_s: float = 0.0

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.q, _ZERO6, _ZERO6

    @cached_property
    def packed(self) -> np.ndarray:
        """The hold for compiled controllers (:func:`ttrobot.planning.timing.packed_trajectory`)."""
        from ttrobot.planning.timing import packed_trajectory  # noqa: PLC0415

        return packed_trajectory(self.q, self.q, 0.0)


@dataclass(frozen=True)
class _LatePlan:
    """A contact-ready trajectory the planner called too late for its margin but the tracking agent takes."""

    trajectory: Trajectory
    q_goal_rad: np.ndarray
    duration_s: float
    hand: Hand = Hand.FOREHAND
    kind: Literal["ok"] = "ok"


def _timed(items: Iterable[Any], tm: dict[str, float], key: str) -> Iterator[Any]:
    """``items`` as drawn, each draw's wall time (ms) added to ``tm[key]`` (a lazy search's work, where it is done)."""
    it = iter(items)
    while True:
        w0 = time.perf_counter()
        x = next(it, _END)
        tm[key] += 1e3 * (time.perf_counter() - w0)
        if x is _END:
            return
        yield x


_END = object()


def _no_face(detail: str) -> ContactReadyOutcome:
    """Stage A's ``unreachable`` for a hand whose aimed faces are all out of reach when its base pose is not asked for."""
    from ttrobot.planning.contact_ready import StepTimes, Unreachable  # noqa: PLC0415

    return Unreachable("no_aimed_face", detail, StepTimes())


def ready_pose(cfg: Config) -> np.ndarray:
    """The pose the agent waits for a ball in: ``[agent] whole_table_ready_q_rad`` under the whole-table launcher,
    ``ready_q_rad`` (the paper's) otherwise. IK branches are chosen nearest the current joints; the strike data's
    contact-ready poses nearest ``ready_q_rad`` (``strike.striker.contact_ready_q``)."""
    a = cfg.agent
    return np.asarray(a.whole_table_ready_q_rad if cfg.launcher.mode == "whole_table" else a.ready_q_rad, float)


def check_models(cfg: Config, models_dir: Path, *, use_residual: bool = True) -> None:
    """Raise ModelError, naming the command that makes it, when a model the agent needs is missing."""
    models_dir = Path(models_dir)
    sub = AIM_DIR if cfg.strike.planner == "aim" else STRIKE_DIR
    need = [(sub, "ttrobot collect strike --throws 2000 --out data/strike.parquet && "
             f"ttrobot train {sub} --data data/strike.parquet --out {models_dir / sub}")]
    if use_residual:
        need.insert(0, (RESIDUAL_DIR, "ttrobot collect residual --throws 12000 --out data/residual.parquet && "
                        f"ttrobot train residual --data data/residual.parquet --out {models_dir / RESIDUAL_DIR}"))
    for sub, command in need:
        d = models_dir / sub
        if not d.is_dir() or not any(d.iterdir()):
            raise ModelError(f"no trained model in {d}; make it with: {command} (or run `make run` or `ttrobot reproduce`, "
                             "which train into models/; or point --models at the folder that holds them)")


_REAIM_MISS_M = 0.10
"""Stage B re-chooses the orientation when the held one's best strike would land further than this from the target
(the landing model's held-out p90 is ~9 cm in the lab world)."""
_REAIM_GAIN_M = 0.05
"""... and the new one's lands at least this much nearer."""
_REAIM_TRIES = 3
"""Re-aims refused (the move cannot be made in time within the limits and the scene) before a throw keeps its
orientation: each costs an aim search and an IK in a correction's budget (measured: uncapped, 455 refusals in 300 lab
throws, a few throws trying 20-28 times, put the correction's CPU p99 at 5.5 ms against its 5 ms budget)."""

_SETTLED_RAD = 1e-3
"""A corrected trajectory whose later motion after a time stays within this of its end (each joint) ..."""
_SETTLED_RAD_S = 0.05
"""... at under this speed has arrived then: the tail of a quintic shift (measured in lab.toml: a shift that ended at
the strike-velocity deadline blocked every later correction once the deadline moved a few ms earlier with the t_s
estimate; 15 ms before a 0.27 s shift's end it has 2e-4 of its way left)."""


def _settled(traj: Any, t: float) -> bool:
    """Whether ``traj`` (on its own clock) is within :data:`_SETTLED_RAD` of its end and slower than
    :data:`_SETTLED_RAD_S` from ``t`` on (its end itself, when ``t`` is past it)."""
    end = float(traj.duration_s)
    if t >= end:
        return True
    from ttrobot.planning.retarget import _sample_many  # noqa: PLC0415

    Q, QD, _ = _sample_many(traj, np.linspace(t, end, 6))
    return bool(np.all(np.abs(Q - Q[-1]) <= _SETTLED_RAD) and np.all(np.abs(QD) <= _SETTLED_RAD_S))

_OUTSIDE_WAIT_S = 0.10
"""Tracking: a ball predicted outside the strike window is refused only once its last predicted t_s (from an answer
inside the window) is nearer than the arrival margin, the decision's budget and this (a move of ~0.1 s, to the window's
edge from the ready pose at its centre, is then still possible)."""


_WAIT_EPS_S = 1e-9
"""The margin by which :meth:`Agent._can_wait`'s duration bounds must settle its answer (their rounding is ~1e-16 s)."""


class Stage(StrEnum):
    """The agent's stages (the paper's Fig. 7). Values are the strings the records and traces carry."""

    WAIT = "wait"
    """holding the ready pose until the camera's samples allow a decision"""
    A = "A"
    """decided (estimate, IK, plan): holding until the decision's charged time has passed"""
    B = "B"
    """moving to the contact-ready pose along the planned trajectory"""
    C = "C"
    """at the contact-ready pose, the strike velocity planned: holding until its charged time has passed"""
    D = "D"
    """the strike (the hitting controller's swing and brake)"""
    RETURN = "return"
    """moving back to the ready pose"""
    SAFE = "safe"
    """a failure: holding where the arm is"""


class Agent:
    """The state machine. Build with :meth:`from_models`; one per process, reused across throws.

    Args:
        cfg: the config.
        estimator: ``estimate(samples) -> Estimate | Refusal`` (:class:`ttrobot.seams.StrikePointEstimator`).
        contact_ready: :class:`ttrobot.seams.ContactReady` (``ContactReadyPlanner``).
        strike_planner: :class:`ttrobot.seams.StrikePlanner`: :class:`ttrobot.strike.aim.AimPlanner` (chooses the
            paddle's orientation at stage A and omega at stage C) or the paper's
            :class:`ttrobot.strike.planner.StrikeVelocityPlanner` (omega only).
        inverse_dynamics: the arm's model of itself, ``(q, qd, qdd) -> tau``.
    """

    def __init__(self, cfg: Config, estimator: StrikePointEstimator, contact_ready: ContactReady, strike_planner: StrikePlanner,
                 inverse_dynamics: InverseDynamics) -> None:
        from ttrobot.control.hitting import HittingController  # noqa: PLC0415

        self.cfg = cfg
        # The seams (ttrobot.seams); the handlers branch on an answer's ``ok`` / ``kind``, the Literal tags mypy narrows by
        self.estimator: StrikePointEstimator = estimator
        self.contact_ready: ContactReady = contact_ready
        self.strike_planner: StrikePlanner = strike_planner
        self.aimer: OrientationAimer | None = (cast(OrientationAimer, strike_planner)
                                               if getattr(strike_planner, "aims_orientation", False) else None)
        """The strike planner when it also chooses the paddle's orientation (the aim planner), else None."""
        self._min_samples = int(getattr(getattr(estimator, "s", None), "min_samples", 0))
        """The tracking estimator's fewest samples (its settings ``s``); 0 for one without."""
        self.inverse_dynamics = inverse_dynamics
        self.hitting = HittingController(cfg, inverse_dynamics)
        self.q_ready = ready_pose(cfg)
        self.tracks = bool(getattr(estimator, "tracks", False))
        self._spread_optional = bool(getattr(estimator, "spread_optional", False))
        """The estimator's ``estimate`` takes ``spread=False`` (no standard deviations: the corrections')."""
        """The estimator reads every sample: decide from its uncertainty and correct the target as it tightens."""
        self.v_correct = cfg.arm.max_velocity_rad_s * 0.95
        self.a_correct = np.asarray(getattr(contact_ready, "a_correct", np.asarray(cfg.planning.acceleration_limit_rad_s2) * 1.3), float)
        share = float(getattr(cfg.agent, "correction_torque_share", 0.0))
        self._tau_correct: np.ndarray | None = None
        """With ``[agent] correction_torque_share`` > 0: the torques (N m) a correction's sum may ask of each motor; its
        accelerations are then capped by ``whole_table_acceleration_cap_rad_s2`` only (the torques bind first)."""
        if share > 0.0:
            self._tau_correct = share * np.asarray(cfg.arm.max_torque_n_m, float)
            self.a_correct = np.asarray(cfg.planning.whole_table_acceleration_cap_rad_s2, float)
        self._rec: dict[str, Any] = {}
        self.stage_name = Stage.WAIT
        self._tracker_base: Any = None
        """A tracker of the config's gains and limits, which :meth:`_track` retracks (built at its first use)."""
        from ttrobot.strike.aim_prior import contact_advance_s  # noqa: PLC0415

        self._advance_s = contact_advance_s(cfg)
        """Where the blade waits (:func:`ttrobot.strike.aim_prior.blade_point`): < 0 at p_s (the paper's)."""
        self._flight: Any = None
        self._blade_pinned = False
        """This throw's blade waits at p_s (that fallback was taken)."""

    def _flight_model(self) -> Any:
        """The world's flight model (:class:`ttrobot.physics.shooting.FlightModel`), built at its first use."""
        if self._flight is None:
            from ttrobot.physics.shooting import FlightModel  # noqa: PLC0415

            self._flight = FlightModel.from_config(self.cfg)
        return self._flight

    def _blade(self, est: Any, rotation: np.ndarray | None, hand: Hand | None, *, at_p_s: bool = False) -> np.ndarray:
        """Where the blade's centre waits for the estimated ball with the face at ``rotation`` (None: ``hand``'s base
        pose; both hands' base faces share one normal): p_s, or under the whole-table launcher where the ball meets the
        face (:func:`ttrobot.strike.aim_prior.blade_target`, as the strike data placed it). ``at_p_s``: p_s itself
        (stage A's last fallback, ``_plan_with_aim``), as for the rest of a throw whose blade was pinned there."""
        p_s = np.asarray(est.p_s_m, float)
        if self._advance_s < 0.0 or at_p_s or self._blade_pinned:
            return p_s
        from ttrobot.strike.aim_prior import blade_target  # noqa: PLC0415

        R = self.contact_ready.rotations[hand or Hand.FOREHAND] if rotation is None else rotation
        p0, v_s = getattr(est, "p0_m", None), getattr(est, "v_s_m_s", None)
        # the aim planner's incoming ball, flown once per estimate (the same flight: a correction's re-aim check asks it
        # too; in lab.toml an RK4 flight, ~0.1 ms in numba)
        incoming = getattr(self.aimer, "incoming", None) if p0 is not None else None
        v_in = None if incoming is None else incoming(np.asarray(est.v0_m_s, float), p_s, p0, v_s)
        return blade_target(self.cfg, self._flight_model(), est.v0_m_s, p_s, p0, np.asarray(R)[:, 2], v_s, v_in)

    def warm_up(self) -> None:
        """Run the decision's code once on a nominal ball (the strike window's centre, a target at the middle of the
        target region), outside any episode, so that no episode pays the first-call costs: the collision kernels'
        motion checks loaded from numba's cache (~13 ms of CPU at the first plan), the torque timing's, the aim prior's
        and the flight model's kernels, the estimator's filter (~18 ms at its first sample), ONNX's first run, the
        search's first allocations. Leaves no state behind: every plan is a pure function of its inputs and seed, and
        the estimator starts afresh on a new throw's samples."""
        from ttrobot.planning.kinematics import IKSolution  # noqa: PLC0415
        from ttrobot.planning.retarget import sample_positions  # noqa: PLC0415
        from ttrobot.sim.camera import Sample  # noqa: PLC0415
        from ttrobot.strike.targets import target_region  # noqa: PLC0415

        sw, q = self.cfg.strike_window, self.q_ready.copy()
        q.flags.writeable = False  # as the encoders hand it out: numba compiles (loads) another kernel for read-only arrays
        p = np.array([sw.plane_x_m, 0.5 * (sw.y_min_m + sw.y_max_m), 0.5 * (sw.z_min_m + sw.z_max_m)])
        v0 = np.array([-5.0, 0.0, 0.0])
        reg = target_region(self.cfg)
        target = np.array([0.5 * (reg.x_min_m + reg.x_max_m), 0.5 * (reg.y_min_m + reg.y_max_m)])
        for hand in hand_order(self.cfg, p):
            sol = self.contact_ready.ik(p, q, hand=hand)
            plan = self.contact_ready.plan(q, p, 1.0, hand=hand)
            if plan.kind == "ok" and isinstance(sol, IKSolution):
                Q = sample_positions(plan.trajectory, 0.0, plan.duration_s, 0.01)
                self.contact_ready.collision.valid(Q)
                self.contact_ready.plan_to_configuration(plan.q_goal_rad, q)
                time_path = getattr(self.contact_ready, "time_path", None)
                if time_path is not None:  # the fastest timing: the torque timing's kernel too (the whole table's)
                    time_path(plan.path_rad)
        bounds = getattr(self.contact_ready, "duration_bounds", None)
        if bounds is not None:  # the wait check's bounds (a compiled pass)
            bounds(np.vstack([q, q + 0.1]))
        self.hitting.warm_up(q)  # the strike schedule's model calls
        self._track(_Hold(q), 0.0).torque(0.0, q, _ZERO6)  # the tracker's compiled law (its first tracker loads it)
        from ttrobot import _tick_kernel  # noqa: PLC0415

        _tick_kernel.warm_up()  # the episode loop's quiet tick (the law and the drives' command in one call)
        # the estimator on a nominal flight's first samples (its filter's kernels): a new throw's samples start it
        # afresh, so nothing of this is left for the first episode. The flight (6 m/s toward the robot, v_z for a
        # parabola through p) gives an estimate in the window, whose vectors are the types play hands the aim planner
        # and the blade's point (read-only views of one buffer: numba specialises its kernels by that flag, ~6-14 ms of
        # CPU in the first decision of a process whose warm-up flew writeable arrays only)
        dt, g = 1.0 / self.cfg.camera.rate_hz, np.array([0.0, 0.0, -self.cfg.sim.gravity_m_s2])
        t_plane = (self.cfg.table.length_m - p[0]) / 6.0
        p0 = np.array([self.cfg.table.length_m, p[1], 0.4])
        v_in = np.array([-6.0, 0.0, (p[2] - p0[2] - 0.5 * g[2] * t_plane ** 2) / t_plane])
        est = self.estimator.estimate([Sample(k * dt, p0 + v_in * k * dt + 0.5 * g * (k * dt) ** 2) for k in range(12)])
        # the flight model's compiled flight (a non-linear force law's: the re-aim checks and the blade's point fly it)
        self._flight_model().fly(p0, v_in)
        if self.aimer is not None:
            balls: list[tuple[Any, Any, dict[str, Any]]] = [(v0, p, {})]  # writeable arrays, then the estimate's
            if est.ok:
                e = cast("Estimate", est)
                self._blade(e, None, Hand.FOREHAND)
                balls.append((e.v0_m_s, e.p_s_m, self._strike_kw(e)))
            for v0_, p_, kw in balls:
                aims = self.aimer.aims(v0_, p_, target, **kw)
                first = None if isinstance(aims, Refusal) else next(iter(aims), None)
                if first is not None:  # stage C from stage A's action for a moved estimate (its compiled Gauss-Newton)
                    self.aimer.try_plan(np.asarray(v0_, float) * 1.001, p_, target, offset=first.offset, **kw)
                self.aimer.try_plan(v0_, p_, target, offset=(0.0, 0.0), **kw)
        self.strike_planner.try_plan(v0, p, target)

    # ------------------------------------------------------------------ episode interface
    def begin(self, q_rad: np.ndarray, target_pL_m: np.ndarray | None) -> None:
        self.stage_name = Stage.WAIT
        self.quiet: tuple[float, Any, bool] = _LOUD
        """Set by every :meth:`control`: (until when, the tracker, whether a new camera sample ends it). Before that
        time a tick (one at which no new sample is delivered, if that ends it) may take the tracker's torque without
        calling :meth:`control`: the same torques, the same state (:meth:`_quiet`). (-inf, None, True): every tick
        calls it."""
        self.target = None if target_pL_m is None else np.asarray(target_pL_m, float)
        self._tracker = self._track(_Hold(np.asarray(q_rad, float)), 0.0)
        self._t_go = 0.0
        self._t_strike_ready = 0.0
        self._plan: PlanResult | _LatePlan | None = None
        self._est: Estimate | None = None
        """The estimate the agent acts on (stage A's, then the corrections'); None before a decision."""
        self._t_aim_of: tuple[Estimate | None, float] = (None, 0.0)
        """The estimate :meth:`_t_aim` was made for, and its answer."""
        self._n_seen = 0
        self._reaim_ready: tuple[tuple[float, float], np.ndarray] | None = None
        """Tracking, stage B: the orientation the last correction's re-aim search found: this correction moves to it."""
        self._reaim_miss: float | None = None
        """Tracking, stage B: the held orientation's predicted miss (m) when the last correction found it over
        ``_REAIM_MISS_M``: this correction searches for another."""
        self._t_s_seen: float | None = None
        """The latest t_s an estimate gave (tracking, before the decision)."""
        self._replans = 0
        self._a_work_s = 0.0
        """Stage A: its counted work so far (s), by the cost model of ``[agent] decision_*_cost_s`` (:meth:`_spent`)."""
        self._a_plans = 0
        """Stage A: the contact-ready plans tried (each aimed face, each fallback)."""
        self._a_bases: set[tuple[Hand, bool]] = set()
        """Stage A: the hands whose base pose was planned (blade at p_s or not): the same plan is not made twice."""
        self._a_times = [0.0, 0.0, 0.0]
        """Stage A: its plans' IK, motion and timing wall times (s), summed (the record's ``ik``, ``ompl``, ``timing``)."""
        self._a_fastest: tuple[float, Any, str | None, bool] | None = None
        """Stage A's late fallbacks: the fastest too-late move tried (duration, snapshot, label, blade at p_s)."""
        self._a_hand_work_s = 0.0
        """Stage A: the counted work (s) of the first hand's aim search and plans."""
        self._a_cut: str | None = None
        """Why stage A stopped trying candidates (:meth:`_spent`): ``plans`` (the count cap), ``work`` (the guard)."""
        self._pending: tuple[float, Estimate] | None = None
        self._t_next_decision = 0.0
        self._t_next_correction = 0.0
        self._q_goal: np.ndarray | None = None
        self._hand = Hand.FOREHAND
        self._blade_pinned = False
        self._p_target: np.ndarray = np.zeros(3)
        self._offset: tuple[float, float] | None = None
        """The aim planner's orientation offset (yaw, tilt) chosen at stage A; None: the base pre-strike rotation."""
        self._rotation: np.ndarray | None = None
        self._rec = {
            "failure": None, "failure_detail": "", "over_budget": False,
            "timings_ms": {}, "charged_ms": {}, "stage_start_s": {Stage.WAIT: 0.0},
            "p_s_est_m": None, "t_s_est_s": None, "v0_est_m_s": None, "omega_rad_s": None,
            "trajectory_s": None,
        }
        if self.tracks:
            self._rec.update({"estimator": "tracking", "decision_samples": None, "decision_std_m": None,
                              "corrections": 0, "correction_ms": [], "correction_cpu_ms": [], "corrections_refused": 0,
                              "p_s_final_m": None, "t_s_final_s": None, "final_samples": None, "rejected_samples": 0})

    def record(self) -> dict[str, Any]:
        return self._rec

    @property
    def tracking(self) -> Any:
        """Recording hook (read-only): the tracker the arm follows now, with its ``trajectory`` and start ``t0_s``."""
        return self._tracker

    def control(self, t_s: float, samples: Sequence[Any], joints: Any) -> np.ndarray:
        """One physics step: the current stage's handler (and, when it moves the agent on, the next stage's, in
        the order of Fig. 7, within this same step), then the torques of the controller the stage holds."""
        q = joints.q_rad
        pending = self._pending
        if pending is not None and t_s >= pending[0]:
            self._est = pending[1]  # a correction's estimate counts from when its budget has passed
            self._pending = None
        st = self.stage_name
        _HANDLERS[st](self, t_s, samples, q)
        nxt = self.stage_name
        while nxt is not st and _ORDER[nxt] > _ORDER[st]:  # moved on (not back to wait: that is the next ball's)
            st = nxt
            _HANDLERS[st](self, t_s, samples, q)
            nxt = self.stage_name
        if st in _STRIKING and t_s >= self._t_strike_ready:
            self.quiet = _LOUD
            return self.hitting.torques(t_s, q, joints.qd_rad_s)
        tracker = self._tracker
        until, listens = self._quiet(t_s, len(samples))
        self.quiet = (until, tracker, listens)
        return tracker.torque(t_s, q, joints.qd_rad_s)

    def _quiet(self, t_s: float, n_samples: int) -> tuple[float, bool]:
        """Until when (s, exclusive) the ticks after this one would do nothing in :meth:`control` but return the
        tracker's torque, and whether a new camera sample (beyond its ``n_samples``) would end that sooner: every
        handler's next test of the clock (the period that holds back the next decision or correction, the charged
        times of stages A and C, the strike velocity's time, a trajectory's end) comes at or after it, and only the
        waiting decision and the corrections read new samples, and those only once their period has passed. A
        correction's estimate taking effect moves only the strike velocity's time. -inf: the next tick is not quiet
        (the hitting controller's). Read by :func:`ttrobot.episode.play` through :attr:`quiet`."""
        st = self.stage_name
        pending = self._pending
        until = math.inf
        if pending is not None:  # a correction's estimate takes effect at the next call after its time: what it changes
            # for a tick is the strike velocity's time (stage B; elsewhere the time itself ends the quiet)
            until = self._t_aim_for(pending[1]) if st is Stage.B else pending[0]
        if st is Stage.WAIT and self._est is None:
            if not self.tracks:
                return (-math.inf, True) if n_samples >= 2 else (until, True)
            if t_s < self._t_next_decision:  # a new sample waits for the decision's period
                return min(until, self._t_next_decision), False
            return until, True
        if st is Stage.B:
            if not self.tracks:
                return min(until, self._tracker.end_time_s), False
            until = min(until, self._t_aim())
            if t_s < self._t_next_correction:  # a new sample waits for the corrections' period
                return min(until, self._t_next_correction), False
            return until, True
        if st is Stage.A:
            return min(until, self._t_go), False
        if st is Stage.C:
            return min(until, self._t_strike_ready), False
        if st is Stage.RETURN:
            return min(until, self._tracker.end_time_s), False
        if st is Stage.D:
            return -math.inf, True
        return until, False  # safe; wait with this ball decided on

    # ------------------------------------------------------------------ one handler per stage
    def _on_wait(self, t_s: float, samples: Sequence[Any], q: np.ndarray) -> None:
        """``wait``: decide (stage A) once the samples allow it (two, or the tracking estimator sure enough)."""
        if self._est is not None:
            return  # this episode's ball was decided on: wait holds the ready pose
        if self.tracks:
            if len(samples) > self._n_seen and t_s >= self._t_next_decision:
                self._n_seen = len(samples)
                self._maybe_decide(t_s, samples, q)
        elif len(samples) >= 2:
            self._decide(t_s, samples[:2], q)

    def _on_a(self, t_s: float, samples: Sequence[Any], q: np.ndarray) -> None:
        """``A``: hold until the decision's charged time has passed, then track the plan (stage B)."""
        if t_s >= self._t_go:
            self._enter(Stage.B, t_s)
            assert self._plan is not None  # stage A is entered with a plan
            self._tracker = self._track(self._plan.trajectory, self._t_go)

    def _on_b(self, t_s: float, samples: Sequence[Any], q: np.ndarray) -> None:
        """``B``: track to the contact-ready pose (the tracking agent correcting its target); there, plan the
        strike velocity (stage C)."""
        if not self.tracks:
            if t_s >= self._tracker.end_time_s:
                self._aim(t_s, q)
            return
        if t_s >= self._t_next_correction and len(samples) > self._n_seen:
            self._n_seen = len(samples)
            self._correct(t_s, samples)
        if t_s >= self._t_aim() and (t_s >= self._tracker.end_time_s or
                                     _settled(self._tracker.trajectory, t_s - self._tracker.t0_s)):
            self._aim(t_s, q)

    def _on_c(self, t_s: float, samples: Sequence[Any], q: np.ndarray) -> None:
        """``C``: hold until the strike budget has passed and the hitting controller has left ``wait`` (stage D)."""
        if t_s >= self._t_strike_ready and self.hitting.phase != "wait":
            self._enter(Stage.D, t_s)

    def _on_d(self, t_s: float, samples: Sequence[Any], q: np.ndarray) -> None:
        """``D``: the hitting controller swings and brakes; at rest, plan back to the ready pose (``return``)."""
        if self.hitting.phase == "rest":
            self._go_back(t_s, q)

    def _on_return(self, t_s: float, samples: Sequence[Any], q: np.ndarray) -> None:
        """``return``: track back to the ready pose, then ``wait`` for the next ball."""
        if t_s >= self._tracker.end_time_s:
            self.stage_name = Stage.WAIT  # ready for the next ball
            self._rec["stage_start_s"]["ready"] = float(t_s)

    def _on_safe(self, t_s: float, samples: Sequence[Any], q: np.ndarray) -> None:
        """``safe``: hold where the arm was when it failed (the tracker set by :meth:`_fail`)."""

    # ------------------------------------------------------------------ stages
    def _enter(self, stage: Stage, t_s: float) -> None:
        self.stage_name = stage
        self._rec["stage_start_s"][stage] = float(t_s)

    def _fail(self, t_s: float, q: np.ndarray, reason: str, detail: str) -> None:
        self._rec["failure"] = reason
        self._rec["failure_detail"] = detail
        self._rec["q_at_failure_rad"] = [float(x) for x in q]
        self._tracker = self._track(_Hold(np.asarray(q, float).copy()), t_s)
        self._enter(Stage.SAFE, t_s)

    def _track(self, trajectory: Any, t0_s: float) -> Any:
        """The tracker of ``trajectory`` from ``t0_s`` (the config's gains and limits, converted once per agent)."""
        base = self._tracker_base
        if base is None:
            from ttrobot.control.tracking import TrajectoryTracker  # noqa: PLC0415

            base = self._tracker_base = TrajectoryTracker.from_config(self.cfg, trajectory, self.inverse_dynamics)
        return base.retrack(trajectory, t0_s)

    def _maybe_decide(self, t_s: float, samples: Sequence[Any], q: np.ndarray) -> None:
        """Tracking: estimate from every sample; decide once p_s is known well enough or time runs short."""
        ag = self.cfg.agent
        w0, c0 = time.perf_counter(), time.thread_time()
        est = self.estimator.estimate(samples)
        w1, c1 = time.perf_counter(), time.thread_time()
        if est.ok:
            self._t_s_seen = float(est.t_s)
            std = _largest_of_yz(est.p_s_std_m) if est.p_s_std_m is not None else 0.0
            if std > ag.decide_std_m and float(est.t_s) - t_s > ag.decide_latest_s and self._can_wait(t_s, est, q):
                return
        elif est.reason == "too_few_samples" or len(samples) < 3 * self._min_samples:
            return  # a few noisy samples may look wrong: wait for more before refusing the ball
        elif est.reason == "outside_window" and self._t_s_seen is not None and \
                self._t_s_seen - t_s > ag.tracking_arrival_margin_s + ag.decision_budget_s + _OUTSIDE_WAIT_S:
            # before the bounce a ball near the window's edge is predicted in and out of it (its spin unknown, p_s's
            # std 10-20 cm): refusing it is final, waiting costs nothing while the arm could still be sent
            return
        self._rec["decision_samples"] = len(samples)
        self._rec["decision_std_m"] = None if not est.ok or est.p_s_std_m is None else [float(x) for x in est.p_s_std_m]
        self._decide(t_s, samples, q, est=est, estimate_s=w1 - w0, estimate_cpu_s=c1 - c0)

    def _can_wait(self, t_s: float, est: Estimate, q: np.ndarray) -> bool:
        """Whether the decision can wait for another sample: the straight move to p_s (timed, plus one more
        correction period and the decision budget) would still arrive ``tracking_arrival_margin_s`` before the ball.

        The answer is the torque timing's (``time_path``, the whole table's: ~0.5 ms of model calls); it is first
        bounded by the planner's ``duration_bounds`` (microseconds), and timed only when the bounds leave it open
        (by more than :data:`_WAIT_EPS_S`, far beyond their rounding): the same answer, mostly without the timing."""
        from ttrobot.planning.kinematics import IKSolution  # noqa: PLC0415
        from ttrobot.planning.timing import time_parameterize  # noqa: PLC0415

        ag = self.cfg.agent
        cr = self.contact_ready
        sol, hand = cr.ik_hand(est.p_s_m, q)
        if not isinstance(sol, IKSolution):
            return True  # no target to time yet: wait for a better estimate (decide_latest_s still forces it)
        timed = getattr(cr, "time_path", None) or (lambda P: time_parameterize(P, cr.v_max, cr.a_max))
        bounds = getattr(cr, "duration_bounds", None)
        need = 2 * ag.correction_period_s

        def slack(dur: float) -> float:
            dur = 1.25 * dur + 0.02  # the planned path may detour round the scene (measured: 0.28 s against 0.21 straight)
            return float(est.t_s) - t_s - ag.decision_budget_s - dur - ag.tracking_arrival_margin_s

        paths = [np.vstack([q, sol.q_rad])]
        if bounds is not None:
            lo, hi = bounds(paths[0])
            if slack(hi) > need + _WAIT_EPS_S:
                return True  # even the slowest timing leaves the slack (another hand could only be faster)
        if getattr(cr, "hand_by_time", False):  # stage A may take the other hand when it is faster: time it too
            other = cr.ik(est.p_s_m, q, hand=Hand.BACKHAND if hand is Hand.FOREHAND else Hand.FOREHAND)
            if isinstance(other, IKSolution):
                paths.append(np.vstack([q, other.q_rad]))
        if bounds is None:
            return slack(min(timed(P).duration_s for P in paths)) > need
        b = [bounds(P) for P in paths]
        if slack(min(x[1] for x in b)) > need + _WAIT_EPS_S:
            return True
        # the slack of the faster move: the first timed one that leaves it answers (the faster lower bound first); a
        # move whose lower bound leaves too little is not timed (its timing could not leave it either)
        for (lo, _), P in sorted(zip(b, paths), key=lambda x: x[0][0]):
            if slack(lo) > need - _WAIT_EPS_S and slack(timed(P).duration_s) > need:
                return True
        return False

    def _t_aim(self) -> float:
        """Tracking: when the strike velocity is fixed from the latest estimate (stage C); made once per estimate
        (stage B asks every tick)."""
        est = self._est
        if est is not self._t_aim_of[0]:
            assert est is not None  # after a decision
            self._t_aim_of = (est, self._t_aim_for(est))
        return self._t_aim_of[1]

    def _t_aim_for(self, est: Estimate) -> float:
        """:meth:`_t_aim` for the estimate ``est``."""
        c, ag = self.cfg.control, self.cfg.agent
        return float(est.t_s) - c.strike_lead_s - ag.strike_budget_s - ag.aim_margin_s

    def _correct(self, t_s: float, samples: Sequence[Any]) -> None:
        """Tracking, stage B: re-estimate; move the target of the moving trajectory when p_s moved.

        The new tail starts ``correction_budget_s`` after now (the correction's charge); it must stay
        within the joints' limits, clear the planning scene, and end before the strike velocity is fixed.
        """
        ag = self.cfg.agent
        rec = self._rec
        w0, c0 = time.perf_counter(), time.thread_time()
        # a correction reads no standard deviation: an estimator that can leave it out does (SpinEKF: ~40% of its call)
        est: Estimate | Refusal = cast(Any, self.estimator).estimate(samples, spread=False) if self._spread_optional \
            else self.estimator.estimate(samples)
        self._t_next_correction = t_s + ag.correction_period_s
        if not est.ok:
            return
        self._pending = (t_s + ag.correction_budget_s, est)
        rec["p_s_final_m"], rec["t_s_final_s"] = np.asarray(est.p_s_m, float).tolist(), float(est.t_s)
        rec["final_samples"], rec["rejected_samples"] = int(est.n_samples), int(est.n_rejected)
        searched = self._reaim_miss is not None
        reaim = self._reaim(est)
        if searched:  # this correction's share was the re-aim's search: its orientation, if any, goes to the next one
            self._reaim_ready = reaim
            rec["correction_ms"].append(1e3 * (time.perf_counter() - w0))
            rec["correction_cpu_ms"].append(1e3 * (time.thread_time() - c0))
            return
        if reaim is None and self._reaim_ready is not None:
            reaim, self._reaim_ready = self._reaim_ready, None
        if reaim is None:
            d = est.p_s_m - self._p_target
            if math.sqrt(float(d.dot(d))) < ag.correction_min_shift_m:  # (np.linalg.norm's own sum: the same float)
                return
        from ttrobot.planning.kinematics import IKSolution  # noqa: PLC0415
        from ttrobot.planning.retarget import retarget, sample_positions  # noqa: PLC0415

        assert self._q_goal is not None
        # the hand stays; the orientation chosen at stage A too, unless the ball now known asks for another
        rotation = self._rotation if reaim is None else reaim[1]
        sol = self.contact_ready.ik(self._blade(est, rotation, self._hand), self._q_goal, hand=self._hand, rotation=rotation)
        accepted = False
        if isinstance(sol, IKSolution):
            traj = self._tracker.trajectory
            t_eff = t_s + ag.correction_budget_s - self._tracker.t0_s
            t_end_max = self._t_aim() - self._tracker.t0_s
            new = retarget(traj, t_eff, sol.q_rad - self._q_goal, self.v_correct, self.a_correct,
                           t_max_s=t_end_max - t_eff, torque_ok=None if self._tau_correct is None else self._torque_ok)
            if new is not None and (new.duration_s <= t_end_max or _settled(new, t_end_max)):
                Q = sample_positions(new, max(t_eff, 0.0), new.duration_s, 0.01)
                if bool(np.all(self.contact_ready.collision.valid(Q))):
                    self._tracker.trajectory = new
                    self._q_goal = sol.q_rad.copy()
                    self._p_target = np.asarray(est.p_s_m, float).copy()
                    accepted = True
                    if reaim is not None:
                        self._offset, self._rotation = reaim
                        rec["aim_offset_rad"] = [float(x) for x in reaim[0]]
                        rec["reaims"] = rec.get("reaims", 0) + 1
        if reaim is not None and not accepted:
            rec["reaims_refused"] = rec.get("reaims_refused", 0) + 1
        wall = time.perf_counter() - w0
        rec["correction_ms"].append(1e3 * wall)
        rec["correction_cpu_ms"].append(1e3 * (time.thread_time() - c0))
        if accepted:
            rec["corrections"] += 1
        else:
            rec["corrections_refused"] += 1
        if wall > ag.correction_budget_s:
            rec["over_budget"] = True

    def _torque_timed(self, plan: Any) -> Any:
        """A too-late plan's path timed by its torques (``time_parameterize_torque``: the same checked path, each
        segment as fast as ``_tau_correct`` and the acceleration caps allow), when that is faster; else the plan."""
        from ttrobot.planning.timing import time_parameterize_torque  # noqa: PLC0415

        cr, a, lim = self.contact_ready, self.cfg, self._tau_correct
        assert lim is not None
        fast = time_parameterize_torque(plan.trajectory.waypoints, cr.v_max, cr.a_max, self.inverse_dynamics,
                                        lim, self.a_correct, np.asarray(a.arm.damping_n_m_s, float))
        if fast.duration_s >= plan.duration_s:
            return plan
        self._rec["torque_timed_s"] = [float(plan.duration_s), float(fast.duration_s)]
        return dataclasses.replace(plan, duration_s=fast.duration_s, trajectory=fast)

    def _torque_ok(self, Q: np.ndarray, QD: np.ndarray, QDD: np.ndarray) -> bool:
        """Whether the arm's own model asks at most ``_tau_correct`` of each motor along the sampled (K, 6) motion, at
        every other sample (the sum's acceleration is piecewise a cubic: the 20% under the motors' peak is the margin)."""
        lim = self._tau_correct
        assert lim is not None
        f = self.inverse_dynamics
        return bool(np.all(np.abs(np.array([f(q, qd, qdd) for q, qd, qdd in zip(Q[::2], QD[::2], QDD[::2])])) <= lim))

    def _decide(self, t_s: float, samples: Sequence[Any], q: np.ndarray, est: Estimate | Refusal | None = None,
                estimate_s: float = 0.0,
                estimate_cpu_s: float = 0.0) -> None:
        """Stage A: estimate, then contact-ready planning; charged the decision budget."""
        self._enter(Stage.A, t_s)
        budget = self.cfg.agent.decision_budget_s
        tm = self._rec["timings_ms"]
        w0, c0 = time.perf_counter(), time.thread_time()
        if est is None:
            est = self.estimator.estimate(samples)
        w1 = time.perf_counter()
        # an estimate made before this call (the tracking agent's) counts in the decision's wall and CPU time alike
        w0 -= estimate_s
        c0 -= estimate_cpu_s
        tm["estimate"] = 1e3 * (w1 - w0)
        if not est.ok:
            tm["decision_total"] = tm["estimate"]
            self._fail(t_s, q, "no_strike:" + est.reason, est.detail)
            return
        self._est = est
        self._rec["p_s_est_m"] = [float(x) for x in est.p_s_m]
        self._rec["t_s_est_s"] = float(est.t_s)
        self._rec["v0_est_m_s"] = [float(x) for x in est.v0_m_s]
        t_go = t_s + budget
        self._a_work_s, self._a_plans, self._a_cut = self.cfg.agent.decision_base_cost_s, 0, None
        self._a_bases.clear()
        self._a_times = [0.0, 0.0, 0.0]
        tm.pop("aim_search", None)  # this decision's aim planner (a replan's decision afresh)
        out = self._plan_with_aim(q, est, float(est.t_s) - t_go)
        self._rec["stage_a_plans"] = self._a_plans
        self._rec["stage_a_work_ms"] = 1e3 * self._a_work_s  # the guard's count (deterministic), beside the CPU measured
        if self._a_cut is not None:
            self._rec["stage_a_cut"] = self._a_cut
        w2 = time.perf_counter()
        plan: ContactReadyOutcome | _LatePlan = out
        # every plan's steps, summed (a late fallback's decision makes up to decision_max_plans)
        tm["ik"], tm["ompl"], tm["timing"] = (1e3 * x for x in self._a_times)
        tm["plan"] = 1e3 * (w2 - w1)
        tm["decision_total"] = 1e3 * (w2 - w0)
        # the thread's CPU time beside the wall time: on a shared machine the wall time also counts waiting for a core
        tm["decision_total_cpu"] = 1e3 * (time.thread_time() - c0)
        self._rec["charged_ms"]["A"] = 1e3 * budget
        if (w2 - w0) > budget:
            self._rec["over_budget"] = True
        if plan.kind == "too_late" and self.tracks and self._tau_correct is not None:
            plan = self._torque_timed(plan)
        if plan.kind == "too_late" and not self._late(plan, float(est.t_s) - t_go, min(
                self.cfg.agent.tracking_arrival_margin_s, self._last_resort_margin_s or np.inf)):
            # the tracking agent fixes its strike late from the latest estimate: it needs the arm in place
            # only tracking_arrival_margin_s before the ball, not the planner's arrival margin
            plan = _LatePlan(plan.trajectory, plan.trajectory.q_end, plan.duration_s, plan.hand)
        if plan.kind == "plan_failed" and self.tracks and self._replans < 3 and float(est.t_s) - t_s > self.cfg.agent.decide_latest_s:
            # the tracking agent has time: a planner that ran out of its work (or time) tries again at the next sample
            self._replans += 1
            self._rec["replans"] = self._replans
            self._est = None
            self.stage_name = Stage.WAIT
            # the failed attempt's counted work is spent on the clock, never less than the budget (no clock read)
            self._t_next_decision = t_s + max(self._a_work_s, budget)
            return
        if plan.kind != "ok":
            no = plan.refusal  # the one refusal type (errors.Refusal): reason = unreachable / plan_failed / too_late
            self._fail(t_s, q, no.reason, no.detail)
            return
        self._plan = plan
        self._hand = getattr(plan, "hand", self._hand)
        self._rec["hand"] = str(self._hand)
        self._t_go = t_go
        self._rec["trajectory_s"] = float(plan.duration_s)
        self._q_goal = np.asarray(plan.q_goal_rad, float).copy()
        self._p_target = np.asarray(est.p_s_m, float).copy()
        self._t_next_correction = t_go

    def _plan_with_aim(self, q: np.ndarray, est: Estimate, t_budget_s: float) -> ContactReadyOutcome:
        """Stage A's plan: to the pre-strike pose at p_s, turned by the aim planner's orientation for the target.

        With an orientation-aiming strike planner the hand is stage A's first choice for p_s
        (:func:`ttrobot.planning.hands.hand_order`) and the actions are searched for it (a backhand's as the
        forehand strike it mirrors), each orientation (the hand's base rotation turned by the action's offset)
        tried through IK and the planning scene (:meth:`ContactReadyPlanner.plan` with ``hand`` and its
        rotation), best first, until one is reachable; the first plan that is not ``unreachable`` is the answer.
        Otherwise (the paper's forest, no target, or no aimed orientation reachable) the contact-ready
        planner's own choice of hand at its base pre-strike rotation. Under the whole-table launcher
        (``ContactReadyPlanner.hand_by_time``), a first hand that cannot arrive in time (not even by the tracking
        agent's arrival margin) gives way to the fallbacks of :meth:`_late_fallback`; when none is in time either, the
        fastest move tried is the answer if it arrives by ``[agent] whole_table_last_resort_margin_s`` (the last resort).
        """

        first, second = hand_order(self.cfg, np.asarray(est.p_s_m, float))
        w0 = self._a_work_s
        plan = self._plan_hand(q, est, t_budget_s, first)
        self._a_hand_work_s = self._a_work_s - w0  # what the other hand's aim search and plans will cost, counted
        if self._late(plan, t_budget_s) and getattr(self.contact_ready, "hand_by_time", False):
            # the first hand's aimed move cannot arrive in time (the whole-table launcher): an aimed face can cost
            # ~0.1 s of wrist turn, and the other hand's move may be shorter; the first of these in time is taken
            keep = self._snapshot(plan)
            self._a_fastest = None
            self._note_late(plan, None, False)
            got = self._late_fallback(q, est, t_budget_s, first, second)
            if got is not None:
                return got
            plan = self._restore(keep)
            lr, fast = self._last_resort_margin_s, self._a_fastest
            if lr > 0.0 and fast is not None and not self._late(fast[1][0], t_budget_s, lr):
                # no move arrives by the tracking margin: the fastest tried, when it arrives by the last resort's (the
                # strike velocity is fixed 51 ms before the ball; a refused ball is lost for sure). Measured: README
                plan = self._restore(fast[1])
                self._rec["late_fallback"] = "last resort" + ("" if fast[2] is None else f": {fast[2]}")
                if fast[3]:
                    self._blade_pinned = True
        elif self._rec.get("aim_tries") == -1 and plan.kind != "unreachable" and self.target is not None \
                and getattr(self.contact_ready, "hand_by_time", False):
            # no aimed face of the first hand is reachable here (near its reach, e.g. a forehand at y ~0.45 m): it
            # would strike at its base pose, wherever that sends the ball; the other hand's aimed face, when reachable
            # and in time, aims (the whole-table launcher: measured, README "The whole table")
            keep = self._snapshot(plan)
            other = plan if self._spent(self._a_hand_work_s) else \
                self._plan_hand(q, est, t_budget_s, second, fixed_hand=True, base_fallback=False)
            if other is not plan and self._rec.get("aim_tries", -1) > 0 and self._in_time(other, t_budget_s):
                self._rec["unreachable_fallback"] = "other hand"
                return other
            plan = self._restore(keep)
        return plan

    def _late_fallback(self, q: np.ndarray, est: Estimate, t_budget_s: float, first: Hand,
                       second: Hand) -> ContactReadyOutcome | None:
        """Stage A's fallbacks when the first hand's aimed move is too late (the whole-table launcher): the first of
        them in time, in this order of preference -- the first hand's base pose, the other hand's aimed face, its base
        pose, then the base poses with the blade at p_s itself (not where the ball meets the face: for a fast low ball
        rising at the window's floor that point is lower, a longer move; measured: README "The whole table") -- or None.

        The cheap ones are planned first: a base pose is one plan (~0.5 ms of CPU), an aimed face an aim search too
        (~2 ms). So the other hand's aimed face is searched for right after its base pose proves in time (the face
        preferred, the base pose kept for when it is not), else only last: its base pose late, its aimed face is
        rarely in time (a face differs from the base pose by up to ~0.02 s of move, measured). Without an aiming
        strike planner the other hand's "aimed" move is its base pose."""
        aiming = self.aimer is not None and self.target is not None
        cands = [(first, False, "base pose", False),
                 (second, not aiming, "other hand, base pose" if aiming else "other hand", False),
                 (first, False, "base pose at p_s", True), (second, False, "other hand, base pose at p_s", True)]
        searched = not aiming
        for hand, aimed, label, at_p_s in cands:
            if (at_p_s and self._advance_s < 0.0) or self._spent():
                break
            if not aimed and (hand, at_p_s) in self._a_bases:
                continue  # the same plan again
            other = self._plan_hand(q, est, t_budget_s, hand, fixed_hand=True, aimed=aimed, at_p_s=at_p_s)
            if not self._in_time(other, t_budget_s):
                self._note_late(other, label, at_p_s)
                continue
            if not searched and hand is second and not at_p_s:
                searched = True
                base = self._snapshot(other)
                face = self._other_face(q, est, t_budget_s, second)
                if face is not None:
                    return face
                other = self._restore(base)
            self._rec["late_fallback"] = label
            if at_p_s:
                self._blade_pinned = True  # the corrections keep the blade at p_s too
            return other
        return None if searched else self._other_face(q, est, t_budget_s, second)

    def _other_face(self, q: np.ndarray, est: Estimate, t_budget_s: float, hand: Hand) -> ContactReadyOutcome | None:
        """The late fallback's aimed face of ``hand`` (its base pose is planned on its own): the plan when in time. Not
        begun when the first hand's search and plans (their counted work) would not fit before stage A's guard."""
        if self._spent(self._a_hand_work_s):
            return None
        face = self._plan_hand(q, est, t_budget_s, hand, fixed_hand=True, base_fallback=False)
        if not self._in_time(face, t_budget_s):
            self._note_late(face, "other hand", False)
            return None
        self._rec["late_fallback"] = "other hand"
        return face

    def _snapshot(self, plan: ContactReadyOutcome) -> tuple[ContactReadyOutcome, Any, Any, dict[str, Any]]:
        """Stage A's choice so far (the plan, its aim offset and rotation, the record), to fall back on."""
        return plan, self._offset, self._rotation, dict(self._rec)

    def _restore(self, keep: tuple[ContactReadyOutcome, Any, Any, dict[str, Any]]) -> ContactReadyOutcome:
        """Back to a :meth:`_snapshot`: its plan."""
        plan, self._offset, self._rotation, rec = keep
        self._rec.clear()
        self._rec.update(rec)
        return plan

    def _in_time(self, plan: ContactReadyOutcome, t_budget_s: float) -> bool:
        """A fallback's plan that arrives in time for this agent (:meth:`_late`)."""
        return plan.kind == "ok" or (plan.kind == "too_late" and not self._late(plan, t_budget_s))

    def _late(self, plan: ContactReadyOutcome, t_budget_s: float, margin_s: float | None = None) -> bool:
        """Too late for this agent: the planner's arrival margin, or the tracking agent's (smaller) one when it tracks
        (``margin_s``: another one, the last resort's)."""
        if plan.kind != "too_late":
            return False
        m = self.cfg.agent.tracking_arrival_margin_s if margin_s is None else margin_s
        return not (self.tracks and plan.duration_s <= t_budget_s - m)

    @property
    def _last_resort_margin_s(self) -> float:
        """``[agent] whole_table_last_resort_margin_s`` under the whole-table launcher (0: off; always off otherwise), never
        less than the time before the ball at which the strike velocity is fixed (:meth:`_t_aim`)."""
        ag = self.cfg.agent
        if self.cfg.launcher.mode != "whole_table" or ag.whole_table_last_resort_margin_s <= 0.0:
            return 0.0
        return max(float(ag.whole_table_last_resort_margin_s),
                   self.cfg.control.strike_lead_s + ag.strike_budget_s + ag.aim_margin_s)

    def _note_late(self, plan: ContactReadyOutcome, label: str | None, at_p_s: bool) -> None:
        """Stage A: keep the fastest too-late move tried so far (its snapshot), for the last resort."""
        if plan.kind == "too_late" and (self._a_fastest is None or plan.duration_s < self._a_fastest[0]):
            self._a_fastest = (float(plan.duration_s), self._snapshot(plan), label, at_p_s)

    def _spent(self, need_s: float = 0.0) -> bool:
        """Stage A tries no further candidate (aimed face or fallback): ``decision_max_plans`` plans are made (the count
        cap, with ``decision_aim_tries`` faces per hand), or ``decision_deadline_share`` of the decision budget is spent
        by the counted work (``_a_work_s``: ``decision_base_cost_s`` for the estimate and the decision's own work, then
        ``decision_plan_cost_s`` per contact-ready plan and ``decision_aim_cost_s`` per aim search or further face
        drawn, each from that unit's CPU measured in play: paper.toml's notes). Counted, not timed: the same inputs give the
        same decision on any machine and load (the measured CPU and wall times stay in the record, ``over_budget`` too).
        The best plan so far is then the answer. ``need_s``: the candidate's own counted work, which must fit before the
        guard too (the other hand's search and plans: the first hand's)."""
        ag = self.cfg.agent
        if self._a_plans >= ag.decision_max_plans:
            self._a_cut = "plans"
        elif self._a_work_s + need_s > ag.decision_deadline_share * ag.decision_budget_s:
            self._a_cut = "work"
        else:
            return False
        return True

    def _cr_plan(self, q: np.ndarray, p: np.ndarray, t_budget_s: float, **kw: Any) -> ContactReadyOutcome:
        """One contact-ready plan of stage A, counted (``stage_a_plans`` in the record) and charged
        (``decision_plan_cost_s``; a plan whose planner ran out of its work or time: ``planning.planning_time_s``,
        the most it may take)."""
        self._a_plans += 1
        out = self.contact_ready.plan(q, p, t_budget_s, **kw)
        st, at = getattr(out, "times", None), self._a_times  # (a test's stand-in may give none)
        if st is not None:
            at[0] += st.ik_s
            at[1] += st.plan_s
            at[2] += st.timing_s
        ran_out = out.kind == "plan_failed" and getattr(out, "reason", "") == "timeout"
        self._a_work_s += self.cfg.planning.planning_time_s if ran_out else self.cfg.agent.decision_plan_cost_s
        return out

    def _plan_hand(self, q: np.ndarray, est: Estimate, t_budget_s: float, hand: Hand, *, fixed_hand: bool = False,
                   aimed: bool = True, at_p_s: bool = False, base_fallback: bool = True) -> ContactReadyOutcome:
        """:meth:`_plan_with_aim` for one hand first (``fixed_hand``: that hand only, its base pose as the fallback;
        ``aimed`` False: that hand's base pose at once, omega then chosen for it at stage C; ``at_p_s``: the blade at
        p_s itself, :meth:`_blade`; ``base_fallback`` False: no base pose when no aimed face is reachable, the caller
        plans it on its own, an ``unreachable`` answer instead)."""
        from ttrobot.planning.kinematics import offset_rotation  # noqa: PLC0415

        self._offset = None
        self._rotation = None
        aimer = self.aimer if self.target is not None else None
        aims_orientation = aimer is not None

        def p_base() -> np.ndarray:  # the base pose's blade point, made only when that pose is planned (~0.1 ms in play)
            return self._blade(est, None, hand, at_p_s=at_p_s)

        base_kw: dict[str, Any] = {"hand": hand} if fixed_hand else {}  # else the contact-ready planner's choice
        if not aimed:
            self._a_bases.add((hand, at_p_s))
            plan = self._cr_plan(q, p_base(), t_budget_s, hand=hand)
            return self._at_base(plan) if aims_orientation else plan
        if aimer is None:
            return self._cr_plan(q, p_base(), t_budget_s, **base_kw)
        tm = self._rec["timings_ms"]
        w0 = time.perf_counter()
        aims = aimer.aims(est.v0_m_s, est.p_s_m, self.target, k=self.cfg.agent.decision_aim_tries, hand=hand,
                          **self._strike_kw(est))
        # measured, recorded only: every search of the decision and every face drawn from it (each face's refinement
        # runs as it is drawn, below)
        tm["aim_search"] = tm.get("aim_search", 0.0) + 1e3 * (time.perf_counter() - w0)
        self._a_work_s += self.cfg.agent.decision_aim_cost_s  # counted: the search (its coarse pass, the first face)
        if isinstance(aims, Refusal):
            if not base_fallback:
                return _no_face(aims.detail)
            return self._cr_plan(q, p_base(), t_budget_s, **base_kw)
        R_base = self.contact_ready.rotations[hand]
        last: ContactReadyOutcome | None = None
        for i, a in enumerate(_timed(aims, tm, "aim_search")):
            if i > 0:  # a further face (decision_aim_tries > 1): its own refinement, charged as a search (errs early)
                self._a_work_s += self.cfg.agent.decision_aim_cost_s
            if last is not None and self._spent():
                return last  # the last face's refusal (unreachable): no further face, nor the base pose
            R = offset_rotation(R_base, a.yaw_rad, a.tilt_rad)
            plan = last = self._cr_plan(q, self._blade(est, R, hand, at_p_s=at_p_s), t_budget_s, hand=hand, rotation=R)
            if plan.kind != "unreachable":
                self._offset, self._rotation = a.offset, R
                self._rec["aim_offset_rad"] = [float(a.yaw_rad), float(a.tilt_rad)]
                self._rec["aim_tries"] = i + 1
                self._rec["aim_predicted_pL_m"] = [float(x) for x in a.predicted_pL_m]
                return plan
        # no aimed orientation is reachable here: a hand's base pose (omega then chosen for it at stage C)
        if last is not None and (self._spent() or not base_fallback):
            return last
        if not base_fallback:
            return _no_face("the aim planner yielded no face")
        if fixed_hand:
            self._a_bases.add((hand, at_p_s))
        return self._at_base(self._cr_plan(q, p_base(), t_budget_s, **base_kw))

    def _at_base(self, plan: ContactReadyOutcome) -> ContactReadyOutcome:
        """``plan`` at a hand's base pose: when it is not unreachable, the aim's offset is (0, 0) (omega chosen for that
        pose at stage C)."""
        if plan.kind != "unreachable":
            self._offset = (0.0, 0.0)
            self._rec["aim_offset_rad"] = [0.0, 0.0]
            self._rec["aim_tries"] = -1
        return plan

    def _reaim(self, est: Estimate) -> tuple[tuple[float, float], np.ndarray] | None:
        """Tracking, stage B: another orientation for the target when the latest estimate of the ball at the plane
        makes the held one miss (its best omega lands over ``_REAIM_MISS_M`` from the target, by the landing model,
        at the correction before) and the search's best lands ``_REAIM_GAIN_M`` nearer; None: keep the held one.

        Only for a strike planner that takes the ball at the plane (a spinning world): there the spin that decides
        the rebound is known only after the bounce, long after stage A chose the orientation; in the paper's world
        the ball at the plane is known from the first samples and stage A's choice stands.
        """
        sp = self.aimer
        miss, self._reaim_miss = self._reaim_miss, None  # a check's miss is this correction's to search for, or dropped
        if sp is None or self._offset is None or self.target is None or not getattr(sp, "uses_ball_at_plane", False) \
                or self._rec.get("reaims_refused", 0) >= _REAIM_TRIES:
            return None
        if self._reaim_ready is not None:
            return None  # the search's orientation is this correction's to move to
        ball = self._strike_kw(est)
        if miss is None:  # the held orientation's check; a miss makes the next correction search (one or the other per
            # correction: both in one put its CPU p99 over the correction's budget)
            held = sp.try_aim(est.v0_m_s, est.p_s_m, self.target, offset=self._offset, hand=self._hand, **ball)
            if not isinstance(held, Refusal):
                m = float(np.linalg.norm(held.predicted_pL_m - self.target))
                self._reaim_miss = m if m > _REAIM_MISS_M else None
            return None
        from ttrobot.planning.kinematics import offset_rotation  # noqa: PLC0415

        aims = sp.aims(est.v0_m_s, est.p_s_m, self.target, k=1, hand=self._hand, **ball)
        best = None if isinstance(aims, Refusal) else next(aims, None)
        if best is None or float(np.linalg.norm(best.predicted_pL_m - self.target)) > miss - _REAIM_GAIN_M:
            return None
        return best.offset, offset_rotation(self.contact_ready.rotations[self._hand], best.yaw_rad, best.tilt_rad)

    def _strike_kw(self, est: Estimate) -> dict[str, Any]:
        """The strike planner's keywords beyond (v0, p_s, target): the ball at the plane (:meth:`_ball_at_plane`) and,
        for the aim planner, the first camera sample its physics prior flies from (the estimate's ``p0_m``)."""
        kw = self._ball_at_plane(est)
        if self.aimer is not None:
            kw["p0_m"] = getattr(est, "p0_m", None)
            # the prior's incoming ball where its flight from p0 never reaches the plane (incoming_velocity)
            kw.setdefault("v_s_m_s", getattr(est, "v_s_m_s", None))
        return kw

    def _ball_at_plane(self, est: Estimate) -> dict[str, Any]:
        """The estimate's incoming velocity and spin at the plane, for a strike planner that takes them (the aim
        planner's ``spin`` features); nothing for one that does not (the paper's forest, the ``base`` features)."""
        if not getattr(self.strike_planner, "uses_ball_at_plane", False):
            return {}
        return {"v_s_m_s": getattr(est, "v_s_m_s", None), "w_s_rad_s": getattr(est, "w_s_rad_s", None)}

    def _aim(self, t_s: float, q: np.ndarray) -> None:
        """Stage C: the striking velocity planner, then the strike schedule; charged the strike budget."""
        self._enter(Stage.C, t_s)
        est, plan, tm = self._est, self._plan, self._rec["timings_ms"]
        assert est is not None and plan is not None  # stage C follows a decision
        budget = self.cfg.agent.strike_budget_s
        w0, c0 = time.perf_counter(), time.thread_time()
        ball = self._ball_at_plane(est)
        if ball:  # what the strike planner was given at stage C (for looking at a strike afterwards)
            self._rec["strike_inputs"] = {"v0_m_s": [float(x) for x in est.v0_m_s], "p_s_m": [float(x) for x in est.p_s_m],
                                          **{k: None if v is None else [float(x) for x in v] for k, v in ball.items()}}
        if self.target is None:
            omega: Any = np.zeros(3)
        elif self._offset is not None and self.aimer is not None:  # stage A's orientation held; omega for the latest estimate
            omega = self.aimer.try_plan(est.v0_m_s, est.p_s_m, self.target, offset=self._offset, hand=self._hand,
                                       **self._strike_kw(est))
        else:
            omega = self.strike_planner.try_plan(est.v0_m_s, est.p_s_m, self.target, hand=self._hand, **self._strike_kw(est))
        w1 = time.perf_counter()
        tm["strike_velocity"] = 1e3 * (w1 - w0)
        # its thread's CPU time too: the wall time above also counts waiting for a core on a shared machine (measured
        # under a load of ~3 on 2 cores: a p99 of 5.6 ms wall where the CPU's was under 1)
        tm["strike_velocity_cpu"] = 1e3 * (time.thread_time() - c0)
        tm["decision_total"] = tm.get("decision_total", 0.0) + tm["strike_velocity"]
        tm["decision_total_cpu"] = tm.get("decision_total_cpu", 0.0) + tm["strike_velocity_cpu"]
        self._rec["charged_ms"]["C"] = 1e3 * budget
        if (w1 - w0) > budget:
            self._rec["over_budget"] = True
        if not isinstance(omega, np.ndarray):
            self._fail(t_s, q, "no_strike_velocity:" + str(getattr(omega, "reason", "")), str(getattr(omega, "detail", "")))
            return
        q_goal = plan.q_goal_rad if self._q_goal is None else self._q_goal
        sched = self.hitting.schedule(q_goal, omega, float(est.t_s))
        if isinstance(sched, Refusal):
            self._fail(t_s, q, "no_strike:" + str(getattr(sched, "reason", "")), str(getattr(sched, "detail", "")))
            return
        self._rec["omega_rad_s"] = [float(x) for x in sched.omega_rad_s]
        self._t_strike_ready = t_s + budget
        if self._t_strike_ready > sched.t_trigger_s:
            self._rec["over_budget"] = True  # the swing would start late: recorded, the strike goes on
        # until the strike budget has passed, the tracker holds the contact-ready pose
        self._tracker = self._track(_Hold(q_goal), t_s)

    def _go_back(self, t_s: float, q: np.ndarray) -> None:
        """After the strike: plan and track back to the ready pose (no ball to meet: no deadline)."""
        self._enter(Stage.RETURN, t_s)
        out = self.contact_ready.plan_to_configuration(q, self.q_ready)
        if out.kind != "ok":
            self._tracker = self._track(_Hold(np.asarray(q, float).copy()), t_s)
            self._rec["return_failure"] = f"{out.kind}: {getattr(out, 'detail', '')}"
            self.stage_name = Stage.SAFE
            return
        self._tracker = self._track(out.trajectory, t_s)


_HandlerFn = Callable[[Agent, float, Sequence[Any], np.ndarray], None]
_HANDLERS: dict[Stage, _HandlerFn] = {
    Stage.WAIT: Agent._on_wait, Stage.A: Agent._on_a, Stage.B: Agent._on_b, Stage.C: Agent._on_c,
    Stage.D: Agent._on_d, Stage.RETURN: Agent._on_return, Stage.SAFE: Agent._on_safe,
}
"""Each stage's handler; a handler may move the agent on, and the next stage's runs in the same step."""
_ORDER = {st: i for i, st in enumerate(Stage)}
"""Fig. 7's order (wait, A, B, C, D, return, safe): a step falls through forwards only."""
_LOUD: tuple[float, Any, bool] = (-math.inf, None, True)
""":attr:`Agent.quiet` when the next tick must call :meth:`Agent.control`."""
_STRIKING = frozenset({Stage.C, Stage.D})
"""The stages whose torques are the hitting controller's once the strike budget has passed (a set: one hash, not two
enum look-ups, a tick)."""


def build_estimator(cfg: Config, models_dir: Path, name: str, *, use_residual: bool) -> StrikePointEstimator:
    """The striking point estimator ``name`` (``paper`` or ``tracking``), with the residual in MODELS/residual if asked."""
    from ttrobot.errors import InputError  # noqa: PLC0415
    from ttrobot.estimation.ekf import SpinEKF  # noqa: PLC0415
    from ttrobot.estimation.estimator import StrikePointEstimator  # noqa: PLC0415
    from ttrobot.estimation.model import load_mlp  # noqa: PLC0415
    from ttrobot.estimation.tracking import TrackingEstimator  # noqa: PLC0415

    if name == "paper":
        if use_residual:
            return StrikePointEstimator.load(Path(models_dir) / RESIDUAL_DIR, cfg)
        return StrikePointEstimator.prior_only(cfg)
    if name == "tracking":
        if use_residual:
            mlp, card = load_mlp(Path(models_dir) / RESIDUAL_DIR, cfg.world_hash())
            return TrackingEstimator(cfg, mlp, card=card)  # the batch fit: the residual corrects its pre-bounce flight
        return SpinEKF(cfg)
    raise InputError(f"estimator {name!r} is not one of 'paper', 'tracking'")


def model_condition_notes(cfg: Config, card: dict[str, Any], label: str) -> list[str]:
    """``label: camera.noise_std_m: 0.0 -> 0.002``-style notes where a model's card records other conditions."""
    from ttrobot.config import conditions_difference  # noqa: PLC0415

    return [f"{label} model made under {d}" for d in conditions_difference(card.get("conditions"), cfg)]


class Player:
    """One world and one agent, built once, playing throws by seed (used by evaluate, demo, Fig. 7).

    Args:
        cfg: the config.
        models_dir: folder holding ``residual/`` and ``strike/`` (see :func:`check_models`).
        use_residual: False plays with the physics prior alone (the paper's ablation).
        gui: open PyBullet's window.
    """

    def __init__(self, cfg: Config, models_dir: Path, *, use_residual: bool = True, gui: bool = False,
                 estimator: str | None = None) -> None:
        from ttrobot.planning.contact_ready import ContactReadyPlanner  # noqa: PLC0415
        from ttrobot.sim.world import World  # noqa: PLC0415
        from ttrobot.strike.planner import StrikeVelocityPlanner  # noqa: PLC0415

        self.estimator_name = estimator or cfg.agent.estimator
        need_residual = use_residual and (self.estimator_name == "paper" or cfg.agent.tracking_residual)
        check_models(cfg, Path(models_dir), use_residual=need_residual)
        self.cfg = cfg
        est = build_estimator(cfg, Path(models_dir), self.estimator_name, use_residual=need_residual)
        strike: Any
        if cfg.strike.planner == "aim":
            from ttrobot.strike.aim import AimPlanner  # noqa: PLC0415

            strike = AimPlanner.load(Path(models_dir) / AIM_DIR, cfg)
        else:
            strike = StrikeVelocityPlanner.load(Path(models_dir) / STRIKE_DIR, cfg)
        self.condition_notes = sorted(set(model_condition_notes(cfg, getattr(est, "card", {}), "residual")
                                          + model_condition_notes(cfg, getattr(strike, "card", {}), "strike")))
        """What differs between the camera/launcher the models were made under and this config's."""
        self.world = World(cfg, with_arm=True, gui=gui)
        assert self.world.arm is not None
        arm = self.world.arm
        self.agent = Agent(cfg, est, ContactReadyPlanner(cfg, dynamics=arm.inverse_dynamics), strike, arm.inverse_dynamics)
        self.agent.warm_up()

    def target_for(self, seed: int) -> np.ndarray:
        """The landing target of episode ``seed``: uniform over the target region of the opponent's half."""
        from ttrobot.rng import episode_streams  # noqa: PLC0415
        from ttrobot.strike.targets import target_region  # noqa: PLC0415

        return target_region(self.cfg).sample(episode_streams(seed)[2], 1)[0]

    def play(self, seed: int, **kw: Any) -> Any:
        from ttrobot.episode import run_episode  # noqa: PLC0415

        return run_episode(self.cfg, self.world, self.agent, seed, q_start_rad=ready_pose(self.cfg),
                           target_pL_m=self.target_for(seed), **kw)

    def close(self) -> None:
        self.world.close()
