"""``ttrobot/TableTennis-v0``: Gymnasium's checker, same-seed rollouts, the async vector env, the paper's agent, PPO."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import ttrobot.envs
from ttrobot.config import Config, load_config
from ttrobot.envs.table_tennis import TableTennisEnv

ENV_ID = ttrobot.envs.ENV_ID


@pytest.fixture(scope="module")
def env(cfg: Config) -> TableTennisEnv:
    e = TableTennisEnv(cfg)
    yield e
    e.close()


def _rollout(env: TableTennisEnv, seed: int, steps: int) -> tuple[list[np.ndarray], list[float]]:
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    seen, rewards = [np.concatenate([v.ravel() for v in obs.values()])], []
    for _ in range(steps):
        obs, r, term, trunc, _ = env.step(rng.uniform(-1, 1, 6))
        seen.append(np.concatenate([v.ravel() for v in obs.values()]))
        rewards.append(r)
        if term or trunc:
            break
    return seen, rewards


def test_gymnasium_env_checker_passes(env: TableTennisEnv) -> None:
    check_env(env, skip_render_check=True)


def test_registered_id_makes_the_env() -> None:
    e = gym.make(ENV_ID, camera_history=4)
    obs, info = e.reset(seed=3)
    assert obs["camera"].shape == (4, 4) and info["throw_seed"] == 3
    e.close()


def test_same_seed_same_rollout_and_another_seed_another(env: TableTennisEnv) -> None:
    a_obs, a_r = _rollout(env, 11, 300)
    b_obs, b_r = _rollout(env, 11, 300)
    c_obs, _ = _rollout(env, 12, 300)
    assert len(a_obs) == len(b_obs) and a_r == b_r
    assert all(np.array_equal(x, y) for x, y in zip(a_obs, b_obs))  # bit for bit: no tolerance
    assert not np.array_equal(a_obs[-1], c_obs[min(len(c_obs), len(a_obs)) - 1])


def test_observation_holds_only_camera_samples_and_encoders(env: TableTennisEnv) -> None:
    obs, _ = env.reset(seed=5)
    assert set(obs) == {"t_s", "camera", "camera_valid", "q_rad", "qd_rad_s", "target_m"}
    assert obs["camera_valid"].sum() == 1  # the launch frame only
    for _ in range(40):
        obs, *_ = env.step(np.zeros(6))
    # 40 steps at 960 Hz is 41.7 ms: frames at 0, 1/240, ..., 10/240 s; the last 8 are kept
    valid = obs["camera"][obs["camera_valid"] == 1]
    assert len(valid) == 8 and np.all(np.diff(valid[:, 0]) > 0) and valid[-1, 0] <= obs["t_s"][0]
    truth = env.world.ball_truth()[0]
    # the latest sample is at most one camera period (4 physics steps) old: the ball moved < 5 cm since
    assert np.linalg.norm(valid[-1, 1:] - truth) < 0.05


def test_episode_ends_and_rewards_contact_only_when_touched(env: TableTennisEnv) -> None:
    obs, _ = env.reset(seed=2)
    total, done, info = 0.0, False, {}
    while not done:
        obs, r, term, trunc, info = env.step(np.zeros(6))  # a limp arm
        total += r
        done = term or trunc
    res = info["episode_result"]
    assert res["returned"] is False
    assert total == (1.0 if res["intercepted"] else 0.0)


def test_async_vector_env_steps() -> None:
    envs = gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="async")
    try:
        obs, info = envs.reset(seed=[4, 5])
        assert obs["camera"].shape == (2, 8, 4)
        assert not np.array_equal(obs["camera"][0], obs["camera"][1])  # two different throws
        for _ in range(20):
            obs, r, term, trunc, info = envs.step(envs.action_space.sample())
        assert r.shape == (2,) and obs["q_rad"].shape == (2, 6)
    finally:
        envs.close()


def test_paper_agent_as_scripted_policy_equals_evaluate(small_models: tuple[Path, Path]) -> None:
    from ttrobot.agent import Player
    from ttrobot.envs.scripted import AgentPolicy
    from ttrobot.episode import control_steps
    from ttrobot.experiments.evaluate import run

    cfg_path, models = small_models
    cfg = load_config(cfg_path)
    _, episodes = run(cfg, 3, 4, models_dir=models, show_progress=False)
    player = Player(cfg, models)
    env = TableTennisEnv(cfg, action_repeat=control_steps(cfg))  # an env step per tick of the robot's controllers
    try:
        policy = AgentPolicy(player.agent, env.max_torque_n_m)
        for ep in episodes:
            obs, _ = env.reset(seed=ep["seed"])
            policy.reset(obs)
            done, info = False, {}
            while not done:
                obs, _, term, trunc, info = env.step(policy(obs))
                done = term or trunc
            res, rec = info["episode_result"], policy.record()
            returned = res["returned"] and not rec.get("failure")
            assert returned == ep["returned"] and res["intercepted"] == (ep["t_contact_s"] is not None)
            if ep["landing_error_m"] is not None:
                # the action is tau / peak torque: the torques differ from evaluate's by rounding (~1e-16 relative)
                assert res["landing_error_m"] == pytest.approx(ep["landing_error_m"], abs=1e-6)
        assert any(ep["returned"] for ep in episodes)  # the comparison covers a successful return
    finally:
        env.close()
        player.close()


def test_ppo_trains_a_few_thousand_steps(cfg: Config, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A smoke test, not a result: Stable-Baselines3's PPO runs its updates on the env."""
    from stable_baselines3 import PPO

    # SB3's default logger makes a folder SB3-<date> in the system temp dir on every run: keep it in the test's own
    monkeypatch.setenv("SB3_LOGDIR", str(tmp_path))

    env = TableTennisEnv(cfg, action_repeat=4)
    try:
        model = PPO("MultiInputPolicy", env, n_steps=512, batch_size=128, n_epochs=2, seed=0, device="cpu", verbose=0)
        model.learn(total_timesteps=2048)
        assert model.num_timesteps >= 2048
        obs, _ = env.reset(seed=0)
        action, _ = model.predict(obs, deterministic=True)
        assert action.shape == (6,) and np.all(np.abs(action) <= 1.0 + 1e-12)
    finally:
        env.close()


def test_rgb_array_render_and_bad_arguments_are_refused(cfg: Config) -> None:
    from ttrobot.errors import InputError

    e = TableTennisEnv(cfg, render_mode="rgb_array")
    try:
        e.reset(seed=1)
        frame = e.render()
        assert frame is not None and frame.shape == (400, 640, 3) and frame.dtype == np.uint8 and frame.std() > 0
    finally:
        e.close()
    for bad in ({"camera_history": 1}, {"action_repeat": 0}, {"render_mode": "human"}, {"landing_sigma_m": 0.0}):
        with pytest.raises(InputError):
            TableTennisEnv(cfg, **bad)
