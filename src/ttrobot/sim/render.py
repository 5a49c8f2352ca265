"""Headless rendering of the world to frames (PyBullet's TinyRenderer), for `ttrobot demo --video`."""

from __future__ import annotations

import numpy as np
import pybullet as pb

from ttrobot.sim.world import World


class FrameGrabber:
    """Grabs an RGB frame every ``every`` physics steps from a fixed camera looking along the table."""

    def __init__(self, world: World, every: int, width: int = 640, height: int = 400) -> None:
        self.world = world
        self.every = max(1, every)
        self.width, self.height = width, height
        cfg = world.cfg
        target = [cfg.table.length_m * 0.35, cfg.table.width_m / 2, 0.1]
        self._view = pb.computeViewMatrixFromYawPitchRoll(target, 2.4, 60.0, -22.0, 0.0, 2)
        self._proj = pb.computeProjectionMatrixFOV(50.0, width / height, 0.05, 10.0)
        self.frames: list[np.ndarray] = []

    def __call__(self, world: World) -> None:
        if world.step_count % self.every:
            return
        self.frames.append(self.grab())

    def grab(self) -> np.ndarray:
        """One RGB frame (height, width, 3) of the world now."""
        _, _, rgba, _, _ = pb.getCameraImage(
            self.width, self.height, self._view, self._proj, renderer=pb.ER_TINY_RENDERER,
            physicsClientId=self.world.client,
        )
        return np.asarray(rgba, dtype=np.uint8).reshape(self.height, self.width, 4)[:, :, :3].copy()
