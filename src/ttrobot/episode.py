"""One throw, start to end: the launcher throws, the agent plays, the simulator scores -> :class:`EpisodeResult`.

The loop is the honest one of DESIGN.md. Each physics step the agent receives the camera samples
delivered by then and its joint encoders, and returns motor torques, which the arm handle clips to
the motors' limits; the agent never sees the simulator's ball state and never moves a joint but
through its motors. The arm is placed at the ready pose before the launch (setting up).

What happened is scored from the simulator's ground truth: the ball was *intercepted* when it
touched the paddle; it was *returned* when its first table contact after the paddle lies on the
opponent's half (over the net); the landing error is the distance of that contact from the target.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from ttrobot.config import Config
from ttrobot.control.tracking import TimedTrajectory, TrajectoryTracker
from ttrobot.errors import InputError
from ttrobot.rng import episode_streams
from ttrobot.sim.arm import JointState
from ttrobot.sim.camera import Camera, Sample
from ttrobot.sim.launcher import Launcher
from ttrobot.sim.throw import FlightTracker
from ttrobot.sim.world import World

ARM_COLLISION_KINDS = ("arm-table", "arm-net", "arm-self", "arm-pedestal")


class EpisodeAgent(Protocol):
    """What :func:`run_episode` needs of a robot."""

    def begin(self, q_rad: np.ndarray, target_pL_m: np.ndarray | None) -> None:
        """A new throw: the arm stands at ``q_rad``; aim the ball at ``target_pL_m`` (x, y)."""

    def control(self, t_s: float, samples: Sequence[Sample], joints: JointState) -> np.ndarray:
        """Motor torques (6,) for this step, from what the robot can see."""

    def record(self) -> dict[str, Any]:
        """What the agent did and how long it took (see :class:`ttrobot.agent.Agent`)."""


@dataclass
class EpisodeResult:
    """What happened in one throw. Times in s after the launch, positions in the world frame (m)."""

    seed: int
    p0_m: list[float]
    v0_m_s: list[float]
    target_pL_m: list[float] | None
    intercepted: bool
    returned: bool
    outcome: str
    """``returned``, or why not: the agent's failure (``no_strike:<reason>``, ``unreachable``,
    ``plan_failed``, ``too_late``, ...), ``missed`` (no paddle contact), ``net``, ``off_table``,
    ``own_half`` (struck back onto the robot's half). An agent's failure is the outcome even when
    the ball then happens to bounce off the held paddle (that is neither intercepted nor returned)."""
    t_contact_s: float | None
    p_contact_m: list[float] | None
    landing_m: list[float] | None
    landing_error_m: float | None
    crossing_true_m: list[float] | None
    t_crossing_true_s: float | None
    end_reason: str
    collisions: list[str]
    limit_violations: int
    violations: list[dict[str, Any]]
    """The first few limit violations: time, joint, what (velocity, position, torque), value, limit."""
    agent: dict[str, Any]
    duration_s: float
    trace: dict[str, list[float]] | None = field(default=None)

    def to_json(self, *, with_trace: bool = False) -> dict[str, Any]:
        d = dict(self.__dict__)
        if not with_trace:
            d.pop("trace")
        return d


class EpisodeRunner:
    """One throw, one physics step at a time: the mechanics that :func:`run_episode` and the Gymnasium env share.

    Building it sets the throw up (the arm placed at ``q_start_rad``, the ball launched for
    ``seed``, the camera started); then each :meth:`step` takes the motor torques of one physics
    step, and :meth:`observe` gives what the robot may see: the time, the camera samples delivered
    by then and the joint encoders. :attr:`done` says when the episode is over (see
    :func:`run_episode`); :meth:`result` scores it from the simulator's ground truth.
    """

    def __init__(self, cfg: Config, world: World, seed: int, *, q_start_rad: np.ndarray,
                 target_pL_m: np.ndarray | None, after_landing_s: float = 0.0, ball: bool = True) -> None:
        assert world.arm is not None, "an episode needs the arm"
        self.cfg, self.world, self.seed = cfg, world, seed
        self.arm = world.arm
        self.target_pL_m = None if target_pL_m is None else np.asarray(target_pL_m, float)
        self.after_landing_s = after_landing_s
        self.ball = ball
        """False: no ball in play (the arm alone, e.g. the planners' executions): the ball is parked far above the
        scene, the camera takes no sample, and only the caller's ``stop`` rule of :func:`play` ends the run."""
        rng_launch, rng_camera, _ = episode_streams(seed)
        self.p0_m, self.v0_m_s, self.w0_rad_s = Launcher(cfg).sample(rng_launch)
        self.camera = Camera(cfg.camera, rng_camera)
        self.arm.reset(np.asarray(q_start_rad, float))
        if ball:
            world.launch_ball(self.p0_m, self.v0_m_s, self.w0_rad_s)
        else:
            world.park_ball()
        self.camera.start(world.t)
        if ball:
            self.camera.observe(world.t, world.ball_truth()[0], world.dt)
        self.tracker = FlightTracker(cfg, world.t)
        self.tracker.update(world)
        self.half_m = cfg.table.length_m / 2
        self.contact: Any = None
        """The first ball-paddle contact (a :class:`ttrobot.sim.world.ContactEvent`), once there is one."""
        self.landing: Any = None
        """The first ball-table contact after the paddle, once there is one."""
        self.done = False
        self._t_stop: float | None = None
        self._n_seen = 0

    def observe(self) -> tuple[float, Sequence[Sample], JointState]:
        """What the robot may see now: the time (s), the camera samples delivered by then, the joint encoders."""
        w = self.world
        return w.t, self.camera.delivered(w.t), self.arm.state()

    def step(self, tau_n_m: np.ndarray) -> None:
        """Command the motors (clipped to their limits by the arm handle) and advance one physics step."""
        w = self.world
        self.arm.command_torques(tau_n_m)
        w.step()
        if not self.ball:
            return
        self.camera.observe(w.t, w.ball_truth_view()[0], w.dt)
        flight_over = self.tracker.update(w)
        for e in w.contacts[self._n_seen:]:
            if e.kind == "ball-paddle" and self.contact is None:
                self.contact = e
            elif e.kind == "ball-table" and self.contact is not None and self.landing is None:
                self.landing = e
        self._n_seen = len(w.contacts)
        if self.landing is not None and self._t_stop is None:
            self._t_stop = w.t + self.after_landing_s
        self.done = (self._t_stop is not None and w.t >= self._t_stop) or (flight_over and self.landing is None)

    @property
    def end_reason(self) -> str:
        return "landed" if self.landing is not None else self.tracker.end_reason

    def result(self, rec: dict[str, Any], trace: dict[str, list[float]] | None = None) -> EpisodeResult:
        """Score the episode; ``rec`` is what the agent recorded (its ``failure`` voids a return)."""
        cfg, world, arm, landing, contact = self.cfg, self.world, self.arm, self.landing, self.contact
        target = None if self.target_pL_m is None else [float(x) for x in self.target_pL_m]
        landing_xy = None if landing is None else [float(landing.p_m[0]), float(landing.p_m[1])]
        on_table = landing is not None and 0.0 <= landing.p_m[0] <= cfg.table.length_m and 0.0 <= landing.p_m[1] <= cfg.table.width_m
        returned = bool(on_table and landing.p_m[0] > self.half_m and not rec.get("failure"))
        err = None
        if returned and target is not None and landing_xy is not None:
            err = math.hypot(landing_xy[0] - target[0], landing_xy[1] - target[1])
        outcome = _outcome(rec, contact, landing, returned, world, self.half_m)
        c = self.tracker.crossing
        return EpisodeResult(
            seed=self.seed,
            p0_m=[float(x) for x in self.p0_m],
            v0_m_s=[float(x) for x in self.v0_m_s],
            target_pL_m=target,
            # a ball that bounces off a paddle the agent had given up on was not intercepted
            intercepted=contact is not None and not rec.get("failure"),
            returned=returned,
            outcome=outcome,
            t_contact_s=None if contact is None else float(contact.t_s),
            p_contact_m=None if contact is None else [float(x) for x in contact.p_m],
            landing_m=landing_xy,
            landing_error_m=err,
            crossing_true_m=None if c is None else [float(x) for x in c.p_m],
            t_crossing_true_s=None if c is None else float(c.t_s),
            end_reason=self.end_reason,
            collisions=[e.kind for e in world.contacts if e.kind in ARM_COLLISION_KINDS],
            limit_violations=len(arm.violations),
            violations=[dict(v.__dict__) for v in arm.violations[:5]],
            agent=rec,
            duration_s=float(world.t),
            trace=trace,
        )


def run_episode(
    cfg: Config,
    world: World,
    agent: EpisodeAgent,
    seed: int,
    *,
    q_start_rad: np.ndarray,
    target_pL_m: np.ndarray | None,
    record_trace: bool = False,
    after_landing_s: float = 0.0,
    on_step: Callable[[World], None] | None = None,
    on_runner_step: Callable[[EpisodeRunner], None] | None = None,
) -> EpisodeResult:
    """Play one throw for ``seed``: launch, let ``agent`` act every step, score the result.

    The episode ends at the landing (the first table contact after the paddle), when the ball
    leaves the table's area or falls to the floor, or at ``sim.max_episode_s``; with
    ``after_landing_s`` it goes on that long after the landing (to watch the arm return).
    ``on_step(world)`` is called after every physics step (rendering, real-time pacing);
    ``on_runner_step(runner)`` too, with the whole :class:`EpisodeRunner` (recordings).
    """
    runner = EpisodeRunner(cfg, world, seed, q_start_rad=q_start_rad, target_pL_m=target_pL_m,
                           after_landing_s=after_landing_s)
    arm = runner.arm
    trace: dict[str, list[float]] | None = {"t_s": [], "paddle_speed_m_s": [], "stage": []} if record_trace else None

    def each_step(r: EpisodeRunner) -> None:
        if on_step is not None:
            on_step(world)
        if on_runner_step is not None:
            on_runner_step(r)
        if trace is not None:
            trace["t_s"].append(world.t)
            trace["paddle_speed_m_s"].append(float(np.linalg.norm(arm.paddle_velocity())))
            trace["stage"].append(getattr(agent, "stage_name", ""))  # type: ignore[arg-type]

    play(runner, agent, np.asarray(q_start_rad, float), on_step=each_step)
    return runner.result(agent.record(), trace)


def play(runner: EpisodeRunner, agent: EpisodeAgent, q_start_rad: np.ndarray, *,
         on_step: Callable[[EpisodeRunner], None] | None = None,
         stop: Callable[[EpisodeRunner], bool] | None = None) -> None:
    """The one control loop: ``agent`` commands the motors every physics step until the episode is over.

    Every command that plays a throw runs it (``evaluate``, ``demo``, Fig. 7, ``throw``, the strike
    data and Fig. 6). The episode is over when ``runner.done`` says so, or, when a caller gives its own
    end ``stop(runner)`` (the strike data's: its give-up after the predicted crossing, its off-table
    landing at z = r), when that does. ``on_step(runner)`` is called after every physics step.
    """
    if not runner.ball and stop is None:
        raise InputError("a run without a ball never ends by itself: give play() a stop rule")
    agent.begin(np.asarray(q_start_rad, float), runner.target_pL_m)
    while not runner.done or stop is not None:
        runner.step(agent.control(*runner.observe()))
        if on_step is not None:
            on_step(runner)
        if stop is not None and stop(runner):
            break


class HoldPose:
    """The parked arm (or any arm that only holds a pose) as an :class:`EpisodeAgent`: torques that hold ``q_rad``.

    The hold is the hitting controller's pose-holding PD with the arm's own dynamics model (the same
    law that holds the arm in play), so the arm is held by its motors, never by the simulator.
    """

    def __init__(self, cfg: Config, world: World, q_rad: np.ndarray | None = None) -> None:
        from ttrobot.control.hitting import HittingController

        assert world.arm is not None, "holding a pose needs the arm"
        self.q_rad = None if q_rad is None else np.asarray(q_rad, float)
        self.ctrl = HittingController(cfg, world.arm.inverse_dynamics)

    def begin(self, q_rad: np.ndarray, target_pL_m: np.ndarray | None) -> None:
        self.ctrl.hold(q_rad if self.q_rad is None else self.q_rad)

    def control(self, t_s: float, samples: Sequence[Sample], joints: JointState) -> np.ndarray:
        return self.ctrl.torques(t_s, joints.q_rad, joints.qd_rad_s)

    def record(self) -> dict[str, Any]:
        return {}


class FollowTrajectory:
    """One timed trajectory tracked (computed torque, :class:`ttrobot.control.tracking.TrajectoryTracker`), then its
    end held, as an :class:`EpisodeAgent`: the planners' executions of Fig. 5 (started at the run's first step)."""

    def __init__(self, cfg: Config, world: World, trajectory: TimedTrajectory) -> None:
        assert world.arm is not None, "tracking needs the arm"
        self.cfg, self.trajectory, self._id = cfg, trajectory, world.arm.inverse_dynamics
        self.tracker: TrajectoryTracker | None = None

    def begin(self, q_rad: np.ndarray, target_pL_m: np.ndarray | None) -> None:
        self.tracker = None  # started at the first control step, on the run's clock

    def control(self, t_s: float, samples: Sequence[Sample], joints: JointState) -> np.ndarray:
        if self.tracker is None:
            self.tracker = TrajectoryTracker.from_config(self.cfg, self.trajectory, self._id, t0_s=t_s)
        return self.tracker.torque(t_s, joints.q_rad, joints.qd_rad_s)

    def record(self) -> dict[str, Any]:
        return {}


def _outcome(rec: dict[str, Any], contact: Any, landing: Any, returned: bool, world: World, half: float) -> str:
    if rec.get("failure"):
        return str(rec["failure"])
    if returned:
        return "returned"
    if contact is None:
        return "missed"
    short = landing is None or landing.p_m[0] <= half  # never came down beyond the net
    if short and any(e.kind == "ball-net" for e in world.contacts if e.t_s >= contact.t_s):
        return "net"
    return "own_half" if landing is not None and landing.p_m[0] <= half else "off_table"
