"""The PyBullet world: floor, table with net, pedestal, a spinning ball in air, and (optionally) the arm.

This module, with the rest of ``sim/``, is the only code that talks to PyBullet. One ``World`` owns
one PyBullet client. Physics is stepped explicitly (no sub-steps) at ``sim.physics_hz`` with the
air's force (:class:`ttrobot.physics.forces.BallAero`: linear and quadratic drag, Magnus lift on the
ball's current spin) and the spin-decay torque applied before every step, as PyBullet clears
external forces after each step. Contacts act on the spin through Bullet's friction at the contact
point (``sim/validation.py`` measures the bounce against Nakashima's slide/roll model).

Two numerical details matter for an honest trajectory (DESIGN.md, known pitfalls):

* Bullet integrates with symplectic Euler (v += a dt, then p += v dt), which for constant
  acceleration lands ``a dt t / 2`` off the true path (2 mm after 0.4 s at 960 Hz). The ball is
  therefore launched with the leapfrog half-kick ``v0 - a(v0, w0) dt / 2`` (and the spin with
  ``w0 - dw/dt dt / 2``); its stored velocity is then the velocity half a step back, and its
  positions at step times follow the flight. For constant acceleration this is exact; for a
  velocity-dependent force (drag, Magnus) the kick uses ``a`` at ``v(t)`` estimated from the stored
  half-step velocity, a second-order scheme whose error is O(dt²): measured against ``solve_ivp``
  of the same law, ≤ 1e-3 mm before the bounce (``benchmarks/check_physics.py``).
  :meth:`World.ball_truth` undoes the half step when it reports the velocity.
* Restitution is only faithful with the restitution velocity threshold and contact slop at zero,
  and Bullet multiplies the two bodies' coefficients, so the ball's are 1.0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import NamedTuple

import numpy as np
import pybullet as pb

from ttrobot.config import Config
from ttrobot.physics.forces import BallAero
from ttrobot.sim._bullet_kernel import bullet_c, paper_step
from ttrobot.sim.arm import ArmHandle
from ttrobot.sim.urdf import disconnect, load_arm


@dataclass(frozen=True)
class ContactEvent:
    """The first step of a contact between two bodies of the world."""

    t_s: float
    """Simulated time of the contact; for the ball on the table, refined within the step."""
    kind: str
    """One of ``ball-table``, ``ball-net``, ``ball-paddle``, ``ball-arm``, ``ball-floor``,
    ``ball-pedestal``, ``arm-table``, ``arm-net``, ``arm-pedestal``, ``arm-self``."""
    p_m: tuple[float, float, float]
    """World position: the ball's centre for ball contacts, the contact point otherwise."""
    w_before_rad_s: tuple[float, float, float] | None = None
    """Ball contacts: the ball's spin (world frame) at the step before the contact."""
    w_after_rad_s: tuple[float, float, float] | None = None
    """Ball contacts: its spin at the last step of the contact (after the impulse)."""


@dataclass
class _Bodies:
    floor: int = -1
    table: int = -1
    net: int = -1
    pedestal: int = -1
    ball: int = -1
    arm: int = -1
    names: dict[int, str] = field(default_factory=dict)


_WORLD_FRAME = pb.WORLD_FRAME

PARKED_BALL_Z_M = 1000.0
"""Where :meth:`World.park_ball` puts the ball: in 10 s of free fall it drops 0.5 km, still far above the scene."""


_BallFloats = tuple[tuple[float, float, float], tuple[float, float, float], tuple[float, float, float]]
"""The ball's centre (m), velocity (m/s) and spin (rad/s), world frame, as floats."""


def _reading_ball(o: list[float]) -> _BallFloats:
    """The ball's floats of a compiled step's reading (:func:`ttrobot.sim._bullet_kernel.paper_step`'s ``out`` as a
    list): its centre, the velocity at the step time and its spin."""
    return (o[0], o[1], o[2]), (o[13], o[14], o[15]), (o[10], o[11], o[12])


class BallState(NamedTuple):
    """The ball as Bullet keeps it at one step of a throw, with the world's clock there (:meth:`World.ball_state`):
    what :meth:`World.place_ball` needs for the ball's next steps to be the same floats as in the world it was read in."""

    step_count: int
    p_m: tuple[float, float, float]
    orientation: tuple[float, float, float, float]
    """Bullet's quaternion (x, y, z, w)."""
    v_stored_m_s: tuple[float, float, float]
    """Bullet's stored velocity: the leapfrog's, half a step back (see the module docstring)."""
    w_stored_rad_s: tuple[float, float, float]
    prev: _BallFloats | None
    """The world's reading of the step before (the table contact's refinement and the spin before a contact read it)."""
    free: bool
    """No contact of the ball is open at this step (only such a state can be placed: Bullet's contact manifold is not)."""


def _triple(x: np.ndarray | tuple[float, float, float]) -> tuple[float, float, float]:
    return (float(x[0]), float(x[1]), float(x[2]))


def _as_arrays(b: _BallFloats) -> tuple[tuple[np.ndarray, np.ndarray], np.ndarray]:
    """The ball's state as read-only arrays ((p, v), w) of the same floats."""
    p, v, w = np.array(b[0]), np.array(b[1]), np.array(b[2])
    p.flags.writeable = v.flags.writeable = w.flags.writeable = False
    return (p, v), w


@dataclass
class _FastStep:
    """What :func:`ttrobot.sim._bullet_kernel.paper_step` needs of one world: Bullet's C functions and the client's
    handle, the arm's body and joints, the air's constants, and its arrays (the ball now, the reading, scratch)."""

    functions: np.ndarray
    handle: int
    arm_body: int
    joints: np.ndarray
    prm: np.ndarray
    watch: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]
    """The arm's limit watch as the kernel keeps it (``ArmHandle.kernel_watch``: the same arrays); a ball-only world's
    stand-ins, never read."""
    now: np.ndarray = field(default_factory=lambda: np.zeros(6))
    out: np.ndarray = field(default_factory=lambda: np.zeros(35))
    scratch: np.ndarray = field(default_factory=lambda: np.zeros(16))

    @classmethod
    def make(cls, world: World) -> _FastStep | None:
        """The compiled step of ``world`` (in the paper's air; None in another), when PyBullet's C side is reachable;
        the arm's dynamics and drives then compiled in any air (:meth:`ArmHandle.use_bullet_c`)."""
        bc = bullet_c()
        h = None if bc is None else bc.handle(world.client)
        if bc is None or h is None:
            return None
        arm = world.arm
        if arm is not None:
            arm.use_bullet_c(bc.functions, h)
        if not world._paper_air:
            return None
        h_kick, k, g = world._kick
        prm = np.array([world._kf, h_kick, k, g])
        if arm is None:
            no_arm = (np.zeros(6), np.zeros((2, 6)), np.zeros((6, 4)), np.zeros((6, 6)))
            return cls(bc.functions, h, -1, np.zeros(6, dtype=np.int32), prm, no_arm)
        watch = arm.watch_in_kernel()
        return cls(bc.functions, h, arm.body, np.array(arm.joint_ids, dtype=np.int32), prm, watch)


class World:
    """One simulated table-tennis world on its own PyBullet client.

    Args:
        cfg: the validated config.
        with_arm: load the arm (False for ball-only throws, which run faster).
        gui: open PyBullet's window instead of the headless DIRECT mode.
    """

    def __init__(self, cfg: Config, *, with_arm: bool = True, gui: bool = False) -> None:
        self.cfg = cfg
        self.dt = 1.0 / cfg.sim.physics_hz
        self._gui = gui
        self.client = pb.connect(pb.GUI if gui else pb.DIRECT)
        self._aero = BallAero.from_config(cfg)
        self._mass = cfg.ball.mass_kg
        self._inertia = 2.0 / 3.0 * cfg.ball.mass_kg * cfg.ball.radius_m**2  # hollow shell
        a = self._aero
        self._paper_air = a.linear_only and not a.k_spin_1_s
        """The paper's air (linear drag, no spin decay): the per-step force and the half kick in floats."""
        self._kf = -(a.k_lin_1_s * self._mass)
        self._kick = (0.5 * self.dt, -a.k_lin_1_s, a.g_m_s2)
        self._linear = a.linear_only
        self._spin_decay = bool(a.k_spin_1_s)
        """The air's law as two flags, read every step (``BallAero.linear_only`` is a property)."""
        self.step_count = 0
        self.contacts: list[ContactEvent] = []
        self._touching: set[tuple[str, int]] = set()
        self._open_ball: dict[str, int] = {}  # ball contact kind -> its index in self.contacts
        self._b = _Bodies()
        self._build(with_arm)
        self._ball_id = self._b.ball
        self._now: _BallFloats = ((0.0,) * 3, (0.0,) * 3, (0.0,) * 3)
        """The ball's position, velocity and spin now, as floats (what every step needs; arrays only when asked)."""
        self._raw: tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...], tuple[float, ...]] | None = ((), (), (), ())
        """Bullet's own ball state now: position, orientation, stored velocity and spin (:meth:`ball_state`); None: in
        ``_raw_list``, the compiled step's reading."""
        self._raw_list: list[float] = []
        self._now_arrays: tuple[tuple[np.ndarray, np.ndarray], np.ndarray] | None = None
        self._prev: _BallFloats | None = None
        """The same at the step before (None right after a launch)."""
        self.arm: ArmHandle | None = (ArmHandle(self.client, self._b.arm, cfg.arm, lambda: self.t)
                                      if with_arm else None)
        self._fast: _FastStep | None = None
        self._fast = _FastStep.make(self)
        self._read_ball()

    # ------------------------------------------------------------------ building
    def _build(self, with_arm: bool) -> None:
        c, cfg = self.client, self.cfg
        pb.resetSimulation(physicsClientId=c)
        pb.setPhysicsEngineParameter(
            fixedTimeStep=self.dt,
            numSubSteps=0,
            numSolverIterations=cfg.sim.solver_iterations,
            restitutionVelocityThreshold=0.0,
            contactSlop=0.0,
            # Measured here: with Bullet's default 2 cm contact margin, speculative contacts and
            # penetration recovery made the table's bounce coefficient swing from 0.46 to 0.78 with
            # drop height; with contacts made only on touching and no ERP push-out it is 0.751-0.754.
            contactBreakingThreshold=0.0005,
            contactERP=0.0,
            erp=0.0,
            deterministicOverlappingPairs=1,
            enableConeFriction=1,
            physicsClientId=c,
        )
        pb.setGravity(0.0, 0.0, -cfg.sim.gravity_m_s2, physicsClientId=c)
        if self._gui:
            pb.configureDebugVisualizer(pb.COV_ENABLE_GUI, 0, physicsClientId=c)
            pb.resetDebugVisualizerCamera(2.6, 50.0, -25.0, [0.9, 0.765, 0.0], physicsClientId=c)
        t = cfg.table
        b = self._b
        # floor
        floor_shape = pb.createCollisionShape(pb.GEOM_PLANE, physicsClientId=c)
        b.floor = pb.createMultiBody(0, floor_shape, basePosition=[0, 0, -t.height_m], physicsClientId=c)
        # table top (legs are not modelled: nothing reaches under the table)
        half = [t.length_m / 2, t.width_m / 2, t.thickness_m / 2]
        b.table = self._static_box(half, [t.length_m / 2, t.width_m / 2, -t.thickness_m / 2], [0.05, 0.25, 0.45, 1])
        self._surface(b.table, t.restitution, t.lateral_friction, t.spinning_friction, t.rolling_friction)
        # net
        if cfg.net.enabled:
            n = cfg.net
            half_n = [n.thickness_m / 2, t.width_m / 2 + n.overhang_m, n.height_m / 2]
            b.net = self._static_box(half_n, [t.length_m / 2, t.width_m / 2, n.height_m / 2], [0.95, 0.95, 0.95, 0.7])
            self._surface(b.net, n.restitution, 0.3, 0.0, 0.0)
        # pedestal under the arm's base, from the floor to the base
        a = cfg.arm
        ped_h = a.base_xyz_m[2] + t.height_m
        half_p = [a.pedestal_size_m / 2, a.pedestal_size_m / 2, ped_h / 2]
        b.pedestal = self._static_box(
            half_p, [a.base_xyz_m[0], a.base_xyz_m[1], a.base_xyz_m[2] - ped_h / 2], [0.3, 0.3, 0.3, 1]
        )
        # ball
        ball = cfg.ball
        shape = pb.createCollisionShape(pb.GEOM_SPHERE, radius=ball.radius_m, physicsClientId=c)
        vis = pb.createVisualShape(pb.GEOM_SPHERE, radius=ball.radius_m, rgbaColor=[1, 0.55, 0.1, 1], physicsClientId=c)
        b.ball = pb.createMultiBody(
            ball.mass_kg, shape, vis, basePosition=[t.length_m, t.width_m / 2, 0.3],
            useMaximalCoordinates=True, physicsClientId=c,
        )
        inertia = self._inertia
        # PyBullet zeroes a maximal-coordinates body's mass when only its inertia is changed: set both.
        pb.changeDynamics(
            b.ball, -1, mass=ball.mass_kg, localInertiaDiagonal=[inertia] * 3, restitution=ball.restitution,
            lateralFriction=ball.lateral_friction, spinningFriction=ball.spinning_friction,
            rollingFriction=ball.rolling_friction, linearDamping=0.0, angularDamping=0.0,
            ccdSweptSphereRadius=ball.radius_m * 0.9, activationState=pb.ACTIVATION_STATE_DISABLE_SLEEPING,
            physicsClientId=c,
        )
        b.names = {b.floor: "floor", b.table: "table", b.net: "net", b.pedestal: "pedestal"}
        if with_arm:
            b.arm = load_arm(a, c, flags=pb.URDF_USE_SELF_COLLISION | pb.URDF_USE_SELF_COLLISION_EXCLUDE_PARENT)
            b.names[b.arm] = "arm"
            # EXCLUDE_PARENT: only a link and its parent are not checked (EXCLUDE_ALL_PARENTS would
            # switch off every pair of a serial chain, so that no arm-self contact could ever be seen)
            # the base sits on the pedestal by construction: that contact is not an event
            pb.setCollisionFilterPair(b.arm, b.pedestal, -1, -1, 0, physicsClientId=c)

    def _static_box(self, half: list[float], pos: list[float], rgba: list[float]) -> int:
        c = self.client
        shape = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=c)
        vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=half, rgbaColor=rgba, physicsClientId=c)
        return pb.createMultiBody(0, shape, vis, basePosition=pos, physicsClientId=c)

    def _surface(self, body: int, e: float, mu: float, spin: float, roll: float) -> None:
        pb.changeDynamics(
            body, -1, restitution=e, lateralFriction=mu, spinningFriction=spin, rollingFriction=roll,
            physicsClientId=self.client,
        )

    # ------------------------------------------------------------------ ball
    def _ball_accel(self, v: np.ndarray, w: np.ndarray) -> np.ndarray:
        return self._aero.acceleration(v, w)

    def launch_ball(self, p0: np.ndarray, v0: np.ndarray, w0: np.ndarray | None = None) -> None:
        """Launch: the ball at ``p0`` moving at ``v0`` with spin ``w0`` (m, m/s, rad/s, world frame;
        no spin when None); starts a new episode.

        The clock restarts at t = 0 and the contact record and the arm's limit record are cleared,
        so that a world reused for many throws gives each the same numbers as a fresh world.
        """
        self.step_count = 0
        self.contacts = []
        self._open_ball = {}
        if self.arm is not None:
            self.arm.clear_records()
        w = np.zeros(3) if w0 is None else np.asarray(w0, float)
        v_stored = v0 - 0.5 * self.dt * self._ball_accel(np.asarray(v0, float), w)
        w_stored = w - 0.5 * self.dt * self._aero.spin_rate(w) if self._aero.k_spin_1_s else w
        pb.resetBasePositionAndOrientation(self._b.ball, list(map(float, p0)), [0, 0, 0, 1], physicsClientId=self.client)
        pb.resetBaseVelocity(self._b.ball, list(map(float, v_stored)), list(map(float, w_stored)),
                             physicsClientId=self.client)
        self._touching = {k for k in self._touching if not k[0].startswith("ball")}
        self._prev = None
        self._read_ball()

    def arm_link_boxes(self) -> list[tuple[tuple[float, ...], tuple[float, ...]]]:
        """The arm's links' bounds (lower, upper corner; m) now, as Bullet's broadphase has them (base first)."""
        body, c = self.body_ids.arm, self.client
        return [pb.getAABB(body, link, physicsClientId=c) for link in range(-1, pb.getNumJoints(body, physicsClientId=c))]

    def ball_state(self) -> BallState:
        """The ball's state now as Bullet keeps it, with the clock (for :meth:`place_ball`; the data harness's late start)."""
        raw = self._raw
        if raw is None:  # (the compiled step's reading)
            o = self._raw_list
            raw = self._raw = ((o[0], o[1], o[2]), (o[3], o[4], o[5], o[6]), (o[7], o[8], o[9]), (o[10], o[11], o[12]))
        pos, orn, vel, ang = raw
        return BallState(self.step_count, pos, orn, vel, ang, self._prev, not self._open_ball)  # type: ignore[arg-type]

    def place_ball(self, state: BallState) -> None:
        """Go on with a throw read in another world of this config (:meth:`ball_state`): the ball set to Bullet's state
        there (position, orientation, stored velocity and spin), the clock at its step; a new episode starts as
        :meth:`launch_ball` starts one (the contact and limit records cleared).

        For the strike data's harness only (the throw is the same physics, started later): in the paper's air (no
        spin decay, no lift) and with no contact open, its next steps are the same floats as they are in the world the
        state was read in (``tests/test_episode_lookahead.py``); a spinning ball in lab.toml's air may be an ulp off
        (measured: 3 of 20 throws 1e-16 m off 100 steps on, a used world's past, see ``episode._look_ahead_ball_only``).
        """
        if not state.free:
            raise ValueError("a ball in contact cannot be placed (Bullet's contact manifold is not part of the state)")
        self.step_count = state.step_count
        self.contacts = []
        self._open_ball = {}
        if self.arm is not None:
            self.arm.clear_records()
        c, ball = self.client, self._b.ball
        pb.resetBasePositionAndOrientation(ball, list(state.p_m), list(state.orientation), physicsClientId=c)
        pb.resetBaseVelocity(ball, list(state.v_stored_m_s), list(state.w_stored_rad_s), physicsClientId=c)
        self._touching = {k for k in self._touching if not k[0].startswith("ball")}
        self._prev = state.prev
        self._read_ball()

    def park_ball(self) -> None:
        """No ball in play: the ball is set at rest high above the scene (it falls freely, far from every body),
        and a new episode starts as :meth:`launch_ball` starts one (clock at 0, records cleared).

        For runs of the arm alone (the planners' executions): the scene, the clock and the stepping stay those
        of a throw, so the arm is moved and checked exactly as in play.
        """
        c = self.cfg
        self.launch_ball(np.array([c.table.length_m / 2, c.table.width_m / 2, PARKED_BALL_Z_M]), np.zeros(3))

    def ball_truth(self) -> tuple[np.ndarray, np.ndarray]:
        """Ground-truth ball centre (m) and velocity (m/s) now.

        For labels, scoring and the camera model only: robot code never receives this.
        """
        return self._ball_now[0].copy(), self._ball_now[1].copy()

    def ball_truth_view(self) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`ball_truth` without the copies: read-only arrays, never changed later (each step makes new ones)."""
        return self._ball_now

    def ball_truth_floats(self) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """:meth:`ball_truth` as two tuples of floats, for the per-step scoring and the camera model (the same values;
        making arrays every step costs more than the step's physics)."""
        return self._now[0], self._now[1]

    def ball_spin(self) -> np.ndarray:
        """Ground-truth angular velocity of the ball now (rad/s, world frame); labels and records only."""
        return self._spin_now.copy()

    @property
    def _ball_now(self) -> tuple[np.ndarray, np.ndarray]:
        return self._arrays()[0]

    @property
    def _spin_now(self) -> np.ndarray:
        return self._arrays()[1]

    def _arrays(self) -> tuple[tuple[np.ndarray, np.ndarray], np.ndarray]:
        """The ball's state now as read-only arrays (made once per step, when first asked)."""
        if self._now_arrays is None:
            self._now_arrays = _as_arrays(self._now)
        return self._now_arrays

    def _read_ball(self) -> None:
        """The ball's state now, from Bullet's (the velocity half a step on: see the module docstring); Bullet's own
        kept for :meth:`ball_state`."""
        ball, c = self._ball_id, self.client
        # (the per-step calls take the client positionally: the keywords' parsing costs ~0.2 µs a call)
        pos, orn = pb.getBasePositionAndOrientation(ball, c)
        vel, ang = pb.getBaseVelocity(ball, c)
        self._raw = (pos, orn, vel, ang)
        if self._paper_air:
            # the paper's law in floats, the same operations in the same order as the arrays' below (bit for bit):
            # a = -k v, a_z -= g; v + (dt / 2) a. Three-element numpy ops cost more than the step's physics.
            h, k, g = self._kick
            vx, vy, vz = vel
            self._now = (pos, (vx + h * (k * vx), vy + h * (k * vy), vz + h * (k * vz - g)), ang)
            self._now_arrays = None
            if self._fast is not None:  # the compiled step goes on from here
                self._fast.now[:] = (*pos, *self._now[1])
            return
        v, w = np.array(vel), np.array(ang)
        if self._aero.k_spin_1_s:
            w = w + 0.5 * self.dt * self._aero.spin_rate(w)
        v = v + 0.5 * self.dt * self._ball_accel(v, w)
        p = np.array(pos)
        self._now = (pos, tuple(v.tolist()), tuple(w.tolist()))
        p.flags.writeable = v.flags.writeable = False
        self._now_arrays = ((p, v), w)

    @property
    def t(self) -> float:
        """Simulated time (s) since the last launch."""
        return self.step_count * self.dt

    @property
    def kernel_reading(self) -> np.ndarray | None:
        """The compiled step's reading array (the ball now, the contacts, each joint's angle, speed and motor torque
        from index 16), overwritten by each step; None where the step is Python's."""
        return None if self._fast is None else self._fast.out

    @property
    def body_ids(self) -> _Bodies:
        return self._b

    # ------------------------------------------------------------------ stepping
    def step(self) -> None:
        """Advance one physics step: drag on the ball, the drives on their standing commands, then contacts.

        In the paper's air the step's PyBullet calls are made from compiled code (:mod:`ttrobot.sim._bullet_kernel`:
        the same commands, the same floats) when the PyBullet module's C side is reachable; else from here."""
        fast = self._fast
        if fast is not None:
            self._prev = self._now
            on, peaks, watch, bars = fast.watch
            n = paper_step(fast.functions, fast.handle, self._ball_id, fast.arm_body, fast.joints, fast.prm, fast.now,
                           fast.out, on, peaks, watch, bars, fast.scratch)
            self._after_fast_step(n)
            return
        c, ball = self.client, self._ball_id
        now = self._prev = self._now
        # leapfrog: the kick from v(t - dt/2) to v(t + dt/2) uses the air's force at the step time t
        if self._linear:  # -(c_air / m * m) v, in floats as BallAero.force_n computes it (bit for bit)
            kf, v_now = self._kf, now[1]
            pb.applyExternalForce(ball, -1, (kf * v_now[0], kf * v_now[1], kf * v_now[2]), now[0], _WORLD_FRAME, c)
        else:
            (_, v), w = self._arrays()
            pb.applyExternalForce(ball, -1, self._aero.force_n(v, w, self._mass).tolist(), now[0], _WORLD_FRAME, c)
        if self._spin_decay:
            torque = self._inertia * self._aero.spin_rate(self._spin_now)
            pb.applyExternalTorque(ball, -1, torque.tolist(), _WORLD_FRAME, c)
        pb.stepSimulation(c)
        self.step_count += 1
        self._read_ball()
        # (getContactPoints' defaults positionally: any bodies, any links; most steps nothing touches anything, nor
        # did at the last: no event starts or ends)
        if self._touching or self._open_ball or pb.getContactPoints(-1, -1, -2, -2, c):
            self._record_contacts()
        arm = self.arm
        if arm is not None:
            arm.after_step()

    def _after_fast_step(self, n: int) -> None:
        """The records of a compiled step (its reading in the fast step's ``out``, ``n`` its contact points)."""
        if n < 0:
            raise RuntimeError(f"Bullet refused a command of the physics step (code {n}): the simulator's state is lost")
        fast = self._fast
        assert fast is not None
        self.step_count += 1
        o = fast.out.tolist()
        self._now = _reading_ball(o)
        self._now_arrays = None
        self._raw = None
        self._raw_list = o
        if self._touching or self._open_ball or n:
            self._record_contacts()
        arm = self.arm
        if arm is not None:
            arm.after_kernel_step(o)

    def compiled_steps(self) -> _FastStep | None:
        """The compiled step's needs, when several steps may be made by one compiled loop (the paper's air compiled, no
        ball contact going on: a step of one needs its records in Python): :func:`ttrobot._tick_kernel.quiet_steps`,
        after which :meth:`after_compiled_steps`. Else None."""
        if self._fast is None or self._touching or self._open_ball:
            return None
        return self._fast

    def after_compiled_steps(self, k: int, n: int, before: np.ndarray) -> None:
        """``k`` >= 1 steps were made by a compiled loop from :meth:`compiled_steps`, all but the last without contact
        points (their records none): the clock moved on, the ball as the step before the last left it (``before``, its
        reading), and the last step's records made as :meth:`step` makes them (``n``: its contact points; a last step
        with none and no joint past a threshold makes none)."""
        if k >= 2:
            self.step_count += k - 1
            self._now = _reading_ball(before.tolist())
        self._prev = self._now
        self._after_fast_step(n)

    def ball_before_floats(self) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """:meth:`ball_truth_floats` at the step before the last (the last's before a launch)."""
        b = self._now if self._prev is None else self._prev
        return b[0], b[1]

    def _record_contacts(self) -> None:
        c, b = self.client, self._b
        now: set[tuple[str, int]] = set()
        events: list[tuple[str, int, tuple[float, float, float]]] = []
        for cp in pb.getContactPoints(bodyA=b.ball, physicsClientId=c):
            other, link = cp[2], cp[4]
            if other == b.arm:
                kind = "ball-paddle" if self.arm is not None and link in self.arm.paddle_links else "ball-arm"
            else:
                kind = "ball-" + b.names.get(other, "other")
            now.add((kind, 0))
        if b.arm >= 0:
            for cp in pb.getContactPoints(bodyA=b.arm, physicsClientId=c):
                other = cp[2]
                if other == b.ball:
                    continue
                kind = "arm-self" if other == b.arm else "arm-" + b.names.get(other, "other")
                key = (kind, cp[3] * 64 + cp[4])
                if key not in now:
                    now.add(key)
                    events.append((kind, key[1], tuple(cp[5])))
        ball_pos = self._now[0]
        w_now = _triple(self._now[2])
        for kind, i in list(self._open_ball.items()):
            if (kind, 0) in now:  # the contact goes on: its spin after is that of this step
                self.contacts[i] = replace(self.contacts[i], w_after_rad_s=w_now)
            else:
                del self._open_ball[kind]
        for key in sorted(now - self._touching):
            kind = key[0]
            if kind.startswith("ball"):
                t, p = self.t, (float(ball_pos[0]), float(ball_pos[1]), float(ball_pos[2]))
                if kind == "ball-table" and self._prev is not None:
                    t, p = self._refine_table_contact(self._prev)
                w_before = w_now if self._prev is None else _triple(self._prev[2])
                self._open_ball[kind] = len(self.contacts)
                self.contacts.append(ContactEvent(t, kind, p, w_before, w_now))
            else:
                p = next(e[2] for e in events if e[0] == kind and e[1] == key[1])
                self.contacts.append(ContactEvent(self.t, kind, p))
        self._touching = now

    def _refine_table_contact(self, prev: _BallFloats) -> tuple[float, tuple[float, float, float]]:
        """When within the last step (from the state ``prev`` before it) the ball's centre came down to z = r
        (ballistic interpolation)."""
        (p, v), w = _as_arrays(prev)
        a = self._ball_accel(v, w)
        r = self.cfg.ball.radius_m
        # z(tau) = p_z + v_z tau + a_z tau^2 / 2 = r
        A, B, C = 0.5 * a[2], v[2], p[2] - r
        # the contact is found at the start of the step in which the ball already overlaps the
        # table, so the touch happened within one step before or after the previous state
        tau = 0.0
        disc = B * B - 4 * A * C
        if A != 0.0 and disc >= 0.0:
            roots = [(-B - math.sqrt(disc)) / (2 * A), (-B + math.sqrt(disc)) / (2 * A)]
            ok = [x for x in roots if -self.dt <= x <= self.dt]
            tau = min(ok, key=abs) if ok else 0.0
        t0 = self.t - self.dt
        q = p + v * tau + 0.5 * a * tau * tau
        return t0 + tau, (float(q[0]), float(q[1]), float(q[2]))

    def events(self, kind: str) -> list[ContactEvent]:
        return [e for e in self.contacts if e.kind == kind]

    def close(self) -> None:
        self._fast = None  # (the compiled calls hold the client's handle: a closed world's step is PyBullet's error)
        if self.arm is not None:
            self.arm.drop_bullet_c()
        disconnect(self.client)
        self.client = -1

    def __enter__(self) -> World:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
