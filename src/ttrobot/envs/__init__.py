"""Gymnasium environments over the one episode loop: ``import ttrobot.envs`` registers ``ttrobot/TableTennis-v0``.

The entry point is a string, so registering imports neither PyBullet nor the environment's module.
"""

from __future__ import annotations

import gymnasium as gym

ENV_ID = "ttrobot/TableTennis-v0"

if ENV_ID not in gym.registry:
    gym.register(id=ENV_ID, entry_point="ttrobot.envs.table_tennis:TableTennisEnv", disable_env_checker=False)

__all__ = ["ENV_ID"]
