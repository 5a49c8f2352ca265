"""The paper's agent as a scripted policy of ``ttrobot/TableTennis-v0``: observations in, normalised torques out.

It sees what any policy of the env sees. The observation holds the last K camera samples; the
policy keeps every sample it has been shown (a new one has a later time stamp), which rebuilds
the list of delivered samples that :func:`ttrobot.episode.run_episode` hands the agent, as long as
no more than K samples arrive within one env step (one does, at the robot's own rate).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ttrobot.sim.arm import JointState
from ttrobot.sim.camera import Sample


class AgentPolicy:
    """Drive the env with an :class:`ttrobot.agent.Agent` (e.g. ``Player(cfg, models).agent``).

    Call :meth:`reset` with the first observation of each episode, then ``policy(obs)`` every step.

    Args:
        agent: the agent (its ``begin``, ``control`` and ``record``).
        max_torque_n_m: the motors' peak torques (the env's ``max_torque_n_m``), to normalise the action.
    """

    def __init__(self, agent: Any, max_torque_n_m: np.ndarray) -> None:
        self.agent = agent
        self.max_torque_n_m = np.asarray(max_torque_n_m, float)
        self._samples: list[Sample] = []

    def reset(self, obs: dict[str, np.ndarray]) -> None:
        self._samples = []
        self._take(obs)
        self.agent.begin(np.asarray(obs["q_rad"], float), np.asarray(obs["target_m"], float))

    def _take(self, obs: dict[str, np.ndarray]) -> None:
        t_last = self._samples[-1].t_s if self._samples else -np.inf
        for row, ok in zip(obs["camera"], obs["camera_valid"]):
            if ok and row[0] > t_last:
                self._samples.append(Sample(float(row[0]), np.array(row[1:], float)))
                t_last = float(row[0])

    def __call__(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        self._take(obs)
        joints = JointState(np.asarray(obs["q_rad"], float), np.asarray(obs["qd_rad_s"], float))
        tau = np.asarray(self.agent.control(float(obs["t_s"][0]), list(self._samples), joints), float)
        return np.clip(tau / self.max_torque_n_m, -1.0, 1.0)

    def record(self) -> dict[str, Any]:
        """What the agent recorded in this episode (its failure, if any, voids a return in ``evaluate``)."""
        rec: dict[str, Any] = self.agent.record()
        return rec
