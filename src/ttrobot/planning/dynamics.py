"""Our own compiled model of the arm (speed: the torque timing's many calls), of the rigid-body parameters Bullet loaded.

The torque timing (:func:`ttrobot.planning.timing.time_parameterize_torque`) asks the arm's model of itself for three
terms at each of 11 points of every segment it times: 33 calls of ``pybullet.calculateInverseDynamics`` (~0.13 ms of a
late plan in play). :class:`ChainModel` holds the parameters Bullet loaded for the arm (masses, centres of mass, the
principal inertias Bullet computed, the joints' frames and axes: read by ``ArmHandle.chain_parameters``) and answers
the same ``(q, qd, qdd) -> tau`` with the compiled recursive Newton-Euler pass of
:mod:`ttrobot.planning._dynamics_kernel`, the grid's 33 in one call. Bullet's torques to rounding (~1e-15 relative,
``tests/planning/test_dynamics.py``): the robot's same model of itself, not another one.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ttrobot.planning._dynamics_kernel import grid_terms, inverse_dynamics, segment_terms


@dataclass(frozen=True)
class ChainModel:
    """A fixed-base chain's inverse dynamics (the arm's, from Bullet's body), compiled. Call it as
    ``ArmHandle.inverse_dynamics``; :meth:`grid_terms` gives the torque timing's three terms along a segment at once."""

    parent: np.ndarray
    dof: np.ndarray
    axis: np.ndarray
    rot: np.ndarray
    offset: np.ndarray
    mass: np.ndarray
    com: np.ndarray
    inertia: np.ndarray
    base_acc: np.ndarray

    def __post_init__(self) -> None:
        # read-only copies (the model is frozen; its compiled passes then have one signature, the packed form's too)
        for name in ("parent", "dof", "axis", "rot", "offset", "mass", "com", "inertia", "base_acc"):
            a = np.array(getattr(self, name), dtype=np.int64 if name in ("parent", "dof") else np.float64)
            a.flags.writeable = False
            object.__setattr__(self, name, a)

    @classmethod
    def from_arm(cls, arm: Any, gravity_m_s2: float) -> ChainModel | None:
        """The model of an arm handle's body (``ArmHandle.chain_parameters``: what Bullet loaded for it, read in
        :mod:`ttrobot.sim`, the one room that talks to PyBullet); None when the body is not a fixed-base chain of revolute
        and fixed joints (then Bullet's own calls stay the model)."""
        prm = arm.chain_parameters()
        if prm is None:
            return None
        return cls(**prm, base_acc=np.array([0.0, 0.0, float(gravity_m_s2)]))

    @classmethod
    def of(cls, dynamics: Any, gravity_m_s2: float) -> Any:
        """``dynamics`` as the compiled model of the same arm when it is an arm handle's bound ``inverse_dynamics`` (its
        body read once: :meth:`from_arm`), else ``dynamics`` itself."""
        arm: Any = getattr(dynamics, "__self__", None)
        if dynamics is None or not hasattr(arm, "chain_parameters"):
            return dynamics
        model = cls.from_arm(arm, gravity_m_s2)
        return dynamics if model is None else model

    @property
    def packed(self) -> tuple[np.ndarray, np.ndarray]:
        """The model for compiled controllers (:func:`ttrobot.planning._dynamics_kernel.packed_rnea`): the bodies'
        ``[parent, dof]`` (2, nb) int64 and their floats ``[axis, rot, offset, mass, com, inertia]`` flat, then
        ``base_acc`` (3), read-only (made at the first ask)."""
        p = self.__dict__.get("_packed")
        if p is None:
            ints = np.ascontiguousarray(np.stack([self.parent, self.dof]), dtype=np.int64)
            floats = np.concatenate([np.ravel(x) for x in (self.axis, self.rot, self.offset, self.mass, self.com,
                                                           self.inertia, self.base_acc)]).astype(np.float64)
            ints.setflags(write=False)
            floats.setflags(write=False)
            p = (ints, floats)
            object.__setattr__(self, "_packed", p)  # (a frozen dataclass: its own cache, set once)
        return p

    @property
    def _args(self) -> tuple[np.ndarray, ...]:
        return (self.parent, self.dof, self.axis, self.rot, self.offset, self.mass, self.com, self.inertia, self.base_acc)

    def __call__(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """Joint torques (N m) for ``qdd`` at ``(q, qd)``, shapes (6,). (Fresh writeable copies of the three: the kernel is
        compiled once, not once per mix of read-only arrays.)"""
        f = np.array
        return inverse_dynamics(f(q, dtype=np.float64), f(qd, dtype=np.float64), f(qdd, dtype=np.float64), *self._args)

    def segment_terms(self, qa: np.ndarray, dq: np.ndarray, s_grid: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The torque timing's ``(g, m, c)`` (G, 6) along the segment ``qa + s dq`` at ``s_grid`` (G,): gravity
        ``tau(q, 0, 0)``, ``tau(q, 0, dq) - g`` and ``tau(q, dq, 0) - g`` (:meth:`grid_terms` at numpy's
        ``qa + s_grid[:, None] * dq``, in one call)."""
        f = np.ascontiguousarray
        return segment_terms(f(qa, dtype=np.float64), f(dq, dtype=np.float64), f(s_grid, dtype=np.float64), *self._args)

    def grid_terms(self, Q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """(3G, 6): ``tau(q, 0, 0)`` at each row of ``Q`` (G, 6), then ``tau(q, 0, dq)``, then ``tau(q, dq, 0)``."""
        return grid_terms(np.ascontiguousarray(Q, dtype=np.float64), np.ascontiguousarray(dq, dtype=np.float64),
                          *self._args)


def warm_up() -> None:
    """Load (or compile) :func:`~ttrobot.planning._dynamics_kernel.inverse_dynamics` for a ``ChainModel`` call, on a
    one-body chain: a process that loads it here (``experiments.schedule.warm``, before a reproduction's steps fork)
    spares every later one."""
    model = ChainModel(np.array([-1], dtype=np.int64), np.array([0], dtype=np.int64), np.array([[0.0, 0.0, 1.0]]),
                       np.eye(3)[None], np.zeros((1, 3)), np.ones(1), np.zeros((1, 3)), np.ones((1, 3)),
                       np.array([0.0, 0.0, 9.81]))
    model(np.zeros(6), np.zeros(6), np.zeros(6))
