"""Trajectory tracking: a computed-torque joint controller that follows a timed trajectory, then holds its end.

Sim-free: :meth:`TrajectoryTracker.torque` takes the time and the joint encoders' ``(q, qd)`` and
returns motor torques; the robot's own rigid-body model comes in as a callable (on the robot,
``ArmHandle.inverse_dynamics``, for which :meth:`TrajectoryTracker.from_config` takes the same arm's compiled model,
:class:`ttrobot.planning.dynamics.ChainModel`: Bullet's torques to rounding, the law then one compiled call a tick), as
does the trajectory (anything with ``sample(t) -> (q, qd, qdd)`` and ``duration_s``). The law, with ``e = q_d - q``:

    tau = ID(q, qd, qdd_d + kd (qd_d - qd) + kp e + ki \\int e dt) + b qd

so the model cancels gravity, inertia and coupling and each joint's error obeys
``e'' + kd e' + kp e = 0`` (critically damped for ``kd = 2 sqrt(kp)``). ``b qd`` is the motors'
viscous friction, part of the robot's model of itself (``arm.motors[*].damping_n_m_s``): the rigid-body
model leaves it out, and on J6, whose inertia is tiny, it would otherwise dominate (measured: a
0.04 rad lag at 2 rad/s without it). Gains are per unit of
acceleration (``[control] kp/kd/ki``). Torques are clipped to each motor's peak; the integral is
clamped (``track_integral_limit_rad_s``) and stops growing while a joint's torque is saturated.
After the trajectory's end the same law holds the final pose (the sample is then constant).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, Protocol

import numpy as np

from ttrobot.config import Config
from ttrobot.control._tracking_kernel import finish_torque, pd_acceleration, track, warm_up

InverseDynamics = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]
"""``(q, qd, qdd) -> tau``: joint torques (N m) the arm's model needs, all shapes (6,)."""


class TimedTrajectory(Protocol):
    duration_s: float

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...


class TrajectoryTracker:
    """Computed-torque tracking of one trajectory, started at time ``t0_s`` on the caller's clock.

    Args:
        trajectory: the timed trajectory to follow.
        inverse_dynamics: the arm's model, ``(q, qd, qdd) -> tau``.
        kp, kd, ki: per-joint gains, shape (6,), in 1/s^2, 1/s, 1/s^3.
        max_torque: per-joint peak torque (N m), shape (6,).
        integral_limit: clamp of each joint's error integral (rad s).
        friction: per-joint viscous friction (N m s/rad) added as feed-forward, shape (6,).
        t0_s: when the trajectory starts, on the clock ``torque`` is called with.
        model: the same arm's compiled model (:class:`ttrobot.planning.dynamics.ChainModel`, with its ``packed``
            form), which then stands for ``inverse_dynamics``: the whole law is one compiled call a tick.
    """

    def __init__(
        self,
        trajectory: TimedTrajectory,
        inverse_dynamics: InverseDynamics,
        kp: np.ndarray,
        kd: np.ndarray,
        ki: np.ndarray,
        max_torque: np.ndarray,
        integral_limit: float,
        friction: np.ndarray | None = None,
        t0_s: float = 0.0,
        model: Any = None,
    ) -> None:
        self.trajectory = trajectory
        self.inverse_dynamics = inverse_dynamics
        self.kp = np.asarray(kp, float)
        self.kd = np.asarray(kd, float)
        self.ki = np.asarray(ki, float)
        self.max_torque = np.asarray(max_torque, float)
        self.integral_limit = float(integral_limit)
        self.friction = np.zeros(6) if friction is None else np.asarray(friction, float)
        self.t0_s = float(t0_s)
        self._integral = np.zeros(6)
        self._t_last: float | None = None
        self._saturated = np.zeros(6, bool)
        self._uses_integral = bool(np.any(self.ki > 0))
        self._neg_max_torque = -self.max_torque
        self._consts = np.array([self.kp, self.kd, self.friction, self.max_torque])
        """The compiled law's constants (4, 6): ``[kp, kd, friction, max_torque]``; its halves the gains and the motors'
        (views: one copy of each)."""
        self._gains, self._motors = self._consts[:2], self._consts[2:]
        self._a = np.zeros(6)
        """The law's acceleration, made in place at each call (only read there: by the model's product)."""
        self._reading = getattr(getattr(inverse_dynamics, "__self__", None), "reading_dynamics", None)
        """The arm's ``(q, qd) -> (M, bias) | None`` beside its ``inverse_dynamics`` (``ArmHandle``'s), else None: at an
        encoders' reading the model is ``M @ qdd + bias`` (what ``ArmHandle.inverse_dynamics`` computes there)."""
        self._model = model if getattr(model, "packed", None) is not None else None
        """The compiled model standing for ``inverse_dynamics`` (None: ``inverse_dynamics`` itself)."""
        if self._model is not None:
            self._chain = self._model.packed
            self._scratch = np.empty(24 + 24 * self._chain[0].shape[1] + 18)
            """The fused law's work space (written before it is read at every call, so retracked trackers share it)."""
        warm_up(fused=self._model is not None)

    @classmethod
    def from_config(
        cls, cfg: Config, trajectory: TimedTrajectory, inverse_dynamics: InverseDynamics, t0_s: float = 0.0
    ) -> TrajectoryTracker:
        c = cfg.control
        tau_max = cfg.arm.max_torque_n_m
        friction = cfg.arm.damping_n_m_s
        from ttrobot.planning.dynamics import ChainModel  # noqa: PLC0415 (planning's model of the arm; only here)

        model = ChainModel.of(inverse_dynamics, cfg.sim.gravity_m_s2)
        return cls(trajectory, inverse_dynamics, np.array(c.kp), np.array(c.kd), np.array(c.ki), tau_max,
                   c.track_integral_limit_rad_s, friction, t0_s, model if isinstance(model, ChainModel) else None)

    def retrack(self, trajectory: TimedTrajectory, t0_s: float) -> TrajectoryTracker:
        """A tracker of ``trajectory`` from ``t0_s`` with this one's gains, limits and model (their arrays shared: only
        read) and its own state (integral, last call, saturation, the law's array): what :meth:`from_config` would
        build, without converting the config again (the agent starts a tracker at each stage that moves or holds)."""
        new = object.__new__(TrajectoryTracker)
        new.__dict__.update(self.__dict__)
        new.trajectory = trajectory
        new.t0_s = float(t0_s)
        new._integral = np.zeros(6)
        new._t_last = None
        new._saturated = np.zeros(6, bool)
        new._a = np.zeros(6)
        return new

    @property
    def end_time_s(self) -> float:
        """When the trajectory ends on the caller's clock (the hold starts)."""
        return self.t0_s + self.trajectory.duration_s

    def torque(self, t_s: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Motor torques (N m, shape (6,)) at time ``t_s`` for the encoder reading ``(q, qd)``.

        A non-finite reading gives zero torque rather than an unsafe command. Without the integral term (``ki`` 0,
        the configs' choice) the law is compiled (:mod:`ttrobot.control._tracking_kernel`): with the arm's compiled
        ``model`` (``from_config``'s, for an arm handle's ``inverse_dynamics``) one call a tick, the trajectory's packed
        form sampled there (else its ``sample``); without it, the arithmetic around the model's call. Both give
        :meth:`torque_numpy`'s floats (a trajectory of two shifts or more: to rounding, numpy's sum of the shifts
        being BLAS's); with the integral term, :meth:`torque_numpy`.
        """
        if self._uses_integral:
            return self.torque_numpy(t_s, q, qd)
        q = np.asarray(q, float)
        qd = np.asarray(qd, float)
        if q.shape != (6,) or qd.shape != (6,):
            return np.zeros(6)
        law = self.compiled_law()
        if law is not None:  # the whole law compiled, with the arm's compiled model
            tau = np.empty(6)
            plan, consts, ints, model, scratch = law
            if not track(tau, t_s - self.t0_s, plan, q, qd, consts, ints, model, scratch):
                return np.zeros(6)
            self._t_last = t_s
            return tau
        q_d, qd_d, qdd_d = self.trajectory.sample(t_s - self.t0_s)
        a = self._a
        if not pd_acceleration(a, q_d, qd_d, qdd_d, q, qd, self._gains):
            return np.zeros(6)  # a non-finite reading
        self._t_last = t_s
        if self._model is not None:  # (a trajectory with no packed form: the compiled model's call, a new array)
            tau = self._model(q, qd, a)
        else:
            md = None if self._reading is None else self._reading(q, qd)
            if md is not None:
                tau = md[0] @ a + md[1]  # (a new array: the law finishes in it)
            else:
                tau = np.array(self.inverse_dynamics(q, qd, a.copy()), float)  # (copies: the model's stays its own)
                if tau.shape != (6,):
                    return np.zeros(6)
        return tau if finish_torque(tau, qd, self._motors) else np.zeros(6)

    def compiled_law(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
        """What :func:`~ttrobot.control._tracking_kernel.track` takes of this tracker now: the trajectory's packed form,
        the law's constants, the compiled model (its ints and floats) and the work space; None where :meth:`torque`
        does not make that one call (the integral term, no compiled model, a trajectory with no packed form)."""
        if self._uses_integral or self._model is None:
            return None
        plan = getattr(self.trajectory, "packed", None)
        if plan is None:
            return None
        return plan, self._consts, self._chain[0], self._chain[1], self._scratch

    def ticked(self, t_s: float) -> None:
        """A tick at ``t_s`` made :meth:`compiled_law`'s call outside :meth:`torque` and its torques were finite: the
        state :meth:`torque` keeps (the last call's time) as it would have kept it."""
        self._t_last = t_s

    def torque_numpy(self, t_s: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """:meth:`torque` in numpy, with the integral term (the reference the compiled law is tested against)."""
        q = np.asarray(q, float)
        qd = np.asarray(qd, float)
        # one scalar test for both readings: any inf or nan (or absurd magnitudes) makes the sum non-finite
        if q.shape != (6,) or qd.shape != (6,) or not math.isfinite(float(q @ q + qd @ qd)):
            return np.zeros(6)
        q_d, qd_d, qdd_d = self.trajectory.sample(t_s - self.t0_s)
        e = q_d - q
        a = qdd_d + self.kd * (qd_d - qd) + self.kp * e
        if self._uses_integral:
            if self._t_last is not None:
                dt = max(t_s - self._t_last, 0.0)
                grow = ~self._saturated | (np.sign(e) != np.sign(self._integral))
                self._integral = np.where(grow, self._integral + e * dt, self._integral)
                self._integral = np.clip(self._integral, -self.integral_limit, self.integral_limit)
            a = a + self.ki * self._integral
        self._t_last = t_s
        model = self.inverse_dynamics if self._model is None else self._model
        tau = np.asarray(model(q, qd, a), float) + self.friction * qd
        if tau.shape != (6,) or not math.isfinite(float(tau @ tau)):
            return np.zeros(6)
        clipped = np.minimum(np.maximum(tau, self._neg_max_torque), self.max_torque)
        if self._uses_integral:  # (only the integral's anti-windup reads it)
            self._saturated = clipped != tau
        return clipped
