"""A planning scene in a PyBullet client of its own: the arm and the static obstacles, queried for distances.

The reference the planner's numpy collision model (``planning/collision.py``) is validated
against: the same URDF and the same table, net, pedestal and floor as ``sim/world.py``, in a
separate DIRECT client, so queries never disturb the running simulation. It checks only the link
pairs that can touch: each collision-shaped arm link against each obstacle, the paddle and
forearm against the upper arm, and the paddle against the forearm (J5 folds it back onto it).
The simulation itself ignores contacts between neighbouring links only.
"""

from __future__ import annotations

import numpy as np
import pybullet as pb

from ttrobot.config import Config
from ttrobot.sim.urdf import JOINT_NAMES, disconnect, load_arm

# The links of the URDF that carry collision shapes, and the self pairs that can touch.
_ARM_LINKS = ("upper_arm", "forearm", "paddle")
_SELF_PAIRS = (("paddle", "upper_arm"), ("forearm", "upper_arm"), ("paddle", "forearm"))


class PlanningScene:
    """Closest distances between the arm at a configuration and the world's static obstacles.

    Use as a context manager, or call :meth:`close`.
    """

    def __init__(self, cfg: Config) -> None:
        self.cfg = cfg
        self.client = pb.connect(pb.DIRECT)
        c = self.client
        t, n, a = cfg.table, cfg.net, cfg.arm
        self.obstacles: dict[str, int] = {}
        self.obstacles["table"] = self._box([t.length_m / 2, t.width_m / 2, t.thickness_m / 2],
                                            [t.length_m / 2, t.width_m / 2, -t.thickness_m / 2])
        if n.enabled:
            self.obstacles["net"] = self._box([n.thickness_m / 2, t.width_m / 2 + n.overhang_m, n.height_m / 2],
                                              [t.length_m / 2, t.width_m / 2, n.height_m / 2])
        ped_h = a.base_xyz_m[2] + t.height_m
        self.obstacles["pedestal"] = self._box([a.pedestal_size_m / 2, a.pedestal_size_m / 2, ped_h / 2],
                                               [a.base_xyz_m[0], a.base_xyz_m[1], a.base_xyz_m[2] - ped_h / 2])
        plane = pb.createCollisionShape(pb.GEOM_PLANE, physicsClientId=c)
        self.obstacles["floor"] = pb.createMultiBody(0, plane, basePosition=[0, 0, -t.height_m], physicsClientId=c)
        self.arm = load_arm(a, c)
        joints = {pb.getJointInfo(self.arm, j, physicsClientId=c)[1].decode(): j
                  for j in range(pb.getNumJoints(self.arm, physicsClientId=c))}
        links = {pb.getJointInfo(self.arm, j, physicsClientId=c)[12].decode(): j
                 for j in range(pb.getNumJoints(self.arm, physicsClientId=c))}
        self.joint_ids = [joints[nm] for nm in JOINT_NAMES]
        self.link_ids = {nm: links[nm] for nm in _ARM_LINKS}

    def _box(self, half: list[float], pos: list[float]) -> int:
        shape = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=self.client)
        return pb.createMultiBody(0, shape, basePosition=pos, physicsClientId=self.client)

    def set_configuration(self, q: np.ndarray) -> None:
        for j, qi in zip(self.joint_ids, q):
            pb.resetJointState(self.arm, j, float(qi), 0.0, physicsClientId=self.client)

    def distances(self, q: np.ndarray, max_distance_m: float = 0.5) -> dict[tuple[str, str], float]:
        """Closest distance (m, negative = penetration) of every pair that can touch, capped at ``max_distance_m``."""
        self.set_configuration(q)
        c = self.client
        out: dict[tuple[str, str], float] = {}
        for link, li in self.link_ids.items():
            for obs, body in self.obstacles.items():
                pts = pb.getClosestPoints(self.arm, body, max_distance_m, linkIndexA=li, linkIndexB=-1, physicsClientId=c)
                out[(link, obs)] = min((p[8] for p in pts), default=max_distance_m)
        for la, lb in _SELF_PAIRS:
            pts = pb.getClosestPoints(self.arm, self.arm, max_distance_m, linkIndexA=self.link_ids[la],
                                      linkIndexB=self.link_ids[lb], physicsClientId=c)
            out[(la, lb)] = min((p[8] for p in pts), default=max_distance_m)
        return out

    def min_distance(self, q: np.ndarray, max_distance_m: float = 0.5) -> float:
        """The smallest distance over every pair that can touch (m)."""
        return min(self.distances(q, max_distance_m).values())

    def in_collision(self, q: np.ndarray) -> bool:
        return self.min_distance(q, 0.01) < 0.0

    def close(self) -> None:
        disconnect(self.client)
        self.client = -1

    def __enter__(self) -> PlanningScene:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
