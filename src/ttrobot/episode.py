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
) -> EpisodeResult:
    """Play one throw for ``seed``: launch, let ``agent`` act every step, score the result.

    The episode ends at the landing (the first table contact after the paddle), when the ball
    leaves the table's area or falls to the floor, or at ``sim.max_episode_s``; with
    ``after_landing_s`` it goes on that long after the landing (to watch the arm return).
    ``on_step(world)`` is called after every physics step (rendering, real-time pacing).
    """
    assert world.arm is not None, "an episode needs the arm"
    arm = world.arm
    rng_launch, rng_camera, _ = episode_streams(seed)
    p0, v0, w0 = Launcher(cfg.launcher).sample(rng_launch)
    camera = Camera(cfg.camera, rng_camera)
    arm.reset(np.asarray(q_start_rad, float))
    agent.begin(np.asarray(q_start_rad, float), target_pL_m)
    world.launch_ball(p0, v0, w0)
    camera.start(world.t)
    camera.observe(world.t, world.ball_truth()[0], world.dt)
    tracker = FlightTracker(cfg, world.t)
    tracker.update(world)
    half = cfg.table.length_m / 2
    contact: Any = None
    landing: Any = None
    t_stop: float | None = None
    trace: dict[str, list[float]] | None = {"t_s": [], "paddle_speed_m_s": [], "stage": []} if record_trace else None
    n_seen = 0
    while True:
        tau = agent.control(world.t, camera.delivered(world.t), arm.state())
        arm.command_torques(tau)
        world.step()
        camera.observe(world.t, world.ball_truth()[0], world.dt)
        done = tracker.update(world)
        for e in world.contacts[n_seen:]:
            if e.kind == "ball-paddle" and contact is None:
                contact = e
            elif e.kind == "ball-table" and contact is not None and landing is None:
                landing = e
        n_seen = len(world.contacts)
        if on_step is not None:
            on_step(world)
        if trace is not None:
            trace["t_s"].append(world.t)
            trace["paddle_speed_m_s"].append(float(np.linalg.norm(arm.paddle_velocity())))
            trace["stage"].append(getattr(agent, "stage_name", ""))  # type: ignore[arg-type]
        if landing is not None and t_stop is None:
            t_stop = world.t + after_landing_s
        if t_stop is not None and world.t >= t_stop:
            break
        if done and landing is None:
            break
    rec = agent.record()
    target = None if target_pL_m is None else [float(x) for x in target_pL_m]
    landing_xy = None if landing is None else [float(landing.p_m[0]), float(landing.p_m[1])]
    on_table = landing is not None and 0.0 <= landing.p_m[0] <= cfg.table.length_m and 0.0 <= landing.p_m[1] <= cfg.table.width_m
    returned = bool(on_table and landing.p_m[0] > half and not rec.get("failure"))
    err = None
    if returned and target is not None and landing_xy is not None:
        err = math.hypot(landing_xy[0] - target[0], landing_xy[1] - target[1])
    outcome = _outcome(rec, contact, landing, returned, world, half)
    c = tracker.crossing
    return EpisodeResult(
        seed=seed,
        p0_m=[float(x) for x in p0],
        v0_m_s=[float(x) for x in v0],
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
        end_reason="landed" if landing is not None else tracker.end_reason,
        collisions=[e.kind for e in world.contacts if e.kind in ARM_COLLISION_KINDS],
        limit_violations=len(arm.violations),
        violations=[dict(v.__dict__) for v in arm.violations[:5]],
        agent=rec,
        duration_s=float(world.t),
        trace=trace,
    )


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
