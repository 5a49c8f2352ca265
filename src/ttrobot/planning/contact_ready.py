"""The contact-ready module (paper III-B): IK to the pre-strike pose at p_s, RRT-Connect, a timed trajectory.

The agent calls :meth:`ContactReadyPlanner.plan` once per ball with the joint encoders' reading
and the predicted striking point; it answers with one of four typed results and never raises:

* :class:`PlanResult` -- a collision-free trajectory that arrives in time, with the wall time of
  each step (IK, planning, timing);
* :class:`Unreachable` -- no joint configuration puts the paddle at ``p_s`` with either hand's pre-strike
  orientation (forehand or backhand, :mod:`ttrobot.planning.hands`); the reason says why: out of reach,
  joint limits, every branch in collision, bad input;
* :class:`PlanFailed` -- the planner found no path (or the arm is not in a valid configuration now);
* :class:`TooLate` -- a path exists but even its fastest timing arrives after the ball (minus the
  configured margin); said before the arm moves.

Each of the three failures gives the control loop's one typed "no", :class:`ttrobot.errors.Refusal`
(``reason`` its ``kind``, ``detail`` what exactly), through its ``refusal`` property: what the agent records.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from ttrobot.config import Config
from ttrobot.errors import Refusal
from ttrobot.planning.collision import ArmCollisionModel
from ttrobot.planning.hands import Hand, hand_order, hand_rotation
from ttrobot.planning.kinematics import ArmKinematics, IKSolution, IKUnreachable
from ttrobot.planning.planner import JointPlanner, PlannerOutput, path_length
from ttrobot.planning.timing import (
    InverseDynamicsModel,
    Trajectory,
    duration_bounds,
    time_parameterize,
    time_parameterize_torque,
)


@dataclass(frozen=True)
class StepTimes:
    """Wall time (s) of each step of one call of :meth:`ContactReadyPlanner.plan`."""

    ik_s: float = 0.0
    plan_s: float = 0.0
    timing_s: float = 0.0

    @property
    def total_s(self) -> float:
        return self.ik_s + self.plan_s + self.timing_s


@dataclass(frozen=True)
class PlanResult:
    """A trajectory that brings the paddle to ``p_s`` with the pre-strike orientation in time."""

    trajectory: Trajectory
    q_goal_rad: np.ndarray
    path_rad: np.ndarray
    """The simplified collision-free waypoints (M, 6) the trajectory follows exactly."""
    planner: PlannerOutput
    ik: IKSolution | None
    """The IK branch chosen (None for a plan to a given configuration, e.g. back to the ready pose)."""
    times: StepTimes
    budget_s: float
    """Time the trajectory had (the ball's arrival minus the margin)."""
    hand: Hand = Hand.FOREHAND
    """The pre-strike pose planned to (:mod:`ttrobot.planning.hands`)."""
    kind: Literal["ok"] = field(default="ok", init=False)

    @property
    def duration_s(self) -> float:
        return self.trajectory.duration_s

    @property
    def path_length_rad(self) -> float:
        return path_length(self.path_rad)


@dataclass(frozen=True)
class Unreachable:
    reason: str
    """``out_of_reach``, ``too_close``, ``joint_limits``, ``collision``, ``ik_residual`` or ``bad_input``."""
    detail: str
    times: StepTimes
    kind: Literal["unreachable"] = field(default="unreachable", init=False)

    @property
    def refusal(self) -> Refusal:
        """This failure as the control loop's one "no": ``Refusal(kind, "reason detail")``."""
        return Refusal(self.kind, f"{self.reason} {self.detail}".strip())


@dataclass(frozen=True)
class PlanFailed:
    reason: str
    """``timeout`` (no path within the planning time), ``failed`` (the planner gave up otherwise) or
    ``invalid_start`` (the arm is in collision now)."""
    detail: str
    times: StepTimes
    kind: Literal["plan_failed"] = field(default="plan_failed", init=False)

    @property
    def refusal(self) -> Refusal:
        """This failure as the control loop's one "no": ``Refusal(kind, "reason detail")``."""
        return Refusal(self.kind, f"{self.reason} {self.detail}".strip())


@dataclass(frozen=True)
class TooLate:
    duration_s: float
    """The fastest trajectory's duration."""
    budget_s: float
    """What was available: the ball's arrival minus the margin."""
    trajectory: Trajectory
    times: StepTimes
    hand: Hand = Hand.FOREHAND
    kind: Literal["too_late"] = field(default="too_late", init=False)

    @property
    def refusal(self) -> Refusal:
        """This failure as the control loop's one "no": ``Refusal("too_late", the durations)``."""
        return Refusal(self.kind, f"fastest trajectory {self.duration_s:.3f} s > {self.budget_s:.3f} s available")


ContactReadyOutcome = PlanResult | Unreachable | PlanFailed | TooLate


def _compiled(dynamics: InverseDynamicsModel | None, cfg: Config) -> InverseDynamicsModel | None:
    """``dynamics`` as the compiled model of the same arm when it is an arm's bound ``inverse_dynamics``
    (:meth:`ttrobot.planning.dynamics.ChainModel.of`), else itself."""
    from ttrobot.planning.dynamics import ChainModel  # noqa: PLC0415

    return ChainModel.of(dynamics, cfg.sim.gravity_m_s2)  # type: ignore[no-any-return]


class ContactReadyPlanner:
    """IK + OMPL planning + time parameterisation, from the current joints to the pre-strike pose at p_s.

    Args:
        cfg: the config (``[arm]`` geometry and motors, ``[planning]``).
        planner: an OMPL planner name, overriding ``cfg.planning.planner``.
        collision: a collision model to share (built from ``cfg`` if omitted).
        dynamics: the arm's model of itself (``ArmHandle.inverse_dynamics``). Under the whole-table launcher with
            ``[planning] whole_table_torque_share`` > 0 the moves are then timed by their torques
            (:func:`ttrobot.planning.timing.time_parameterize_torque`); otherwise by the fixed acceleration limits.
    """

    def __init__(self, cfg: Config, *, planner: str | None = None, collision: ArmCollisionModel | None = None,
                 dynamics: InverseDynamicsModel | None = None) -> None:
        pc = cfg.planning
        self.cfg = cfg
        self.collision = collision or ArmCollisionModel(cfg, pc.collision_margin_m, pc.collision_step_m)
        self.kin: ArmKinematics = self.collision.kin
        self._scene = self.collision.scene_args
        self.rotations = {h: hand_rotation(cfg, h) for h in Hand}
        """Each hand's pre-strike rotation (world<-paddle)."""
        self.R_pre = self.rotations[Hand.FOREHAND]
        # the straight motion first (the answer any planner's shortcut path would give when it is free)
        self.joint_planner = JointPlanner(self.collision, self.kin.lower_rad, self.kin.upper_rad,
                                          planner or pc.planner, range_rad=pc.range_rad, try_direct=True,
                                          max_states=pc.max_states_checked)
        self.v_max = cfg.arm.max_velocity_rad_s * pc.velocity_scale
        self.a_max = np.asarray(pc.acceleration_limit_rad_s2, float)
        whole = cfg.launcher.mode == "whole_table"
        self.dynamics = _compiled(dynamics, cfg) if whole and pc.whole_table_torque_share > 0.0 else None
        """The model the moves are timed with (None: the fixed limits ``a_max``): the arm's own, compiled when it is
        Bullet's (:class:`ttrobot.planning.dynamics.ChainModel`, its torques to rounding in one call a segment)."""
        self.tau_limit = cfg.arm.max_torque_n_m * pc.whole_table_torque_share
        self.a_cap = np.asarray(pc.whole_table_acceleration_cap_rad_s2, float)
        self.friction = cfg.arm.damping_n_m_s
        self.hand_by_time = whole and pc.whole_table_hand_by_time
        """Too late with the first hand: try the other (the whole-table launcher only)."""

    @property
    def a_correct(self) -> np.ndarray:
        """The acceleration limit a correction's sum with the moving trajectory keeps (the tracking agent's)."""
        return self.a_max * 1.3 if self.dynamics is None else self.a_cap

    def time_path(self, path: np.ndarray, budget_s: float = -1.0) -> Trajectory:
        """The timing of ``path`` (M, 6) by the fixed limits when it takes at most ``budget_s``, else the fastest:
        by its torques (``dynamics``; never slower). The default budget asks for the fastest."""
        fixed = time_parameterize(path, self.v_max, self.a_max)
        if self.dynamics is None or fixed.duration_s <= budget_s:
            return fixed
        return time_parameterize_torque(path, self.v_max, self.a_max, self.dynamics, self.tau_limit, self.a_cap,
                                        self.friction)

    def duration_bounds(self, path: np.ndarray) -> tuple[float, float]:
        """Bounds (s) on :meth:`time_path`'s fastest duration of ``path`` (M, 6), in microseconds: the torque timing's
        acceleration lies between the fixed limits' and the cap's (:func:`ttrobot.planning.timing.duration_bounds`);
        both the fixed timing's own duration without a model. Exact to rounding (~1e-16 s)."""
        if self.dynamics is None:
            d = time_parameterize(path, self.v_max, self.a_max).duration_s
            return d, d
        return duration_bounds(path, self.v_max, self.a_max, self.a_cap)

    def ik(self, p_s: np.ndarray, q_ref: np.ndarray, *, hand: Hand = Hand.FOREHAND,
           rotation: np.ndarray | None = None) -> IKSolution | IKUnreachable:
        """The collision-free IK branch nearest ``q_ref`` for the paddle at ``p_s`` with ``hand``'s pre-strike
        orientation (or the given ``rotation``, world<-paddle, e.g. a face turned for a target)."""
        R = self.rotations[hand] if rotation is None else np.asarray(rotation, float)
        # kin.ik with accept=self.collision.valid, in one compiled call (the same answer)
        sol = self.kin.ik_in_scene(p_s, R, q_ref, self._scene, same_turn=self.cfg.planning.same_turn_joints)
        if isinstance(sol, IKSolution):
            pc = self.cfg.planning
            if sol.position_error_m > pc.ik_tolerance_m or sol.orientation_error_rad > pc.ik_tolerance_rad:
                return IKUnreachable("ik_residual", f"IK residual {sol.position_error_m:.2e} m / {sol.orientation_error_rad:.2e} rad")
        return sol

    def ik_hand(self, p_s: np.ndarray, q_ref: np.ndarray, *,
                below_y_m: float | None = None) -> tuple[IKSolution | IKUnreachable, Hand]:
        """Stage A's choice of hand (:func:`ttrobot.planning.hands.hand_order`): the first hand with a
        collision-free IK branch, and that branch; the first hand's refusal when neither has one. ``below_y_m``: another
        split of the hands than stage A's (the strike data's)."""
        first, second = hand_order(self.cfg, np.asarray(p_s, float), below_y_m)
        sol = self.ik(p_s, q_ref, hand=first)
        if isinstance(sol, IKSolution):
            return sol, first
        other = self.ik(p_s, q_ref, hand=second)
        return (other, second) if isinstance(other, IKSolution) else (sol, first)

    def plan(
        self,
        q_now: np.ndarray,
        p_s: np.ndarray,
        t_budget_s: float,
        rng: np.random.Generator | None = None,
        *,
        hand: Hand | None = None,
        rotation: np.ndarray | None = None,
    ) -> ContactReadyOutcome:
        """Plan from the encoders' ``q_now`` to the pre-strike pose at ``p_s``, arriving within ``t_budget_s``.

        Args:
            q_now: joint angles now (rad), shape (6,).
            p_s: predicted striking point (m, world frame), shape (3,).
            t_budget_s: time from now until the ball reaches ``p_s``; the trajectory must end
                ``cfg.planning.arrival_margin_s`` before that.
            rng: seeds OMPL for this plan; without one, ``cfg.planning.ompl_seed`` (a plan is
                then a pure function of its inputs).
            hand: the pre-strike pose; None chooses it (:meth:`ik_hand`).
            rotation: a pre-strike rotation of the caller's own (world<-paddle), with ``hand`` the hand it belongs to.
        """
        t0 = time.perf_counter()
        q0 = np.asarray(q_now, float)
        p = np.asarray(p_s, float)
        if q0.shape != (6,) or not np.all(np.isfinite(q0)) or not np.isfinite(t_budget_s):
            return Unreachable("bad_input", f"q_now {q0!r} and t_budget_s {t_budget_s!r} must be finite, q_now of shape (6,)",
                               StepTimes(ik_s=time.perf_counter() - t0))
        if hand is None and rotation is None:
            sol, hand = self.ik_hand(p, q0)
        else:
            hand = Hand.FOREHAND if hand is None else hand
            sol = self.ik(p, q0, hand=hand, rotation=rotation)
        t1 = time.perf_counter()
        if isinstance(sol, IKUnreachable):
            return Unreachable(sol.reason, sol.detail, StepTimes(ik_s=t1 - t0))
        seed = int(rng.integers(1, 2**31 - 2)) if rng is not None else self.cfg.planning.ompl_seed
        out = self.joint_planner.plan(q0, sol.q_rad, self.cfg.planning.planning_time_s, seed, goal_checked=True)
        t2 = time.perf_counter()
        if not out.ok:
            detail = {"timeout": f"{self.joint_planner.planner_name} found no path within {self.cfg.planning.max_states_checked} "
                                 f"configurations or {self.cfg.planning.planning_time_s} s: {out.ompl_status}",
                      "failed": f"{self.joint_planner.planner_name} gave up: {out.ompl_status}",
                      "invalid_start": "the arm's current configuration is not collision-free by the planning margin",
                      "invalid_goal": "the IK goal is not collision-free"}.get(out.status, out.status)
            return PlanFailed(out.status, detail, StepTimes(ik_s=t1 - t0, plan_s=t2 - t1))
        budget = float(t_budget_s) - self.cfg.planning.arrival_margin_s
        traj = self.time_path(out.path_rad, budget)  # the fixed limits' timing when it arrives in time (as ever)
        t3 = time.perf_counter()
        times = StepTimes(ik_s=t1 - t0, plan_s=t2 - t1, timing_s=t3 - t2)
        if traj.duration_s > budget:
            return TooLate(traj.duration_s, budget, traj, times, hand)
        return PlanResult(traj, sol.q_rad, out.path_rad, out, sol, times, budget, hand)

    def plan_to_configuration(
        self,
        q_now: np.ndarray,
        q_goal: np.ndarray,
        t_budget_s: float = float("inf"),
        rng: np.random.Generator | None = None,
    ) -> ContactReadyOutcome:
        """Plan from ``q_now`` to the joint configuration ``q_goal`` (e.g. back to ``[agent] ready_q_rad``).

        Continuous joints of the goal are taken at their copy nearest ``q_now`` (the same turn for
        ``[planning] same_turn_joints``), so the arm never unwinds a joint for nothing.
        """
        t0 = time.perf_counter()
        q0 = np.asarray(q_now, float)
        qg = np.asarray(q_goal, float)
        if q0.shape != (6,) or qg.shape != (6,) or not (np.all(np.isfinite(q0)) and np.all(np.isfinite(qg))):
            return Unreachable("bad_input", "q_now and q_goal must be finite joint vectors of shape (6,)", StepTimes())
        qg = self.kin.nearest_copy(qg[None, :], q0, self.cfg.planning.same_turn_joints)[0]
        if np.any(qg < self.kin.lower_rad) or np.any(qg > self.kin.upper_rad):
            return Unreachable("joint_limits", f"goal {np.round(qg, 3).tolist()} is outside the joint limits", StepTimes())
        if not self.collision.valid(qg)[0]:
            return Unreachable("collision", f"goal {np.round(qg, 3).tolist()} is not collision-free", StepTimes())
        t1 = time.perf_counter()
        seed = int(rng.integers(1, 2**31 - 2)) if rng is not None else self.cfg.planning.ompl_seed
        out = self.joint_planner.plan(q0, qg, self.cfg.planning.planning_time_s, seed, goal_checked=True)
        t2 = time.perf_counter()
        if not out.ok:
            return PlanFailed(out.status, f"{self.joint_planner.planner_name}: {out.status}", StepTimes(ik_s=t1 - t0, plan_s=t2 - t1))
        budget = float(t_budget_s) - self.cfg.planning.arrival_margin_s
        traj = self.time_path(out.path_rad, budget)
        times = StepTimes(ik_s=t1 - t0, plan_s=t2 - t1, timing_s=time.perf_counter() - t2)
        if traj.duration_s > budget:
            return TooLate(traj.duration_s, budget, traj, times)
        return PlanResult(traj, qg, out.path_rad, out, None, times, budget)
