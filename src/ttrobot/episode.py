"""One throw, start to end: the launcher throws, the agent plays, the simulator scores -> :class:`EpisodeResult`.

The loop is the honest one of DESIGN.md. Each physics step the agent receives the camera samples
delivered by then and its joint encoders, and returns motor torques, which the arm handle clips to
the motors' limits; the agent never sees the simulator's ball state and never moves a joint but
through its motors. The arm is placed at the ready pose before the launch (setting up).

What happened is scored from the simulator's ground truth: the ball was *intercepted* when it
touched the paddle; it was *returned* when its first table contact after the paddle lies on the
opponent's half (over the net); the landing error is the distance of that contact from the target.

This module holds the one definition of where a struck ball *landed* (:meth:`EpisodeRunner.landing_point`):
its first table contact after the paddle or, when it misses the table, where its centre first comes
down through the playing surface's plane z = r after the paddle (the strike data learn from both).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple, Protocol, cast

import numpy as np

from ttrobot._tick_kernel import quiet_steps
from ttrobot.config import Config
from ttrobot.control.tracking import TimedTrajectory, TrajectoryTracker
from ttrobot.errors import InputError
from ttrobot.rng import episode_streams
from ttrobot.sim.arm import JointState
from ttrobot.sim.camera import Camera, Sample
from ttrobot.sim.launcher import Launcher
from ttrobot.sim.throw import NEAR_REST_M_S, FlightTracker
from ttrobot.sim.world import BallState, World
from ttrobot.strike.striker import (
    OFFSET_TRIES,
    OffsetRule,
    OmegaRule,
    StrikeOutcome,
    StrikePoint,
    StrikePointSource,
    Striker,
    contact_ready_q,
    finite_difference_v0,
)

ARM_COLLISION_KINDS = ("arm-table", "arm-net", "arm-self", "arm-pedestal")
_NAN = float("nan")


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
                 target_pL_m: np.ndarray | None, after_landing_s: float = 0.0, ball: bool = True,
                 launch: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None, start: BallState | None = None) -> None:
        assert world.arm is not None, "an episode needs the arm"
        self.cfg, self.world, self.seed = cfg, world, seed
        self.arm = world.arm
        self.target_pL_m = None if target_pL_m is None else np.asarray(target_pL_m, float)
        self.after_landing_s = after_landing_s
        self.ball = ball
        """False: no ball in play (the arm alone, e.g. the planners' executions): the ball is parked far above the
        scene, the camera takes no sample, and only the caller's ``stop`` rule of :func:`play` ends the run.
        ``launch``: the launcher's draw (p0, v0, w0) for ``seed`` when the caller has it already (the strike's
        look-ahead drew it from the same stream): the launch stream is not drawn again.
        ``start``: the strike data's harness only (never the robot's episode): the throw goes on from this state of the
        same ball read at that step in another world (:meth:`World.place_ball`: the same physics, started later); the
        camera's frames start there (the random striker reads none) and the flight's clock is still the launch's."""
        rng_launch, rng_camera, _ = episode_streams(seed)
        self.p0_m, self.v0_m_s, self.w0_rad_s = Launcher(cfg).sample(rng_launch) if launch is None else launch
        self.camera = Camera(cfg.camera, rng_camera)
        self.arm.reset(np.asarray(q_start_rad, float))
        if start is not None:
            world.place_ball(start)
        elif ball:
            world.launch_ball(self.p0_m, self.v0_m_s, self.w0_rad_s)
        else:
            world.park_ball()
        self.camera.start(world.t)
        if ball:
            self.camera.observe(world.t, world.ball_truth()[0], world.dt)
        self.tracker = FlightTracker(cfg, 0.0)  # (the launch's clock: t = 0 there)
        self.tracker.update(world)
        self.half_m = cfg.table.length_m / 2
        self.contact: Any = None
        """The first ball-paddle contact (a :class:`ttrobot.sim.world.ContactEvent`), once there is one."""
        self.landing: Any = None
        """The first ball-table contact after the paddle, once there is one."""
        self.off_table: tuple[np.ndarray, float] | None = None
        """Where (p, t) the ball's centre first came down through z = r beside the table after the paddle (no table contact)."""
        self.z_net_m: float | None = None
        """The ball centre's height as it first crossed the net's front plane (x = L/2 - r - thickness/2) after the paddle:
        a ball below the net's top + r there touches it (the aim planner learns this clearance)."""
        self._r = cfg.ball.radius_m
        self._x_net_front = cfg.table.length_m / 2 - cfg.ball.radius_m - cfg.net.thickness_m / 2
        self._prev_ball = world.ball_truth_floats()[0]
        self._frame_slack = 1e-9 * world.dt
        self.done = False
        self._t_stop: float | None = None
        self._n_seen = 0
        self._every = control_steps(cfg)
        from ttrobot._tick_kernel import RES, STOPS  # noqa: PLC0415

        self._stops = np.zeros(len(STOPS))
        """:meth:`quiet_steps`' stop rules (:data:`ttrobot._tick_kernel.STOPS`): the flight tracker's, this runner's."""
        ft = self.tracker
        self._stops[:7] = (ft.plane_x, self._x_net_front, ft.z_rest_m, ft.t_max_s, ft.t0, math.inf, self._frame_slack)
        self._stops[11:] = (self._r, NEAR_REST_M_S)
        self._res, self._before = np.zeros(len(RES)), np.zeros(35)
        self._reading, self._tau = np.empty((2, 6)), np.empty(6)

    def observe(self) -> tuple[float, Sequence[Sample], JointState]:
        """What the robot may see now: the time (s), the camera samples delivered by then, the joint encoders."""
        w = self.world
        t = w.step_count * w.dt  # (w.t)
        return t, self.camera.delivered(t), self.arm.state()

    def step(self, tau_n_m: np.ndarray | None) -> None:
        """Command the motors (clipped to their limits by the arm handle; None: the drives hold the standing
        command) and advance one physics step."""
        w = self.world
        if tau_n_m is not None:
            self.arm.command_torques(tau_n_m)
        w.step()
        if self.ball:
            self._after_world_step()

    def quiet_steps(self, agent: QuietAgent, n_max: int = 512) -> int:
        """Steps made by one compiled loop (:func:`ttrobot._tick_kernel.quiet_steps`) while the agent is quiet (its
        ticks the tracker's law: :attr:`QuietAgent.quiet`) and nothing happens that this runner or the world must see
        in Python, then the last step's records as :meth:`step` makes them: the same steps, torques and records as
        :meth:`step` on the agent's every tick. 0: none made (the world's step is Python's, a ball contact is going on,
        the next tick is not quiet, the tracker's law is not compiled): :meth:`step` then."""
        w = self.world
        fast = w.compiled_steps() if self.ball else None
        if fast is None:
            return 0
        quiet = agent.quiet
        until, tracker, listens = quiet
        s0, every, dt = w.step_count, self._every, w.dt
        if tracker is None or (s0 % every == 0 and not self.is_quiet(quiet, s0 * dt)):
            return 0  # (the next tick is the agent's)
        compiled = self.compiled_tick(tracker)
        if compiled is None:
            return 0
        law, drives = compiled
        camera = self.camera
        next_frame, next_k, rows, n_taken, t_deliver, t0c, period, lat, clean = camera.frames()
        st = self._stops
        st[5] = math.inf if self._t_stop is None else self._t_stop
        st[7], st[8], st[9], st[10] = t0c, period, lat, 1.0 if clean else 0.0
        on, peaks, watch, bars = fast.watch
        res, before = self._res, self._before
        kernel: Any = quiet_steps
        kernel(n_max, s0, every, dt, fast.functions, fast.handle, w.body_ids.ball, fast.arm_body, fast.joints, fast.prm,
               fast.now, fast.out, on, peaks, watch, bars, fast.scratch, before, tracker.t0_s, law[0], *law[1:],
               self._reading, self._tau, drives[3], drives[4], drives[5], until, listens, next_frame, next_k, rows,
               n_taken, t_deliver, st, res)
        r = res.tolist()
        k, err = int(r[0]), r[1]
        if err == -10.0:
            raise RuntimeError("Bullet refused the drives' command: the simulator's state is lost")
        if k == 0:
            return 0
        if int(r[5]) > n_taken:
            camera.frames_taken(int(r[4]), int(r[5]))
        if r[2] > -2.0:
            self.arm.drives_commanded(int(r[2]))
        if r[3] >= 0.0:
            tracker.ticked(r[3])
        w.after_compiled_steps(k, int(err) if err < 0 else int(r[6]), before)
        if r[8] == 0.0:  # every step made was one with no records (the loop stopped before a tick)
            p, v = w.ball_truth_floats()
            self.tracker.passed((s0 + k) * dt, p, v)
            self._prev_ball = p
            return k
        if k >= 2:  # the step before the last: what the last one's records compare with
            p, v = w.ball_before_floats()
            self.tracker.passed((s0 + k - 1) * dt, p, v)
            self._prev_ball = p
        self._after_world_step()
        return k

    def is_quiet(self, quiet: tuple[float, Any, bool], t: float) -> bool:
        """Whether the tick at ``t`` is quiet for an agent's :attr:`QuietAgent.quiet`: before its time, and no new camera
        sample delivered where that ends it."""
        return t < quiet[0] and not (quiet[2] and self.camera.has_new(t))

    def compiled_tick(self, tracker: TrajectoryTracker) -> tuple[tuple[np.ndarray, ...], tuple[Any, ...]] | None:
        """What a compiled tick of ``tracker`` needs (:func:`ttrobot._tick_kernel.quiet_tick`): its law
        (:meth:`TrajectoryTracker.compiled_law`) and the drives' arguments (:meth:`ttrobot.sim.arm.ArmHandle.tick_drives`:
        the last step's reading the compiled step's); None where either is not there (the tick is then Python's)."""
        drives = self.arm.tick_drives()
        law = None if drives is None else tracker.compiled_law()
        return None if law is None or drives is None else (law, drives)

    def _after_world_step(self) -> None:
        """The records of a physics step with the ball in play: the camera's frame, the flight's end, the contacts, the
        net's crossing and the landing, and whether the episode is over."""
        w = self.world
        p_ball = w.ball_truth_floats()[0]
        t = w.step_count * w.dt  # (w.t)
        camera = self.camera
        if t + self._frame_slack >= camera.next_frame_s:  # (Camera.observe's own test: most steps take no frame)
            camera.observe(t, p_ball, w.dt)
        flight_over = self.tracker.update(w)
        if len(w.contacts) > self._n_seen:  # (most steps start no contact)
            for e in w.contacts[self._n_seen:]:
                if e.kind == "ball-paddle" and self.contact is None:
                    self.contact = e
                elif e.kind == "ball-table" and self.contact is not None and self.landing is None:
                    self.landing = e
            self._n_seen = len(w.contacts)
        if self.contact is not None:  # after the paddle only
            prev = self._prev_ball
            if self.landing is None and self.off_table is None:
                self._watch_off_table(p_ball)
            if self.z_net_m is None and prev[0] < self._x_net_front <= p_ball[0]:
                s = (self._x_net_front - prev[0]) / (p_ball[0] - prev[0])
                self.z_net_m = float(prev[2] + s * (p_ball[2] - prev[2]))
        self._prev_ball = p_ball  # (floats the world never changes later: each step makes new ones)
        if self.landing is not None and self._t_stop is None:
            self._t_stop = t + self.after_landing_s
        self.done = (self._t_stop is not None and t >= self._t_stop) or (flight_over and self.landing is None)

    def _watch_off_table(self, p: tuple[float, float, float]) -> None:
        prev, r, tab = self._prev_ball, self._r, self.cfg.table
        if prev[2] >= r > p[2] and not (0.0 <= p[0] <= tab.length_m and 0.0 <= p[1] <= tab.width_m):
            s = (prev[2] - r) / (prev[2] - p[2])
            pa = np.array(prev)
            self.off_table = (pa + s * (np.array(p) - pa), self.world.t - (1.0 - s) * self.world.dt)

    def landing_point(self) -> tuple[str, np.ndarray, float] | None:
        """Where the struck ball landed: ``("table", p, t)`` (its first table contact after the paddle),
        ``("off_table", p, t)`` (its centre came down through z = r beside the table first), or None (not yet)."""
        if self.landing is not None:
            return "table", np.asarray(self.landing.p_m, float), float(self.landing.t_s)
        if self.off_table is not None:
            return "off_table", self.off_table[0], self.off_table[1]
        return None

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

    watched = on_step is not None or on_runner_step is not None or trace is not None
    play(runner, agent, np.asarray(q_start_rad, float), on_step=each_step if watched else None)
    return runner.result(agent.record(), trace)


def control_steps(cfg: Config) -> int:
    """Physics steps per control tick (``sim.physics_hz / control.control_hz``, a whole number: config.py checks it)."""
    return round(cfg.sim.physics_hz / cfg.control.control_hz)


def play(runner: EpisodeRunner, agent: EpisodeAgent, q_start_rad: np.ndarray, *,
         on_step: Callable[[EpisodeRunner], None] | None = None,
         stop: Callable[[EpisodeRunner], bool] | None = None) -> None:
    """The one control loop: ``agent`` commands the motors at every control tick until the episode is over.

    The ticks are every ``sim.physics_hz / control.control_hz`` physics steps from the launch (the first at t = 0):
    at a tick the agent sees the time, the camera samples delivered by then and the encoders, and its torques
    stand (the drives' zero-order hold) over the physics steps to the next tick.

    Every command that plays a throw runs it (``evaluate``, ``demo``, Fig. 7, ``throw``, the strike
    data and Fig. 6). The episode is over when ``runner.done`` says so, or, when a caller gives its own
    end ``stop(runner)`` (the strike data's: its give-up after the predicted crossing, its off-table
    landing at z = r), when that does. ``on_step(runner)`` is called after every physics step.
    """
    if not runner.ball and stop is None:
        raise InputError("a run without a ball never ends by itself: give play() a stop rule")
    agent.begin(np.asarray(q_start_rad, float), runner.target_pL_m)
    world, every = runner.world, control_steps(runner.cfg)
    step, observe = runner.step, runner.observe  # (fewer look-ups a step)
    control: Callable[[], np.ndarray | None] = lambda: agent.control(*observe())  # noqa: E731
    quiet = getattr(agent, "quiet", None) is not None  # an agent that says when its ticks are its tracker's alone
    if quiet:
        control = _quiet_control(runner, cast(QuietAgent, agent))
    if on_step is None and stop is None:  # the plain loop (evaluate's): the same steps
        if quiet:  # its quiet stretches in compiled loops (the same steps)
            steps, qa = runner.quiet_steps, cast(QuietAgent, agent)
            while not runner.done:
                if not steps(qa):
                    step(control() if world.step_count % every == 0 else None)
            return
        while not runner.done:
            step(control() if world.step_count % every == 0 else None)
        return
    while not runner.done or stop is not None:
        step(control() if world.step_count % every == 0 else None)
        if on_step is not None:
            on_step(runner)
        if stop is not None and stop(runner):
            break


class QuietAgent(EpisodeAgent, Protocol):
    """An agent that says, after each :meth:`control`, until when its ticks are its tracker's torque alone while no
    new camera sample is delivered (:attr:`ttrobot.agent.Agent.quiet`)."""

    quiet: tuple[float, Any, bool]
    """(until when (s, exclusive), a tracker with ``torque(t_s, q, qd)``, whether a new camera sample delivered ends
    it); (-inf, None, True): no quiet tick."""


def _quiet_control(runner: EpisodeRunner, agent: QuietAgent) -> Callable[[], np.ndarray | None]:
    """A tick's torques for :func:`play`: at a quiet tick (before the agent's ``quiet`` time, and no new sample delivered
    where that ends it) its tracker's torque at the encoders' reading, without the agent's call (the torques and the
    agent's state it would have given: :meth:`ttrobot.agent.Agent._quiet`); else :meth:`EpisodeAgent.control` on what
    the robot sees. Three of four of the agent's ticks in play are quiet (the holds, the moves between corrections, the
    way back). Where the world's step is compiled, a quiet tick is one compiled call that also commands the drives
    (:func:`ttrobot._tick_kernel.quiet_tick`; then None: the command stands)."""
    from ttrobot._tick_kernel import quiet_tick  # noqa: PLC0415

    world, arm, observe, control = runner.world, runner.arm, runner.observe, agent.control
    reading, tau = np.empty((2, 6)), np.empty(6)
    kernel: Any = quiet_tick

    def tick() -> np.ndarray | None:
        t = world.step_count * world.dt  # (observe's time)
        quiet = agent.quiet
        if runner.is_quiet(quiet, t):
            tracker = quiet[1]
            out = world.kernel_reading
            compiled = None if out is None else runner.compiled_tick(tracker)
            if compiled is not None:
                assert out is not None
                law, drives = compiled
                ok, every = kernel(t - tracker.t0_s, law[0], out, *law[1:], reading, tau, *drives)
                if ok:
                    tracker.ticked(t)
                arm.drives_commanded(every)
                return None
            j = arm.state()
            return cast(np.ndarray, tracker.torque(t, j.q_rad, j.qd_rad_s))
        return control(*observe())

    return tick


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
        self.quiet: tuple[float, Any, bool] = (-math.inf, None, True)
        """:attr:`QuietAgent.quiet`: after the first tick every tick is the tracker's alone."""

    def control(self, t_s: float, samples: Sequence[Sample], joints: JointState) -> np.ndarray:
        if self.tracker is None:
            self.tracker = TrajectoryTracker.from_config(self.cfg, self.trajectory, self._id, t0_s=t_s)
            self.quiet = (math.inf, self.tracker, False)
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


# ------------------------------------------------------------------------------------------------
# One strike of the strike data: the random striker on this loop
# ------------------------------------------------------------------------------------------------

class _Lookahead(NamedTuple):
    p0: np.ndarray
    v0: np.ndarray
    samples: list[Sample]
    truth: StrikePoint | None
    w0: np.ndarray
    flight: _BallFlight | None = None
    """The ball-only world's flight of this throw (the strike's late start, :func:`_late_start`); None: the look-ahead
    flew in the arm world (the strike throws the ball from the launch)."""


class _BallFlight:
    """The look-ahead's throw in the ball-only world, kept for the strike's late start: the ball's state
    (:meth:`World.ball_state`) at every step so far, flown on in that world when a later step is asked."""

    def __init__(self, world: World) -> None:
        self.world = world
        self.states = [world.ball_state()]

    def record(self) -> None:
        """After each step of the look-ahead."""
        self.states.append(self.world.ball_state())

    def state_at(self, k: int) -> BallState:
        """The state at step ``k``, the flight flown on to it if it stopped before (cheap: no arm, no camera)."""
        if k >= len(self.states):
            w = self.world
            if w.ball_state() != self.states[-1]:
                raise RuntimeError("the ball-only world has flown another throw since this look-ahead")
            while k >= len(self.states):
                w.step()
                self.states.append(w.ball_state())
        return self.states[k]


def _look_ahead(cfg: Config, world: World, seed: int, need_truth: bool,
                until: Callable[[list[Sample]], bool] | None = None) -> _Lookahead:
    """Throw ``seed`` with the arm parked; take the first camera samples.

    Runs until two camera samples are delivered (latency honoured, as in play), until ``until`` says the samples
    delivered are enough, or to the true plane crossing when ``need_truth``.

    The throw flies in this process's ball-only world (:func:`_ball_world`): the same launch, camera and steps as
    in ``world`` with the parked arm, and the same floats, as long as the ball keeps clear of the parked arm's box;
    a ball that comes near it is thrown again in ``world`` itself, the arm parked and held by its motors
    (:func:`_look_ahead_parked`). ``tests/test_episode_lookahead.py`` checks the two give the same samples.
    """
    launch = Launcher(cfg).sample(episode_streams(seed)[0])  # drawn once: the fallback throws the same ball
    got = _look_ahead_ball_only(cfg, world, seed, need_truth, until, launch)
    return got if got is not None else _look_ahead_parked(cfg, world, seed, need_truth, until, launch)


class _LookAheadStop:
    """When a look-ahead has seen enough (both look-aheads' rule): the true crossing and two samples delivered when
    ``need_truth``; else ``until(samples)`` (asked again only when a new sample is delivered) or two samples, or the
    flight ``done``."""

    def __init__(self, need_truth: bool, until: Callable[[list[Sample]], bool] | None) -> None:
        self.need_truth, self.until = need_truth, until
        self._seen = -1
        self._enough = False

    def __call__(self, delivered: Sequence[Sample], tracker: FlightTracker, done: bool) -> bool:
        if self.need_truth:
            return (len(delivered) >= 2 and tracker.crossing is not None) or tracker.end is not None
        if self.until is not None:
            if len(delivered) != self._seen:
                self._seen = len(delivered)
                self._enough = bool(self.until(list(delivered)))
            return self._enough or done
        return len(delivered) >= 2 or done


def _look_ahead_parked(cfg: Config, world: World, seed: int, need_truth: bool,
                       until: Callable[[list[Sample]], bool] | None = None,
                       launch: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None) -> _Lookahead:
    """:func:`_look_ahead` through the episode runner in ``world``, the arm parked (held by HoldPose); ``launch``: the
    launcher's draw for ``seed`` if made already (None: drawn here)."""
    from ttrobot.sim.throw import park_configuration

    park = park_configuration()
    runner = EpisodeRunner(cfg, world, seed, q_start_rad=park, target_pL_m=None, launch=launch)
    stop = _LookAheadStop(need_truth, until)

    def enough(r: EpisodeRunner) -> bool:
        return stop(r.camera.delivered(r.world.t), r.tracker, r.done)

    if not enough(runner):
        play(runner, HoldPose(cfg, world), park, stop=enough)
    c = runner.tracker.crossing
    truth = None if c is None else StrikePoint(np.asarray(c.p_m, float), float(c.t_s))
    return _Lookahead(runner.p0_m, runner.v0_m_s, list(runner.camera.delivered(world.t)), truth, runner.w0_rad_s)


PARKED_CLEARANCE_M = 0.05
"""How far (beyond the ball's radius) the ball of a ball-only look-ahead keeps from the parked arm's box; nearer, the
look-ahead is thrown again with the arm (the box is that of the arm held parked for :data:`_PARKED_HOLD_S`)."""
_PARKED_HOLD_S = 1.0

_BALL_WORLDS: dict[str, tuple[World, tuple[float, ...]]] = {}


def _ball_world(cfg: Config) -> tuple[World, tuple[float, ...]]:
    """This process's ball-only world for ``cfg`` and the box (x_lo, y_lo, z_lo, x_hi, y_hi, z_hi; m) the ball's
    centre must keep out of: the parked arm's links' bounds over :data:`_PARKED_HOLD_S` of HoldPose in a world of
    its own, grown by the ball's radius and :data:`PARKED_CLEARANCE_M`."""
    from ttrobot.sim.throw import park_configuration

    key = cfg.hash()
    if key not in _BALL_WORLDS:
        for w_old, _ in _BALL_WORLDS.values():
            w_old.close()
        _BALL_WORLDS.clear()
        lo, hi = [math.inf] * 3, [-math.inf] * 3
        with World(cfg, with_arm=True) as arm_world:
            assert arm_world.arm is not None
            park = park_configuration()
            runner = EpisodeRunner(cfg, arm_world, 0, q_start_rad=park, target_pL_m=None, ball=False)

            def bounds(r: EpisodeRunner) -> bool:
                for a, b in arm_world.arm_link_boxes():
                    for i in range(3):
                        lo[i], hi[i] = min(lo[i], a[i]), max(hi[i], b[i])
                return r.world.t >= _PARKED_HOLD_S

            bounds(runner)
            play(runner, HoldPose(cfg, arm_world), park, stop=bounds)
        m = cfg.ball.radius_m + PARKED_CLEARANCE_M
        _BALL_WORLDS[key] = (World(cfg, with_arm=False), tuple([x - m for x in lo] + [x + m for x in hi]))
    return _BALL_WORLDS[key]


def _look_ahead_ball_only(cfg: Config, arm_world: World, seed: int, need_truth: bool,
                          until: Callable[[list[Sample]], bool] | None,
                          launch: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None) -> _Lookahead | None:
    """:func:`_look_ahead_parked`'s steps in the ball-only world (None: the ball came near the parked arm's box;
    ``launch`` as there).

    Step by step what :class:`EpisodeRunner` does with a ball in play and no paddle contact (none can be: the ball
    keeps clear of the arm), and what :func:`_look_ahead_parked`'s ``enough`` says after each step.

    Only a ball launched without spin flies here (None for a spinning one): with spin at the launch, a world's past
    shows in its next flights (measured in lab.toml's world, 2 x 80 strikes: the second camera sample ~1e-11 m off in
    a used world against a fresh one, and 3 strikes' landings off when the arm world had not flown the look-ahead
    before them; our guess: Bullet's first step after a reset reads the ball's last orientation). A ball with no spin
    at the launch does not feel it (600 strikes of paper.toml, both launchers: the same data), and a spinning one
    keeps the arm world's look-ahead: the strike data stay the same either way.
    """
    rng_launch, rng_camera, _ = episode_streams(seed)
    p0, v0, w0 = Launcher(cfg).sample(rng_launch) if launch is None else launch
    if np.any(w0 != 0.0):
        return None  # a spinning launch (see above)
    world, (x0, y0, z0, x1, y1, z1) = _ball_world(cfg)
    camera = Camera(cfg.camera, rng_camera)
    world.launch_ball(p0, v0, w0)
    camera.start(world.t)
    camera.observe(world.t, world.ball_truth()[0], world.dt)
    tracker = FlightTracker(cfg, world.t)
    done = tracker.update(world)
    stop = _LookAheadStop(need_truth, until)
    flight = _BallFlight(world)
    while True:
        p = world.ball_truth_floats()[0]
        if x0 <= p[0] <= x1 and y0 <= p[1] <= y1 and z0 <= p[2] <= z1:
            return None
        if stop(camera.delivered(world.t), tracker, done):
            break
        world.step()
        flight.record()
        camera.observe(world.t, world.ball_truth_floats()[0], world.dt)
        done = tracker.update(world)
    c = tracker.crossing
    truth = None if c is None else StrikePoint(np.asarray(c.p_m, float), float(c.t_s))
    return _Lookahead(p0, v0, list(camera.delivered(world.t)), truth, w0, flight)


def strike_episode(
    cfg: Config,
    world: World,
    seed: int,
    choose_omega: OmegaRule,
    source: StrikePointSource,
    *,
    contact_ready: Any = None,
    choose_offset: OffsetRule | None = None,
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
        choose_offset: the paddle's (yaw, tilt) offset from the base pre-strike rotation; asked
            again (up to :data:`OFFSET_TRIES` times) while the arm cannot reach p_s with it. None: no offset.
        record_trace: keep per-step time, paddle speed and phase (for Fig. 7; slower).

    The loop, step by step, is the control loop of the agent's stage D: read the encoders,
    ask :class:`~ttrobot.control.hitting.HittingController` for torques, command them, step.

    This is the strike data's harness, not the robot's episode (the robot never plays it; the arm is set up at
    ``q_ready``). The throw is the same physics, started later: the look-ahead flies the ball in a ball-only world on
    to :data:`LATE_START_SETTLE_S` before the swing's trigger, and the arm world takes the throw up from there (the
    ball placed at that step's state, Bullet's own, the clock at that step, the arm set at ``q_ready`` at rest) rather
    than flying it again from the launch with the arm holding still; the ball's steps to the paddle are the same floats
    (``tests/test_episode_lookahead.py``). The throw is played from the launch where that cannot hold
    (:func:`_late_start`: a spinning ball, a ball near the parked or the waiting arm) and with ``record_trace``.
    """
    from ttrobot.control.hitting import HittingController
    from ttrobot.planning.contact_ready import ContactReadyPlanner
    from ttrobot.planning.hands import OMEGA_MIRROR, Hand, mirror_offset
    from ttrobot.planning.kinematics import offset_rotation
    from ttrobot.strike.aim_prior import blade_target, contact_advance_s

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
    if est.v_s_m_s is not None:
        out.v_s_est_m_s = np.asarray(est.v_s_m_s, float)
    if est.w_s_rad_s is not None:
        out.w_s_est_rad_s = np.asarray(est.w_s_rad_s, float)
    # where the blade waits: p_s, or under the whole-table launcher where the ball meets its face (the agent's rule)
    advance = contact_advance_s(cfg)
    p0_cam = look.samples[0].p_m if look.samples else None

    def blade(R: np.ndarray | None, hand: Hand) -> np.ndarray:
        if advance < 0.0:
            return out.p_s_est_m
        normal = (contact_ready.rotations[hand] if R is None else R)[:, 2]
        return blade_target(cfg, _flight_model(cfg), v0_est, out.p_s_est_m, p0_cam, normal)

    if advance >= 0.0:
        out.contact_advance_s = advance
    # the hand is stage A's choice at its base pose (both hands' base faces share one normal); the rules' offsets and
    # velocities are a forehand's, a backhand strikes their mirror (planning/hands.py), so the data of both hands are
    # of one strike model
    q_ready, out.hand = contact_ready_q(cfg, contact_ready, blade(None, Hand.FOREHAND))
    back = out.hand is Hand.BACKHAND
    if choose_offset is not None:  # with no offset reachable at the base pose either, the offsets are still tried
        q_ready = None
        for _ in range(OFFSET_TRIES):
            offset = choose_offset(v0_est, out.p_s_est_m)
            if back:
                offset = mirror_offset(offset)
            R = None if offset == (0.0, 0.0) else offset_rotation(contact_ready.rotations[out.hand], offset[0], offset[1])
            q_ready, _ = contact_ready_q(cfg, contact_ready, blade(R, out.hand), R, out.hand)
            if q_ready is not None:
                out.aim_offset_rad = (float(offset[0]), float(offset[1]))
                break
    if q_ready is None:
        out.status = "unreachable"
        return out
    out.q_ready_rad = q_ready
    omega = choose_omega(v0_est, out.p_s_est_m)
    if omega is None:
        out.status = "no_strike"
        return out
    out.omega_requested_rad_s = np.asarray(omega, float) * (OMEGA_MIRROR if back else 1.0)
    ctrl = HittingController(cfg, arm.inverse_dynamics)
    sched = ctrl.schedule(q_ready, out.omega_requested_rad_s, out.t_s_est_s)
    if not hasattr(sched, "omega_rad_s"):
        out.status = "no_strike"
        return out
    out.omega_cmd_rad_s = sched.omega_rad_s  # type: ignore[union-attr]
    out.omega_limited = sched.limited  # type: ignore[union-attr]
    out.status = "ok"
    start = None if record_trace else _late_start(cfg, world, look.flight, q_ready, sched.t_trigger_s)  # type: ignore[union-attr]
    _run_strike(cfg, world, seed, ctrl, q_ready, out, record_trace, (look.p0, look.v0, look.w0), start)
    return out


LATE_START_SETTLE_S = 0.01
"""How long (at least) before the swing's trigger the strike's late start sets the arm at ``q_ready`` at rest and
places the ball (:func:`_late_start`): five control ticks of the hold before the swing. Measured
(``benchmarks/check_late_start.py``, 2 x 40 strikes, seed 7): the arm set at rest at ``q_ready`` stays there to the
float (|q - q_ready| <= 2e-17 rad at the trigger after the whole flight's hold), so every settle tried (2.1 to 40 ms)
gives the full hold's reading at the trigger to 8e-16 rad/s and its landings to 1e-11 mm; a longer settle only costs."""


ARM_CLEARANCE_M = 0.005
"""How far (beyond the ball's radius) the ball keeps from the bounds of each of the arm's links at ``q_ready`` up to
the late start (ten times Bullet's contact distance, ``contactBreakingThreshold``: nearer, a contact point could
form); a ball that comes nearer is thrown from the launch."""


def _late_start(cfg: Config, world: World, flight: _BallFlight | None, q_ready: np.ndarray,
                t_trigger_s: float) -> BallState | None:
    """Where the strike's arm-world throw starts: the ball-only flight's state at the last control tick at least
    :data:`LATE_START_SETTLE_S` before the trigger at which the ball is in free flight (no contact open); None: the
    throw is played from the launch (no ball-only flight: a spinning ball or one near the parked arm; no such step
    after the launch; or the ball comes near the arm's links at ``q_ready`` by then, where the held arm could meet it).

    Before that step the arm only holds ``q_ready`` while the ball flies: the ball's steps are the same floats in the
    ball-only world as in the arm world (the arm never touches it), so they are flown there, where they are cheap.
    """
    if flight is None:
        return None
    every = control_steps(cfg)
    k = math.floor((t_trigger_s - LATE_START_SETTLE_S) * cfg.sim.physics_hz) // every * every
    if k * world.dt > cfg.sim.max_episode_s:
        return None
    while k > 0 and not flight.state_at(k).free:
        k -= every
    if k <= 0:
        return None
    assert world.arm is not None
    world.arm.reset(q_ready)
    m = cfg.ball.radius_m + ARM_CLEARANCE_M
    boxes = np.array([(*a, *b) for a, b in world.arm_link_boxes()])
    lo, hi = boxes[:, :3] - m, boxes[:, 3:] + m
    p = np.array([st.p_m for st in flight.states[:k + 1]])
    near = np.all((p[:, None, :] >= lo[None]) & (p[:, None, :] <= hi[None]), axis=2)
    return None if near.any() else flight.states[k]


_FLIGHTS: dict[str, Any] = {}


def _flight_model(cfg: Config) -> Any:
    """The world's flight model (one per config and process): the blade rule's incoming velocity."""
    from ttrobot.physics.shooting import FlightModel

    key = cfg.hash()
    if key not in _FLIGHTS:
        _FLIGHTS.clear()
        _FLIGHTS[key] = FlightModel.from_config(cfg)
    return _FLIGHTS[key]


class _StrikeWatch:
    """When a strike is over, and what it did that the episode's scoring does not record; its ``__call__`` is the stop rule.

    Where the ball landed is the runner's (:meth:`ttrobot.episode.EpisodeRunner.landing_point`, the one
    definition). This adds the strike data's own end (a ball that has not met the paddle
    ``strike_lead_s`` after the predicted crossing has gone past it; a ball that meets the arm, the
    floor or the pedestal), the encoders' reading at the contact, |q|'s peaks and the optional trace.
    """

    _PHASES = {"wait": 0.0, "swing": 1.0, "brake": 2.0, "rest": 3.0}

    def __init__(self, cfg: Config, runner: Any, striker: Striker, out: StrikeOutcome, record_trace: bool) -> None:
        self.cfg, self.striker, self.out = cfg, striker, out
        self.arm = runner.arm
        self.plane_x = cfg.strike_window.plane_x_m
        self.r = cfg.ball.radius_m
        self.give_up_s = out.t_s_est_s + cfg.control.strike_lead_s
        self.trace: dict[str, list[float]] | None = {"t_s": [], "paddle_speed_m_s": [], "phase": []} if record_trace else None
        self.n_seen = len(runner.world.contacts)
        self._max_q = [abs(x) for x in self.arm.state().q_rad.tolist()]
        self._x_gone = self.plane_x - 2 * self.r
        self._t_max = cfg.sim.max_episode_s

    @property
    def max_q(self) -> np.ndarray:
        """|q|'s peaks (rad, (6,)) over the encoders' readings so far."""
        return np.array(self._max_q)

    def __call__(self, runner: Any) -> bool:
        world, arm, out = runner.world, self.arm, self.out
        # |q|'s peaks in floats (np.maximum of six costs more than the rest of the rule)
        self._max_q = list(map(max, self._max_q, map(abs, arm.state().q_rad.tolist())))
        if self.trace is not None:
            self.trace["t_s"].append(world.t)
            self.trace["paddle_speed_m_s"].append(float(np.linalg.norm(arm.paddle_velocity())))
            self.trace["phase"].append(self._PHASES[self.striker.ctrl.phase])
        met = runner.contact is not None
        contacts = world.contacts
        if len(contacts) > self.n_seen:  # (most steps start no contact)
            new = contacts[self.n_seen:]
            self.n_seen = len(contacts)
            for e in new:
                if e.kind == "ball-paddle":
                    out.paddle_contacts += 1
                    if not out.contact:
                        out.contact, out.t_contact_s = True, e.t_s
                        # the encoders' last reading before the impact (the ball's impulse slows the
                        # light wrist by up to ~0.7 rad/s within the contact step)
                        out.qd_contact_rad_s = self.striker.joints.qd_rad_s.copy()
                        out.paddle_speed_contact_m_s = float(np.linalg.norm(arm.paddle_velocity()))
                elif e.kind == "ball-net" and met:
                    out.net = True
                elif e.kind in ("ball-arm", "ball-floor", "ball-pedestal") and runner.landing_point() is None:
                    out.end_reason = ("hit_" if met else "no_contact_") + e.kind[5:]
                    return True
        if runner.landing is not None or runner.off_table is not None:
            landed = runner.landing_point()
            out.landing_kind, out.p_landing_m, out.t_landing_s = landed[0], landed[1], landed[2]
            out.end_reason = "landed" if landed[0] == "table" else "off_table"
            return True
        t = world.t
        if not met and (t > self.give_up_s or world.ball_truth_floats()[0][0] < self._x_gone):
            out.end_reason = "no_contact"
            return True
        if t >= self._t_max or (runner.done and met):
            out.end_reason = "timeout" if t >= self._t_max else runner.end_reason
            return True
        return False


def _run_strike(cfg: Config, world: World, seed: int, ctrl: Any, q_ready: np.ndarray, out: StrikeOutcome,
                record_trace: bool, launch: tuple[np.ndarray, np.ndarray, np.ndarray], start: BallState | None) -> None:
    """Throw ``seed`` again through the episode runner (the look-ahead's ``launch``), the arm set up at ``q_ready``,
    the striker playing: from the launch, or from the ball's state ``start`` (:func:`_late_start`)."""
    runner = EpisodeRunner(cfg, world, seed, q_start_rad=q_ready, target_pL_m=None, launch=launch, start=start)
    striker = Striker(ctrl)
    watch = _StrikeWatch(cfg, runner, striker, out, record_trace)
    play(runner, striker, q_ready, stop=watch)
    out.on_opponent_half = out.landing_kind == "table" and bool(out.p_landing_m[0] > cfg.table.length_m / 2)
    out.violations = len(runner.arm.violations)
    out.guard_tripped = bool(ctrl.guard_tripped.any())
    out.max_abs_q_rad = watch.max_q
    out.trace = watch.trace
    out.z_net_m = _NAN if runner.z_net_m is None else runner.z_net_m
