"""Wraps PyBullet's loaded arm into our own compiled model of it: the arm's rigid-body parameters, read from Bullet.

The torque timing (:func:`ttrobot.planning.timing.time_parameterize_torque`) asks the arm's model of itself for three
terms at each of 11 points of every segment it times: 33 calls of ``pybullet.calculateInverseDynamics`` (~0.13 ms of a
late plan in play). :class:`ChainModel` holds the parameters Bullet loaded for the arm (masses, centres of mass, the
principal inertias Bullet computed, the joints' frames and axes: ``getDynamicsInfo`` / ``getJointInfo``) and answers
the same ``(q, qd, qdd) -> tau`` with the compiled recursive Newton-Euler pass of
:mod:`ttrobot.planning._dynamics_kernel`, the grid's 33 in one call. Bullet's torques to rounding (~1e-15 relative,
``tests/planning/test_dynamics.py``): the robot's same model of itself, not another one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet as pb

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

    @classmethod
    def from_bullet(cls, body: int, client: int, joint_ids: tuple[int, ...], gravity_m_s2: float) -> ChainModel | None:
        """The model of Bullet's fixed-base ``body`` whose ``joint_ids`` (revolute, in the torques' order) are the
        moving joints; every other joint must be fixed. None when the body is not such a chain (a joint of another type,
        an inertial frame turned from its link's): then Bullet's own calls stay the model."""
        nb = pb.getNumJoints(body, physicsClientId=client)
        parent = np.full(nb, -1, dtype=np.int64)
        dof = np.full(nb, -1, dtype=np.int64)
        axis, offset, com, inertia = (np.zeros((nb, 3)) for _ in range(4))
        rot = np.zeros((nb, 3, 3))
        mass = np.zeros(nb)
        ipos: list[np.ndarray] = []
        for k in range(nb):
            ji = pb.getJointInfo(body, k, physicsClientId=client)
            di = pb.getDynamicsInfo(body, k, physicsClientId=client)
            kind, p = int(ji[2]), int(ji[16])
            if kind not in (pb.JOINT_REVOLUTE, pb.JOINT_FIXED) or p >= k:
                return None
            if kind == pb.JOINT_REVOLUTE:
                if k not in joint_ids:
                    return None
                dof[k] = joint_ids.index(k)
                a = np.asarray(ji[13], float)
                axis[k] = a / np.linalg.norm(a)
            elif k in joint_ids:
                return None
            if np.max(np.abs(np.asarray(di[4], float) - (0.0, 0.0, 0.0, 1.0))) > 0.0:
                return None  # an inertial frame turned from its link's (not the arm's URDF)
            parent[k] = p
            rot[k] = np.asarray(pb.getMatrixFromQuaternion(ji[15]), float).reshape(3, 3)
            mass[k] = float(di[0])
            inertia[k] = np.asarray(di[2], float)
            ipos.append(np.asarray(di[3], float))
            com[k] = ipos[-1]
            # Bullet gives the joint's frame from the parent's centre of mass: from its link frame, + the parent's
            # centre of mass (the base's for the first; a fixed base's offset never matters)
            base_com = np.asarray(pb.getDynamicsInfo(body, -1, physicsClientId=client)[3], float)
            offset[k] = np.asarray(ji[14], float) + (ipos[p] if p >= 0 else base_com)
        if sorted(int(d) for d in dof if d >= 0) != list(range(len(joint_ids))):
            return None
        return cls(parent, dof, axis, rot, offset, mass, com, inertia, np.array([0.0, 0.0, float(gravity_m_s2)]))

    @property
    def _args(self) -> tuple[np.ndarray, ...]:
        return (self.parent, self.dof, self.axis, self.rot, self.offset, self.mass, self.com, self.inertia, self.base_acc)

    def __call__(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """Joint torques (N m) for ``qdd`` at ``(q, qd)``, shapes (6,)."""
        f = np.ascontiguousarray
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
