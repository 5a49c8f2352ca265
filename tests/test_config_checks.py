"""Sections check themselves when built (issue 10, item 3) and worlds that cannot work are refused (issue 15)."""

from __future__ import annotations

import dataclasses
import math
import tomllib

import pytest

from ttrobot.config import DEFAULT_CONFIG_PATH, Config, LinkConfig, MotorConfig, config_from_dict, replace, with_launcher
from ttrobot.errors import ConfigError


def _data() -> dict:
    return tomllib.loads(DEFAULT_CONFIG_PATH.read_text())


def test_a_section_built_in_code_checks_its_ranges(cfg: Config) -> None:
    with pytest.raises(ConfigError, match=r"ball\.mass_kg = 0\.0 is out of range; allowed: \(0\.0, 1\.0\]"):
        dataclasses.replace(cfg.ball, mass_kg=0.0)
    with pytest.raises(ConfigError, match=r"arm\.motors \(j2\).max_torque_n_m = -1\.0 is out of range"):
        MotorConfig("j2", 31.0, -1.0, True, 0.0, 0.0, 0.01)
    with pytest.raises(ConfigError, match=r"arm\.links \(x\)\.mass_kg = 'heavy' must be a number"):
        LinkConfig("x", "heavy")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match=r"sim\.solver_iterations = 2\.5 must be an integer"):
        dataclasses.replace(cfg.sim, solver_iterations=2.5)  # type: ignore[arg-type]


def test_config_replace_checks_like_toml(cfg: Config) -> None:
    with pytest.raises(ConfigError, match=r"camera\.drop_probability = 1\.0 is out of range"):
        replace(cfg, camera=dataclasses.replace(cfg.camera, drop_probability=1.0))
    assert replace(cfg, ball=dataclasses.replace(cfg.ball, mass_kg=0.003)).ball.mass_kg == 0.003  # a good one passes


def test_nan_is_called_not_finite_without_a_fake_range(cfg: Config) -> None:
    with pytest.raises(ConfigError) as e:
        dataclasses.replace(cfg.strike_window, plane_x_m=math.nan)
    assert "finite" in str(e.value) and "inf" not in str(e.value)


SEMANTIC = [
    ("1 Hz camera", lambda d: d["camera"].update(rate_hz=1.0), r"raise camera\.rate_hz above 3\.56 Hz"),
    ("late camera", lambda d: d["camera"].update(latency_s=0.5), r"lower camera\.latency_s below 0\.281 s"),
    ("zero paddle normal", lambda d: d["planning"].update(pre_strike_normal=[0.0, 0.0, 0.0]),
     r"planning\.pre_strike_normal = \[0\.0, 0\.0, 0\.0\] has no direction"),
    ("handle along the normal", lambda d: d["planning"].update(pre_strike_handle=[-2 * x for x in d["planning"]["pre_strike_normal"]]),
     r"parallel to planning\.pre_strike_normal"),
    ("arm too short", lambda d: d["arm"].update(upper_arm_m=0.1, forearm_m=0.1),
     r"the arm cannot reach the strike window: its corner .* beyond the arm's reach .* = 0\.370 m; lengthen the arm"),
    ("arm far away", lambda d: d["arm"].update(base_xyz_m=[-1.0, 0.765, 0.25]), r"cannot reach the strike window"),
    ("omega family beyond top speed", lambda d: d["strike"].update(omega_sampling="family", omega_high_rad_s=[40.0, 3.0, 0.0]),
     r"strike\.omega_low_rad_s\[0\] = 10\.5 / strike\.omega_high_rad_s\[0\] = 40 rad/s exceed j4_roll's top speed 31 rad/s"),
]


@pytest.mark.parametrize("name,mutate,pattern", SEMANTIC, ids=[c[0] for c in SEMANTIC])
def test_worlds_that_cannot_work_are_refused_with_what_to_change(name: str, mutate, pattern: str) -> None:
    d = _data()
    mutate(d)
    with pytest.raises(ConfigError, match=pattern) as e:
        config_from_dict(d)
    assert "np.float64" not in str(e.value)


def test_the_paper_world_passes_every_check(cfg: Config) -> None:
    assert with_launcher(config_from_dict(_data()), "ranges") == cfg


def test_the_control_rate_must_divide_the_physics_rate(cfg: Config) -> None:
    with pytest.raises(ConfigError, match=r"control\.control_hz = 700\.0 must divide sim\.physics_hz = 960\.0"):
        replace(cfg, control=dataclasses.replace(cfg.control, control_hz=700.0))
    with pytest.raises(ConfigError, match=r"control\.control_hz = 1920\.0 must divide"):
        replace(cfg, control=dataclasses.replace(cfg.control, control_hz=1920.0))
    assert replace(cfg, control=dataclasses.replace(cfg.control, control_hz=240.0)).control.control_hz == 240.0
