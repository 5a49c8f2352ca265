"""The Gymnasium environment ``ttrobot/TableTennis-v0``: one throw per episode, on the one episode loop's mechanics.

Each step drives :class:`ttrobot.episode.EpisodeRunner` (the same world, launcher, camera, arm
handle and contact scoring as :func:`ttrobot.episode.run_episode`, which ``evaluate`` plays), so
a policy here meets exactly the balls of ``evaluate`` for the same throw seeds.

**Observation** (a ``Dict``; only what the robot may see, never the simulator's ball state):

* ``t_s`` (1,): the time since the launch, s;
* ``camera`` (K, 4): the last K camera samples delivered by now, rows ``(t_s, x, y, z)`` (exposure
  time in s on the episode's clock, ball centre in m, world frame), oldest first; rows not yet
  filled are zero;
* ``camera_valid`` (K,): 1 for the rows that hold a sample;
* ``q_rad`` (6,), ``qd_rad_s`` (6,): the joint encoders;
* ``target_m`` (2,): where on the opponent's half the ball should land (x, y).

**Action** (6,) in [-1, 1]: each motor's torque as a fraction of its peak torque. The drives never carry a
joint past its top speed, as for every controller; they hold the action over the env step's physics steps.

**Reward** (sparse, documented in the README): ``contact_reward`` (1.0) on the step the ball
first touches the paddle; on the step of the first table contact after the paddle, if it is on
the opponent's half, ``return_reward`` (1.0) plus ``landing_reward * exp(-d^2 / (2 sigma^2))``
(1.0, sigma = ``landing_sigma_m`` = 0.25 m), d the distance from the target. Nothing else.

**Episode end**: *terminated* at that landing, or when the ball is out of play (floor, pedestal,
arm, left the table's area, at rest); *truncated* at ``sim.max_episode_s``.

``reset(seed=s)`` plays throw ``s`` (the throw seed of ``evaluate`` and of the datasets; ``options=
{"throw_seed": n}`` picks one explicitly); a reset without a seed draws the next throw seed from
the generator that the last seeded reset started, so a sequence of resets is reproducible.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ttrobot.agent import ready_pose
from ttrobot.config import Config, load_config
from ttrobot.episode import EpisodeRunner
from ttrobot.rng import episode_streams

DEFAULT_CAMERA_HISTORY = 8


class TableTennisEnv(gym.Env[dict[str, np.ndarray], np.ndarray]):
    """One throw of the launcher per episode; the policy commands the arm's six motors every physics step.

    Args:
        config: a :class:`Config`, a TOML path, or None for the packaged ``configs/paper.toml``.
        camera_history: K, how many of the latest camera samples the observation holds.
        action_repeat: physics steps per env step (the action held); the robot's own controllers tick every
            ``physics_hz / control_hz`` steps (:func:`ttrobot.episode.control_steps`).
        contact_reward, return_reward, landing_reward, landing_sigma_m: the reward (see the module).
        render_mode: None or ``"rgb_array"`` (PyBullet's TinyRenderer, 640x400).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(self, config: Config | str | Path | None = None, *, camera_history: int = DEFAULT_CAMERA_HISTORY,
                 action_repeat: int = 1, contact_reward: float = 1.0, return_reward: float = 1.0,
                 landing_reward: float = 1.0, landing_sigma_m: float = 0.25, render_mode: str | None = None) -> None:
        from ttrobot.errors import InputError  # noqa: PLC0415
        from ttrobot.sim.arm import POSITION_TOLERANCE_RAD, SAFETY_NET_FACTOR  # noqa: PLC0415
        from ttrobot.sim.world import World  # noqa: PLC0415

        if camera_history < 2:
            raise InputError(f"camera_history={camera_history}: the observation must hold at least 2 camera samples")
        if action_repeat < 1:
            raise InputError(f"action_repeat={action_repeat} must be at least 1")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise InputError(f"render_mode={render_mode!r} is not one of {self.metadata['render_modes']} or None")
        if landing_sigma_m <= 0.0:
            raise InputError(f"landing_sigma_m={landing_sigma_m} must be positive")
        self.cfg = config if isinstance(config, Config) else load_config(None if config is None else Path(config))
        self.k = camera_history
        self.action_repeat = action_repeat
        self.rewards = {"contact": contact_reward, "return": return_reward, "landing": landing_reward}
        self.landing_sigma_m = landing_sigma_m
        self.render_mode = render_mode
        self.world = World(self.cfg, with_arm=True)
        arm = self.world.arm
        assert arm is not None
        self.max_torque_n_m = arm.max_torque.copy()
        self.q_start_rad = ready_pose(self.cfg)
        t = self.cfg.table
        f64 = np.float64
        qd_max = SAFETY_NET_FACTOR * float(arm.max_velocity.max())  # Bullet's own cap on every joint
        self.observation_space = spaces.Dict({  # type: ignore[assignment]  # gymnasium types Dict as Dict[object]
            "t_s": spaces.Box(0.0, np.inf, (1,), f64),
            "camera": spaces.Box(-np.inf, np.inf, (self.k, 4), f64),
            "camera_valid": spaces.MultiBinary(self.k),
            # Bullet's joint limits are soft by a little: the box is as wide as what counts as a violation
            "q_rad": spaces.Box(np.where(np.isfinite(arm.lower), arm.lower - POSITION_TOLERANCE_RAD, -np.inf),
                                np.where(np.isfinite(arm.upper), arm.upper + POSITION_TOLERANCE_RAD, np.inf), (6,), f64),
            "qd_rad_s": spaces.Box(-qd_max, qd_max, (6,), f64),
            "target_m": spaces.Box(np.array([0.0, 0.0]), np.array([t.length_m, t.width_m]), (2,), f64),
        })
        self.action_space = spaces.Box(-1.0, 1.0, (6,), f64)
        self.runner: EpisodeRunner | None = None
        self.throw_seed: int | None = None
        self._grabber: Any = None

    # ------------------------------------------------------------------ Gymnasium API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        super().reset(seed=seed)
        if options and "throw_seed" in options:
            throw_seed = int(options["throw_seed"])
        elif seed is not None:
            throw_seed = int(seed)
        else:
            throw_seed = int(self.np_random.integers(0, 2**32 - 1))
        from ttrobot.strike.targets import target_region  # noqa: PLC0415

        # the landing target of evaluate's episode with this seed (ttrobot.agent.Player.target_for)
        target = target_region(self.cfg).sample(episode_streams(throw_seed)[2], 1)[0]
        self.throw_seed = throw_seed
        self.runner = EpisodeRunner(self.cfg, self.world, throw_seed, q_start_rad=self.q_start_rad, target_pL_m=target)
        return self._obs(), {"throw_seed": throw_seed}

    def step(self, action: np.ndarray) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        r = self.runner
        if r is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        if r.done:
            raise gym.error.ResetNeeded("the episode is over: call reset()")
        a = np.asarray(action, float).reshape(-1)
        tau = np.clip(a, -1.0, 1.0) * self.max_torque_n_m if a.shape == (6,) else np.zeros(6)  # a bad action: no torque
        reward = 0.0
        for k in range(self.action_repeat):
            had_contact, had_landing = r.contact is not None, r.landing is not None
            r.step(tau if k == 0 else None)  # the drives hold the command over the repeats
            if r.contact is not None and not had_contact:
                reward += self.rewards["contact"]
            if r.landing is not None and not had_landing:
                reward += self._landing_reward(r)
            if r.done:
                break
        truncated = r.done and r.landing is None and r.tracker.end_reason == "timeout"
        terminated = r.done and not truncated
        info: dict[str, Any] = {"throw_seed": self.throw_seed, "touched": r.contact is not None,
                                "landed": r.landing is not None}
        if r.done:
            res = r.result({})
            info["episode_result"] = {k: res.to_json()[k] for k in ("intercepted", "returned", "outcome",
                                                                     "landing_error_m", "end_reason")}
        return self._obs(), float(reward), bool(terminated), bool(truncated), info

    def render(self) -> np.ndarray | None:  # type: ignore[override]
        if self.render_mode != "rgb_array":
            return None
        from ttrobot.sim.render import FrameGrabber  # noqa: PLC0415

        if self._grabber is None:
            self._grabber = FrameGrabber(self.world, every=1)
        frame: np.ndarray = self._grabber.grab()
        return frame

    def close(self) -> None:
        if getattr(self, "world", None) is not None and self.world.client >= 0:
            self.world.close()
        super().close()

    # ------------------------------------------------------------------ pieces
    def _landing_reward(self, r: EpisodeRunner) -> float:
        p = r.landing.p_m
        cfg = self.cfg
        on_opponent = r.half_m < p[0] <= cfg.table.length_m and 0.0 <= p[1] <= cfg.table.width_m
        if not on_opponent:
            return 0.0
        assert r.target_pL_m is not None
        d = math.hypot(p[0] - r.target_pL_m[0], p[1] - r.target_pL_m[1])
        return self.rewards["return"] + self.rewards["landing"] * math.exp(-d * d / (2 * self.landing_sigma_m**2))

    def _obs(self) -> dict[str, np.ndarray]:
        assert self.runner is not None
        t, samples, joints = self.runner.observe()
        cam = np.zeros((self.k, 4))
        valid = np.zeros(self.k, np.int8)
        last = samples[-self.k:]
        for i, s in enumerate(last):
            cam[i, 0] = s.t_s
            cam[i, 1:] = s.p_m
            valid[i] = 1
        assert self.runner.target_pL_m is not None
        return {"t_s": np.array([t]), "camera": cam, "camera_valid": valid, "q_rad": joints.q_rad.astype(float),
                "qd_rad_s": joints.qd_rad_s.astype(float), "target_m": self.runner.target_pL_m.astype(float).copy()}
