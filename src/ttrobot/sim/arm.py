"""The arm handle: the one door to the simulated arm (joint encoders, limits, paddle pose, motor commands).

Nothing else touches the arm's PyBullet body. During an episode the arm moves only through
:meth:`ArmHandle.command_torques` (clipped to each motor's peak torque; each drive delivers its torque up to its
motor's top speed and never drives the joint past it) or :meth:`ArmHandle.hold` (the drive's own position
loop, same torque limit). :meth:`ArmHandle.reset` places the arm and is for setting up before a launch only.

The drives are Bullet's joint motors, solved inside every physics step with the contacts and the joints:
a torque command ``tau`` is the velocity motor ``target = sign(tau) v_max, max force = |tau|``. Below top
speed the motor delivers exactly ``tau`` (it cannot reach its target within the step); where ``tau`` would carry the
joint past ``v_max`` within the step (the wrist's tiny inertia: J6 gains tens of rad/s in one step at its peak
torque), the motor gives what reaches ``v_max`` exactly, the coupling with the other joints included; at top
speed it holds it. A drive the other joints' coupling carries past its top speed (its force limit |tau| is too
small to hold it there or to brake it, or it was commanded no torque) is in the driver's speed clamp for the
following steps: the target ``sign(qd) v_max`` with the motor's full peak torque, until the next command. A
command stands until the next one (the controller's zero-order hold between its ticks, ``[control] control_hz``):
nothing of the arm is computed in Python on the physics steps between.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import pybullet as pb

from ttrobot.config import ArmConfig
from ttrobot.sim._bullet_kernel import drive_command, dynamics
from ttrobot.sim.urdf import JOINT_NAMES, PADDLE_CENTER_LINK, PADDLE_LINK

# A joint is counted over its velocity limit only past this share above it: one step of a
# saturated drive can overshoot by a fraction of a percent before the cap bites.
VELOCITY_TOLERANCE = 0.02
# A drive whose joint runs this share past its top speed is overpowered (a drive at its target sits within Bullet's
# solver tolerance of it, far below this): its speed clamp takes over (see the module docstring).
CLAMP_SHARE = 0.002
# Position limits of J5/J6 are enforced by Bullet's joint-limit constraint, which is soft by ~1e-3 rad.
POSITION_TOLERANCE_RAD = 0.01
SAFETY_NET_FACTOR = 1.25
_ZEROS6 = [0.0] * 6
_ONES6 = [1.0] * 6
_ZEROS6_ARRAY = np.zeros(6)
_ZEROS6_ARRAY.setflags(write=False)
_KP_DEFAULT = [0.1] * 6
_VELOCITY_CONTROL = pb.VELOCITY_CONTROL


class JointState(NamedTuple):
    """One reading of the joint encoders (a named tuple: made at every control tick, in 40% of a frozen dataclass's
    time)."""

    q_rad: np.ndarray
    """Joint angles, shape (6,)."""
    qd_rad_s: np.ndarray
    """Joint velocities, shape (6,)."""


@dataclass(frozen=True)
class LimitViolation:
    t_s: float
    joint: str
    what: str
    value: float
    limit: float


class _BulletArm(NamedTuple):
    """What the arm's compiled calls (:mod:`ttrobot.sim._bullet_kernel`) need: PyBullet's C functions, the client's
    handle, scratch for the C calls' results, the drives' on/off (1.0 / 0.0, as :attr:`ArmHandle._on`) and the joints'
    velocity indices."""

    functions: np.ndarray
    handle: int
    scratch: np.ndarray
    on: np.ndarray
    dofs: np.ndarray


class ArmHandle:
    """Joint states, limits, forward kinematics and motor commands of the simulated arm."""

    def __init__(self, client: int, body: int, cfg: ArmConfig, clock: Callable[[], float]) -> None:
        """``client``, ``body``: the PyBullet client and the arm's body in it; ``clock()``: the world's simulated time
        (for the limit record). The world calls :meth:`after_step` after each physics step."""
        self._c = client
        self._clock = clock
        self.body = body
        names = {pb.getJointInfo(body, j, physicsClientId=self._c)[1].decode(): j
                 for j in range(pb.getNumJoints(body, physicsClientId=self._c))}
        self.joint_ids = [names[n] for n in JOINT_NAMES]
        links = {pb.getJointInfo(body, j, physicsClientId=self._c)[12].decode(): j
                 for j in range(pb.getNumJoints(body, physicsClientId=self._c))}
        self.paddle_link = links[PADDLE_LINK]
        self.center_link = links[PADDLE_CENTER_LINK]
        self.paddle_links = {self.paddle_link, self.center_link}
        self.max_velocity = cfg.max_velocity_rad_s
        self.max_torque = cfg.max_torque_n_m
        self._neg_max_torque = -self.max_torque
        self.lower = cfg.lower_rad
        self.upper = cfg.upper_rad
        self._v_violation = self.max_velocity * (1 + VELOCITY_TOLERANCE)
        self._q_low_violation = self.lower - POSITION_TOLERANCE_RAD
        self._q_high_violation = self.upper + POSITION_TOLERANCE_RAD
        self._tau_violation = self.max_torque * (1 + 1e-9)
        self._bad = list(zip(self._v_violation.tolist(), self._q_low_violation.tolist(), self._q_high_violation.tolist(),
                             self._tau_violation.tolist()))
        """Per joint, in floats: the speed, the angles and the torque past which a step is a limit violation."""
        self._max_velocity_l = self.max_velocity.tolist()
        self._clamp_l = (self.max_velocity * (1 + CLAMP_SHARE)).tolist()
        self._max_torque_l = self.max_torque.tolist()
        self._neg_max_torque_l = self._neg_max_torque.tolist()
        self._watch = [(min(c, v), lo, hi, tau) for c, (v, lo, hi, tau) in zip(self._clamp_l, self._bad)]
        """``_bad`` with, for the speed, the lower of the clamp's and the violation's thresholds: a step of no joint
        past any of these needs neither the clamp nor a record."""
        self._bars: list[tuple[float, float, float, float, float, float]] = []
        """Per joint, ``(v, -v, q_lo, q_hi, tau, -tau)``: ``_watch``'s speed and torque each lowered to the peak so far
        (:meth:`_set_bars`). A step of every joint within them sets no new peak and needs neither the clamp nor a
        record: :meth:`after_step` looks no further."""
        self.bars_array = np.zeros((6, 6))
        """``_bars`` as an array (the compiled step's test: ``World.step``)."""
        self.kernel_watch: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None
        """When the compiled step keeps the watch (:meth:`watch_in_kernel`): the drives' on/off, the peaks (|torque|,
        |speed|), ``_watch`` and :attr:`bars_array`, as arrays; the lists then stand unused."""
        self.clamps = 0
        """How many times a drive's speed clamp took over since the records were cleared."""
        self.violations: list[LimitViolation] = []
        self._state: JointState | None = None
        self._js: tuple[tuple[float, float, tuple[float, ...], float], ...] | None = None
        """The encoders' last raw reading (Bullet's joint states), made into :class:`JointState` when asked."""
        self._jo: list[float] | None = None
        """Or the compiled step's reading (``World.step``), when ``_js`` is None: angle, speed, torque from index 16."""
        self._bullet: _BulletArm | None = None
        """The compiled calls' needs (:meth:`use_bullet_c`), or None: PyBullet's Python calls."""
        self._dyn_key: tuple[np.ndarray, np.ndarray] | None = None
        self._dyn: tuple[np.ndarray, np.ndarray] = (np.eye(6), np.zeros(6))
        self._mode = "torque"
        self._on = _ONES6
        """Per drive, 0.0 when it is idle (torque mode, commanded no torque: its motor is off), else 1.0 (a new
        command makes a new list, never changed after)."""
        self._on_step = self._on
        """``_on`` as it stood in the last physics step."""
        self._hold_q = np.zeros(6)
        self._peak_tau = [0.0] * 6
        self._peak_v = [0.0] * 6
        self._set_bars()
        # Bullet's maxJointVelocity is one number for the whole body (the last call wins), so it can
        # not hold six different limits: it is only a safety net above the fastest motor, and the
        # per-joint limits are kept by each joint's drive (its velocity motor, see command_torques).
        pb.changeDynamics(body, self.joint_ids[0], maxJointVelocity=float(SAFETY_NET_FACTOR * self.max_velocity.max()),
                          physicsClientId=self._c)
        pb.changeDynamics(body, self.paddle_link, restitution=cfg.paddle_restitution,
                          lateralFriction=cfg.paddle_lateral_friction, physicsClientId=self._c)
        # Bullet gives every joint a velocity motor at its URDF limits by default: no torque until commanded.
        self._release_motors()

    def clear_records(self) -> None:
        """Forget the limit violations and peaks recorded so far (a new episode starts)."""
        self.violations = []
        self.clamps = 0
        self._peak_tau = [0.0] * 6
        self._peak_v = [0.0] * 6
        if self.kernel_watch is not None:
            self.kernel_watch[1][:] = 0.0
        self._set_bars()

    def use_bullet_c(self, functions: np.ndarray, handle: int) -> None:
        """Make the per-tick dynamics' and the drives' PyBullet calls from compiled code (:mod:`ttrobot.sim._bullet_kernel`;
        ``World`` gives the functions and the client's handle when they are reachable): the same commands and floats."""
        dofs = np.array([pb.getJointInfo(self.body, j, physicsClientId=self._c)[4] for j in self.joint_ids], np.int32)
        self._bullet = _BulletArm(functions, handle, np.zeros(16), np.array(self._on, float), dofs)

    def drop_bullet_c(self) -> None:
        """Back to PyBullet's Python calls (the world closes: the client's handle is gone)."""
        self._bullet = None
        self.kernel_watch = None

    def tick_drives(self) -> tuple[np.ndarray, int, int, np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
        """For a tick compiled whole (:func:`ttrobot._tick_kernel.quiet_tick`: the encoders read from the compiled step's
        reading, the drives commanded): :func:`~ttrobot.sim._bullet_kernel.drive_command`'s arguments but the torques
        (the functions, the client's handle, the body, the velocity indices, the peaks, the top speeds, the drives'
        on/off), when the last step's reading is the compiled step's; else None (this tick's calls are Python's)."""
        k = self._bullet
        if k is None or self._jo is None or self._js is not None:
            return None
        return k.functions, k.handle, self.body, k.dofs, self.max_torque, self.max_velocity, k.on

    def drives_commanded(self, every: int) -> None:
        """:meth:`command_torques`' records after a compiled tick commanded the drives (``every``: its answer)."""
        if every < 0:
            raise RuntimeError("Bullet refused the drives' command: the simulator's state is lost")
        self._mode = "torque"
        assert self._bullet is not None
        self._on = _ONES6 if every else self._bullet.on.tolist()

    def watch_in_kernel(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The compiled step (``World.step``, after :meth:`use_bullet_c`) keeps the peaks and bars from now on; a step
        of a joint past a threshold comes back to :meth:`_check` (:meth:`after_kernel_step`). Returns
        :attr:`kernel_watch`, the arrays it keeps them in."""
        assert self._bullet is not None
        self.kernel_watch = (self._bullet.on, np.array([self._peak_tau, self._peak_v]), np.array(self._watch, float),
                             self.bars_array)
        return self.kernel_watch

    def _set_on(self, on: list[float]) -> None:
        """The drives' on/off (:attr:`_on`), and the compiled code's copy of it."""
        self._on = on
        k = self._bullet
        if k is not None:
            k.on[:] = on

    def _set_bars(self) -> None:
        self._bars = [self._bar(i) for i in range(6)]
        self.bars_array[:] = self._bars

    def after_kernel_step(self, o: list[float]) -> None:
        """:meth:`after_step` on the compiled step's reading ``o`` (``World.step``: each joint's angle, speed and motor
        torque from ``o[16]`` on, and ``o[34]`` 1.0 when a joint passed one of its thresholds; the peaks and bars kept
        there, :attr:`kernel_watch`): the same records."""
        self._jo = o
        self._js = None
        self._state = None
        on = self._on_step = self._on
        if o[34]:  # a joint past a threshold (the peaks and bars are the compiled step's)
            self._check(self._joint_states(), on)

    def _joint_states(self) -> tuple[tuple[float, float, tuple[float, ...], float], ...]:
        """The last step's joint states as ``pybullet.getJointStates`` gives them (angle, speed, -, motor torque)."""
        if self._js is None:
            o = self._jo
            if o is None:
                self._js = pb.getJointStates(self.body, self.joint_ids, physicsClientId=self._c)
            else:
                self._js = tuple((o[i], o[i + 1], (), o[i + 2]) for i in range(16, 34, 3))
        return self._js

    def _bar(self, i: int) -> tuple[float, float, float, float, float, float]:
        """Joint ``i``'s :attr:`_bars` at its peaks now."""
        v_watch, q_lo, q_hi, tau_bad = self._watch[i]
        v, tau = min(self._peak_v[i], v_watch), min(self._peak_tau[i], tau_bad)
        return (v, -v, q_lo, q_hi, tau, -tau)

    @property
    def applied_torque(self) -> np.ndarray:
        """The torques (N m, (6,)) the drives gave in the last physics step."""
        if self._js is None and self._jo is None:
            return np.zeros(6)
        return np.array([s[3] if on else 0.0 for s, on in zip(self._joint_states(), self._on_step)])

    @property
    def peak_abs_torque(self) -> np.ndarray:
        """The largest |torque| each drive gave since the episode began (N m, (6,))."""
        kw = self.kernel_watch
        return np.array(self._peak_tau) if kw is None else kw[1][0].copy()

    @property
    def peak_abs_velocity(self) -> np.ndarray:
        """The largest |speed| of each joint since the episode began (rad/s, (6,))."""
        kw = self.kernel_watch
        return np.array(self._peak_v) if kw is None else kw[1][1].copy()

    def _release_motors(self) -> None:
        self._set_on(_ZEROS6)
        pb.setJointMotorControlArray(self.body, self.joint_ids, pb.VELOCITY_CONTROL, targetVelocities=_ZEROS6,
                                     forces=_ZEROS6, physicsClientId=self._c)

    # ------------------------------------------------------------------ encoders
    def state(self) -> JointState:
        """The joint encoders: angles and velocities (read once per physics step; read-only arrays)."""
        if self._state is None:
            o = self._jo
            if self._js is None and o is not None:  # the compiled step's reading
                q_a = np.array((o[16], o[19], o[22], o[25], o[28], o[31]))
                qd_a = np.array((o[17], o[20], o[23], o[26], o[29], o[32]))
            else:
                s0, s1, s2, s3, s4, s5 = self._joint_states()
                q_a = np.array((s0[0], s1[0], s2[0], s3[0], s4[0], s5[0]))
                qd_a = np.array((s0[1], s1[1], s2[1], s3[1], s4[1], s5[1]))
            q_a.setflags(write=False)  # (half the time of flags.writeable = False)
            qd_a.setflags(write=False)
            self._state = JointState(q_a, qd_a)
        return self._state

    def paddle_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Blade centre (m) and rotation matrix world<-paddle (columns: handle, across, face normal)."""
        ls = pb.getLinkState(self.body, self.center_link, computeForwardKinematics=True, physicsClientId=self._c)
        rot = np.array(pb.getMatrixFromQuaternion(ls[5])).reshape(3, 3)
        return np.array(ls[4]), rot

    def paddle_velocity(self) -> np.ndarray:
        """Linear velocity of the blade centre (m/s)."""
        ls = pb.getLinkState(self.body, self.center_link, computeLinkVelocity=True,
                             computeForwardKinematics=True, physicsClientId=self._c)
        return np.array(ls[6])

    def inverse_dynamics(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """Joint torques (N m) the arm's own rigid-body model needs for ``qdd`` at ``(q, qd)``.

        This is the robot's model of itself (a real arm has one too); it does not move anything.
        """
        md = self.reading_dynamics(q, qd)
        if md is not None:
            # at an encoders' reading (the control loop's case): M(q) qdd + bias, M and the bias computed once per reading
            M, bias = md
            return M @ np.asarray(qdd, float) + bias
        tau = pb.calculateInverseDynamics(self.body, np.asarray(q, float).tolist(), np.asarray(qd, float).tolist(),
                                          np.asarray(qdd, float).tolist(), physicsClientId=self._c)
        return np.array(tau)

    def chain_parameters(self, joint_ids: tuple[int, ...] | None = None) -> dict[str, np.ndarray] | None:
        """The rigid-body parameters Bullet loaded for the arm, for a model of it (``planning.dynamics.ChainModel``):
        each link's parent, moving joint's index in the torques' order (-1: fixed), unit axis, joint frame's rotation and
        offset (from the parent's centre of mass, as Bullet gives it), mass, centre of mass and principal inertia. None
        when the body is not a fixed-base chain of revolute and fixed joints whose moving ones are the arm's six, each
        inertial frame along its link's (then Bullet's own calls stay the model). ``joint_ids``: other moving joints
        than the arm's (a test's)."""
        body, c = self.body, self._c
        ids = tuple(self.joint_ids) if joint_ids is None else tuple(joint_ids)
        nb = pb.getNumJoints(body, physicsClientId=c)
        parent = np.full(nb, -1, dtype=np.int64)
        dof = np.full(nb, -1, dtype=np.int64)
        axis, offset, com, inertia = (np.zeros((nb, 3)) for _ in range(4))
        rot = np.zeros((nb, 3, 3))
        mass = np.zeros(nb)
        base_com = np.asarray(pb.getDynamicsInfo(body, -1, physicsClientId=c)[3], float)
        for k in range(nb):
            ji = pb.getJointInfo(body, k, physicsClientId=c)
            di = pb.getDynamicsInfo(body, k, physicsClientId=c)
            kind, p = int(ji[2]), int(ji[16])
            if kind not in (pb.JOINT_REVOLUTE, pb.JOINT_FIXED) or p >= k:
                return None
            if kind == pb.JOINT_REVOLUTE:
                if k not in ids:
                    return None
                dof[k] = ids.index(k)
                a = np.asarray(ji[13], float)
                axis[k] = a / np.linalg.norm(a)
            elif k in ids:
                return None
            if np.max(np.abs(np.asarray(di[4], float) - (0.0, 0.0, 0.0, 1.0))) > 0.0:
                return None  # an inertial frame turned from its link's (not the arm's URDF)
            parent[k] = p
            rot[k] = np.asarray(pb.getMatrixFromQuaternion(ji[15]), float).reshape(3, 3)
            mass[k] = float(di[0])
            inertia[k] = np.asarray(di[2], float)
            com[k] = np.asarray(di[3], float)
            # Bullet gives the joint's frame from the parent's centre of mass: from its link frame, + the parent's
            # centre of mass (the base's for the first; a fixed base's offset never matters)
            offset[k] = np.asarray(ji[14], float) + (com[p] if p >= 0 else base_com)
        if sorted(int(d) for d in dof if d >= 0) != list(range(len(ids))):
            return None
        return {"parent": parent, "dof": dof, "axis": axis, "rot": rot, "offset": offset, "mass": mass, "com": com,
                "inertia": inertia}

    def inverse_dynamics_rows(self, Q: np.ndarray, QD: np.ndarray, QDD: np.ndarray) -> np.ndarray:
        """:meth:`inverse_dynamics` of each row of ``Q``, ``QD``, ``QDD`` (K, 6): (K, 6), the same floats (one Bullet call
        a row; no row is an encoders' reading), without the per-call argument glue (the torque timing's many calls)."""
        ID, body, c = pb.calculateInverseDynamics, self.body, self._c
        return np.array([ID(body, q, qd, qdd, physicsClientId=c)
                         for q, qd, qdd in zip(np.asarray(Q, float).tolist(), np.asarray(QD, float).tolist(),
                                               np.asarray(QDD, float).tolist())])

    def reading_dynamics(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """``(M(q), bias(q, qd))`` when ``(q, qd)`` are an encoders' reading (:meth:`state`'s arrays), else None: there
        :meth:`inverse_dynamics` is ``M @ qdd + bias`` (a controller that needs several accelerations at one reading
        makes those products itself, the same floats without the calls)."""
        key, st = self._dyn_key, self._state
        if key is not None and q is key[0] and qd is key[1]:
            return self._dyn
        if st is not None and q is st.q_rad and qd is st.qd_rad_s:
            return self._dynamics(q, qd)
        return None

    # ------------------------------------------------------------------ commands
    def command_torques(self, tau: np.ndarray) -> None:
        """Set the motor torques (N m), clipped to each motor's peak, until the next command.

        Each drive delivers its torque up to its motor's top speed and never past it (see the module docstring):
        the joint's velocity motor with the target ``sign(tau) v_max`` and the force limit ``|tau|``.
        """
        tau = np.asarray(tau, dtype=float)
        self._mode = "torque"
        k = self._bullet
        if k is not None and tau.shape == (6,):  # the same drives and command from compiled code (use_bullet_c)
            on_now = k.on
            every = drive_command(k.functions, k.handle, self.body, k.dofs, tau, self.max_torque, self.max_velocity,
                                  on_now)
            if every < 0:
                raise RuntimeError("Bullet refused the drives' command: the simulator's state is lost")
            self._on = _ONES6 if every else on_now.tolist()
            return
        tl = tau.tolist() if tau.shape == (6,) else None
        force: list[float] | None = None
        if tl is not None and 0.0 not in tl:  # (the usual command, C loops: every drive on and within its peak)
            force = list(map(abs, tl))
            if all(map(operator.le, force, self._max_torque_l)):  # (NaN fails it)
                on, target = _ONES6, list(map(math.copysign, self._max_velocity_l, tl))
            else:
                force = None
        if force is None:  # an idle drive, one past its peak or not a number: the whole command checked
            if tl is None or not math.isfinite(float(tau @ tau)):
                tl = _ZEROS6  # an unsafe command (or an absurd one: |tau| ~1e154) becomes no torque, never a crash
            on, target, force = self._drives(tl)
        self._set_on(on)
        # (all arguments positionally, the client too: the position targets (Bullet reads but does not use them in
        # velocity mode) and the gains at Bullet's own defaults, 0.1 and 1.0 (its velocity motor uses the 1.0))
        pb.setJointMotorControlArray(self.body, self.joint_ids, _VELOCITY_CONTROL, target, target, force, _KP_DEFAULT,
                                     _ONES6, self._c)

    def _drives(self, tl: list[float]) -> tuple[list[float], list[float], list[float]]:
        """The drives' ``(on, target, force)`` for the finite torques ``tl``, in floats, one pass: the clip to the peaks
        (np.minimum(np.maximum(tau, -peak), peak)), the drive's target sign(tau) v_max and its force limit |tau|; a zero
        torque is an idle drive."""
        on, target, force = [], [], []
        for x, lo, hi, v in zip(tl, self._neg_max_torque_l, self._max_torque_l, self._max_velocity_l):
            if x > 0.0:
                force.append(hi if x > hi else x)
                target.append(v)
                on.append(1.0)
            elif x < 0.0:
                force.append(-lo if x < lo else -x)
                target.append(-v)
                on.append(1.0)
            else:
                force.append(0.0)
                target.append(0.0)
                on.append(0.0)
        return on, target, force

    def hold(self, q: np.ndarray) -> None:
        """Hold ``q`` with the drives' own position loop, within their peak torque."""
        self._mode = "hold"
        self._set_on(_ONES6)
        self._hold_q = np.asarray(q, dtype=float)
        pb.setJointMotorControlArray(
            self.body, self.joint_ids, pb.POSITION_CONTROL, targetPositions=self._hold_q.tolist(),
            targetVelocities=[0.0] * 6, forces=self.max_torque.tolist(),
            positionGains=[0.3] * 6, velocityGains=[1.0] * 6, physicsClientId=self._c,
        )

    def reset(self, q: np.ndarray, qd: np.ndarray | None = None) -> None:
        """Place the arm at ``q`` (setting up before a launch only: never during an episode); a torque command
        is dropped (the drives give no torque until the next), a hold goes on."""
        qd = np.zeros(6) if qd is None else qd
        for j, qi, qdi in zip(self.joint_ids, q, qd):
            pb.resetJointState(self.body, j, float(qi), float(qdi), physicsClientId=self._c)
        self._state = self._js = self._jo = None
        if self._mode == "torque":
            self._release_motors()

    def _dynamics(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Mass matrix M(q) (6, 6) and bias torques (gravity, Coriolis) at the encoders' reading ``(q, qd)`` (the
        read-only arrays of :meth:`state`), computed once per reading (:meth:`reading_dynamics` asks)."""
        k = self._bullet
        if k is not None:  # the same two commands from compiled code (World: PyBullet's C side reachable)
            M, bias = np.empty((6, 6)), np.empty(6)
            if dynamics(k.functions, k.handle, self.body, q, qd, _ZEROS6_ARRAY, M, bias, k.scratch) != 0:
                raise RuntimeError("Bullet gave no mass matrix or bias torques for the arm: the simulator's state is lost")
            self._dyn_key, self._dyn = (q, qd), (M, bias)
            return M, bias
        c = self._c
        ql = q.tolist()
        # the rows joined into one tuple: the same 36 floats as np.array(rows), in 60% of its time
        # (all arguments positionally, the client after both calls' ``flags``, at their default 0: see after_step)
        r0, r1, r2, r3, r4, r5 = pb.calculateMassMatrix(self.body, ql, 0, c)
        M = np.array(r0 + r1 + r2 + r3 + r4 + r5).reshape(6, 6)
        bias = np.array(pb.calculateInverseDynamics(self.body, ql, qd.tolist(), _ZEROS6, 0, c))
        self._dyn_key, self._dyn = (q, qd), (M, bias)
        return M, bias

    def after_step(self) -> None:
        """After a physics step: read the encoders (for the next control tick), record peaks and limit violations.

        In Python floats on Bullet's own tuples (six joints: cheaper than making arrays every step), each joint's
        angle, speed and torque tested once against its :attr:`_bars` (its thresholds, the speed's and the torque's
        lowered to their peaks so far); only a step past one of them records peaks (:meth:`_past_bar`, ~1 step in 5 of
        an agent's episode, 1 in 30 of a hold) and, past a threshold, goes through the joints again (:meth:`_check`).
        The arrays of :meth:`state` are made only when asked.
        """
        js = self._js = pb.getJointStates(self.body, self.joint_ids, self._c)  # (the client positionally: see World.step)
        self._jo = None
        self._state = None
        on = self._on_step = self._on
        # Bullet skips a motor of force limit 0 and reports its last torque: an idle drive gave none
        for (q, v, _, tau), o, (v_hi, v_lo, q_lo, q_hi, tau_hi, tau_lo) in zip(js, on, self._bars):
            if v > v_hi or v < v_lo or q < q_lo or q > q_hi or (o and (tau > tau_hi or tau < tau_lo)):
                self._past_bar(js, on)  # (most steps no joint is: no new peak, nothing past a threshold)
                return

    def _past_bar(self, js: tuple[tuple[float, float, tuple[float, ...], float], ...], on: list[float]) -> None:
        """A step with a joint past one of its :attr:`_bars`: the peaks recorded, and a joint past a threshold
        checked (:meth:`_check`)."""
        peak_tau, peak_v, bars, past = self._peak_tau, self._peak_v, self._bars, False
        i = 0
        for s, o, (v_watch, q_lo, q_hi, tau_bad) in zip(js, on, self._watch):
            q, a_v = s[0], abs(s[1])
            a_tau = abs(s[3]) if o else 0.0
            new = False
            if a_tau > peak_tau[i]:
                peak_tau[i] = a_tau
                new = True
            if a_v > peak_v[i]:
                peak_v[i] = a_v
                new = True
            if new:
                bars[i] = self._bar(i)
            if a_v > v_watch or q < q_lo or q > q_hi or a_tau > tau_bad:
                past = True
            i += 1
        if past:
            self._check(js, on)

    def _check(self, js: tuple[tuple[float, float, tuple[float, ...], float], ...], on: list[float]) -> None:
        """A step with a joint past a threshold: each drive's speed clamp, and the limit violations recorded."""
        bad = False
        for i, (s, o, (v_bad, q_lo, q_hi, tau_bad)) in enumerate(zip(js, on, self._bad)):
            q, a_v, a_tau = s[0], abs(s[1]), abs(s[3]) if o else 0.0
            if a_v > v_bad or q < q_lo or q > q_hi or a_tau > tau_bad:
                bad = True
            if a_v > self._clamp_l[i] and self._mode == "torque":
                self._clamp(i, s[1])
        if bad:
            st = self.state()
            q_a, qd_a, tau_a = st.q_rad, st.qd_rad_s, self.applied_torque
            over_v = np.abs(qd_a) > self._v_violation
            over_q = (q_a < self._q_low_violation) | (q_a > self._q_high_violation)
            over_tau = np.abs(tau_a) > self._tau_violation
            self._record_violations(q_a, qd_a, over_v, over_q, over_tau)

    def _clamp(self, i: int, qd: float) -> None:
        """Joint ``i`` is past its top speed with its drive overpowered: hold ``v_max`` with the full peak torque."""
        self.clamps += 1
        on = list(self._on)
        on[i] = 1.0
        self._set_on(on)
        pb.setJointMotorControl2(self.body, self.joint_ids[i], pb.VELOCITY_CONTROL,
                                 targetVelocity=math.copysign(self._max_velocity_l[i], qd),
                                 force=self._max_torque_l[i], physicsClientId=self._c)

    def _record_violations(self, q: np.ndarray, qd: np.ndarray, over_v: np.ndarray, over_q: np.ndarray,
                           over_tau: np.ndarray) -> None:
        t = self._clock()
        for i in np.flatnonzero(over_v):
            self.violations.append(LimitViolation(t, JOINT_NAMES[i], "velocity", float(qd[i]), float(self.max_velocity[i])))
        for i in np.flatnonzero(over_q):
            lim = self.lower[i] if q[i] < self.lower[i] else self.upper[i]
            self.violations.append(LimitViolation(t, JOINT_NAMES[i], "position", float(q[i]), float(lim)))
        for i in np.flatnonzero(over_tau):
            self.violations.append(
                LimitViolation(t, JOINT_NAMES[i], "torque", float(self.applied_torque[i]), float(self.max_torque[i]))
            )
