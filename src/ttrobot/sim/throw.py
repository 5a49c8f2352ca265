"""One throw of the launcher with the arm idle: what the ball did, from the simulator's ground truth.

Used by ``ttrobot throw`` and by the residual data collection (where the plane crossing is the label).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from ttrobot.config import Config
from ttrobot.sim.camera import Camera, Sample
from ttrobot.sim.launcher import Launcher
from ttrobot.sim.world import ContactEvent, World


@dataclass(frozen=True)
class TimedPoint:
    t_s: float
    p_m: np.ndarray
    v_m_s: np.ndarray | None = None

    def to_json(self) -> dict[str, Any]:
        return {"t": float(self.t_s), "p": [float(x) for x in self.p_m]}


@dataclass
class ThrowResult:
    p0: np.ndarray
    v0: np.ndarray
    samples: list[Sample]
    bounce: TimedPoint | None
    plane_crossing: TimedPoint | None
    end: TimedPoint
    end_reason: str
    contacts: list[ContactEvent] = field(default_factory=list)
    w0: np.ndarray = field(default_factory=lambda: np.zeros(3))
    """Spin at launch (rad/s, world frame)."""

    def to_json(self) -> dict[str, Any]:
        return {
            "p0": [float(x) for x in self.p0],
            "v0": [float(x) for x in self.v0],
            "w0": [float(x) for x in self.w0],
            "samples": [{"t": float(s.t_s), "p": [float(x) for x in s.p_m]} for s in self.samples],
            "bounce": None if self.bounce is None else self.bounce.to_json(),
            "plane_crossing": None if self.plane_crossing is None else self.plane_crossing.to_json(),
            "end": {**self.end.to_json(), "reason": self.end_reason},
            "contacts": [_contact_json(e) for e in self.contacts],
        }


def _contact_json(e: ContactEvent) -> dict[str, Any]:
    d: dict[str, Any] = {"t": float(e.t_s), "kind": e.kind, "p": [float(x) for x in e.p_m]}
    if e.w_before_rad_s is not None:
        d["w_before"] = list(e.w_before_rad_s)
    if e.w_after_rad_s is not None:
        d["w_after"] = list(e.w_after_rad_s)
    return d


NEAR_REST_M_S = 0.051
"""A ball with a velocity component past this is not at rest (its speed is at least that, > 0.05 m/s)."""


class FlightTracker:
    """Watches the ground-truth ball each step for the plane crossing and the end of the flight."""

    def __init__(self, cfg: Config, t0: float, n_contacts_before: int = 0) -> None:
        self.cfg = cfg
        self.t0 = t0
        self.plane_x = cfg.strike_window.plane_x_m
        self.crossing: TimedPoint | None = None
        self.end: TimedPoint | None = None
        self.end_reason = ""
        self._prev: tuple[float, tuple[float, float, float], tuple[float, float, float]] | None = None
        self._n_seen = n_contacts_before
        tab = cfg.table
        self._length, self._width, self._z_floor = tab.length_m, tab.width_m, -tab.height_m
        self._z_rest, self._t_max = 2 * cfg.ball.radius_m, cfg.sim.max_episode_s

    @property
    def z_rest_m(self) -> float:
        """Below this height the ball may be at rest (its centre within a diameter of the table's plane)."""
        return self._z_rest

    @property
    def t_max_s(self) -> float:
        """The flight's time limit on its own clock (from ``t0``)."""
        return self._t_max

    def passed(self, t: float, p: tuple[float, float, float], v: tuple[float, float, float]) -> None:
        """Steps were made in which none of :meth:`update`'s tests could hold (a compiled loop's, that stops short of
        them): the last of them (its time on the world's clock, the ball's centre and velocity) is the previous step of
        the next :meth:`update`."""
        self._prev = (t - self.t0, p, v)

    def update(self, world: World) -> bool:
        """Record what happened in the last step; True when the flight is over.

        Most steps are a few float comparisons (the thresholds are the config's, taken once).
        """
        t = world.step_count * world.dt - self.t0  # (world.t)
        p, v = world.ball_truth_floats()  # floats (never changed later): kept as the previous step's
        A = np.array
        prev = self._prev
        self._prev = (t, p, v)
        if prev is not None:
            tp, pp, vp = prev
            if self.crossing is None and pp[0] >= self.plane_x > p[0]:
                s = (pp[0] - self.plane_x) / (pp[0] - p[0])
                self.crossing = TimedPoint(tp + s * (t - tp), A(pp) + s * (A(p) - A(pp)), A(vp) + s * (A(v) - A(vp)))
            if p[2] < 0.0 and pp[2] >= 0.0 and (p[0] < 0.0 or p[0] > self._length or p[1] < 0.0 or p[1] > self._width):
                s = pp[2] / (pp[2] - p[2])
                self.end = TimedPoint(tp + s * (t - tp), A(pp) + s * (A(p) - A(pp)), A(v))
                self.end_reason = "left_table_area"
        if self.end is not None:
            return True
        if len(world.contacts) > self._n_seen:  # (most steps start no contact)
            for e in world.contacts[self._n_seen:]:
                if e.kind in ("ball-floor", "ball-pedestal", "ball-arm"):
                    self.end, self.end_reason = TimedPoint(e.t_s - self.t0, np.array(e.p_m)), "hit_" + e.kind[5:]
                    return True
            self._n_seen = len(world.contacts)
        if p[2] < self._z_floor:
            self.end, self.end_reason = TimedPoint(t, A(p), A(v)), "below_floor"
            return True
        # (the speed only when no component is past 0.051 m/s, which alone makes it >= 0.05: a falling ball's steps
        # below the table's plane do not make arrays)
        if p[2] < self._z_rest and -NEAR_REST_M_S < v[0] < NEAR_REST_M_S and -NEAR_REST_M_S < v[1] < NEAR_REST_M_S \
                and -NEAR_REST_M_S < v[2] < NEAR_REST_M_S and float(np.linalg.norm(A(v))) < 0.05:
            self.end, self.end_reason = TimedPoint(t, A(p), A(v)), "at_rest"
            return True
        if t >= self._t_max:
            self.end, self.end_reason = TimedPoint(t, A(p), A(v)), "timeout"
            return True
        return False


def park_configuration() -> np.ndarray:
    """The arm straight up, clear of every ball: its pose when it does not play."""
    return np.zeros(6)


def run_throw(
    cfg: Config,
    rng: np.random.Generator,
    world: World,
    *,
    stop_after_crossing: bool = False,
    realtime: bool = False,
) -> ThrowResult:
    """Throw one ball from the launcher in ``world`` (arm parked if present) and watch it to the end.

    ``rng`` draws the launch and then the camera's noise and drops, in that order.
    """
    p0, v0, w0 = Launcher(cfg).sample(rng)
    camera = Camera(cfg.camera, rng)
    if world.arm is not None:
        world.arm.reset(park_configuration())
        world.arm.hold(park_configuration())
    world.launch_ball(p0, v0, w0)  # restarts the clock and the contact record
    n_contacts = 0
    t0 = world.t
    camera.start(t0)
    camera.observe(t0, world.ball_truth()[0], world.dt)
    tracker = FlightTracker(cfg, t0, n_contacts)
    tracker.update(world)
    while True:
        world.step()
        if realtime:
            time.sleep(world.dt)
        camera.observe(world.t, world.ball_truth_floats()[0], world.dt)
        done = tracker.update(world)
        if stop_after_crossing and tracker.crossing is not None:
            tracker.end, tracker.end_reason = TimedPoint(world.t - t0, world.ball_truth()[0]), "crossed_plane"
            done = True
        if done:
            break
    contacts = [replace(e, t_s=e.t_s - t0) for e in world.contacts[n_contacts:]]
    table = [e for e in contacts if e.kind == "ball-table"]
    bounce = TimedPoint(table[0].t_s, np.array(table[0].p_m)) if table else None
    samples = [Sample(s.t_s - t0, s.p_m) for s in camera.all_samples]
    assert tracker.end is not None
    return ThrowResult(p0, v0, samples, bounce, tracker.crossing, tracker.end, tracker.end_reason, contacts, w0)
