"""Config loading: the default is valid, and every kind of wrong value is refused with its key named."""

from __future__ import annotations

import math
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from ttrobot.cli import main
from ttrobot.config import DEFAULT_CONFIG_PATH, config_from_dict, load_config
from ttrobot.errors import ConfigError


def _data() -> dict:
    return tomllib.loads(DEFAULT_CONFIG_PATH.read_text())


def test_default_config_loads_and_hash_is_stable() -> None:
    a, b = load_config(), load_config()
    assert a == b
    assert a.hash() == b.hash() and len(a.hash()) == 16
    # Pinned, so that a hash that changed between processes or versions (set ordering, float
    # formatting) is caught, not only one that changed within a process. Update these two literals
    # when configs/paper.toml (or a Config field) is changed on purpose.
    assert a.hash() == "e44b6aa7a6ab9d6a"
    assert a.world_hash() == "62154dc8a1a1b03d"
    assert a.strike_window.plane_x_m == 0.40
    assert a.ball.mass_kg == 0.0027


def test_repo_configs_dir_is_the_packaged_one() -> None:
    assert (Path(__file__).parents[1] / "configs" / "paper.toml").resolve() == DEFAULT_CONFIG_PATH


BAD_CASES = [
    ("unknown key", lambda d: d["ball"].update(colour="orange"), r"unknown key ball\.colour"),
    ("unknown section", lambda d: d.update(wind={"speed": 1.0}), r"unknown key wind"),
    ("wrong type", lambda d: d["ball"].update(mass_kg="heavy"), r"ball\.mass_kg = 'heavy' must be a number"),
    ("negative mass", lambda d: d["ball"].update(mass_kg=-0.0027), r"ball\.mass_kg = -0\.0027 is out of range"),
    ("restitution above 1", lambda d: d["table"].update(restitution=1.2),
     r"table\.restitution = 1\.2 is out of range; allowed: \[0\.0, 1\.0\]"),
    ("plane outside table", lambda d: d["strike_window"].update(plane_x_m=3.0), r"strike_window\.plane_x_m = 3\.0"),
    ("camera rate 0", lambda d: d["camera"].update(rate_hz=0.0), r"camera\.rate_hz = 0\.0 is out of range"),
    ("missing key", lambda d: d["air"].pop("c_air_n_s_m"), r"missing key air\.c_air_n_s_m"),
    ("bool for number", lambda d: d["sim"].update(physics_hz=True), r"sim\.physics_hz = True must be a number"),
    ("int field float", lambda d: d["sim"].update(solver_iterations=2.5), r"sim\.solver_iterations = 2\.5 must be an integer"),
    ("short vector", lambda d: d["arm"].update(base_xyz_m=[0.1, 0.2]), r"arm\.base_xyz_m .* must be a list of 3"),
    ("base on the table", lambda d: d["arm"].update(base_xyz_m=[0.2, 0.7, 0.2]), r"behind the robot's end line"),
    ("launcher range reversed", lambda d: d["launcher"].update(vx_m_s=[-5.0, -6.0]), r"launcher\.vx_m_s"),
    ("camera faster than physics", lambda d: d["camera"].update(rate_hz=5000.0), r"exceeds sim\.physics_hz"),
    ("negative plan charge", lambda d: d["agent"].update(decision_plan_cost_s=-0.001),
     r"agent\.decision_plan_cost_s = -0\.001 is out of range"),
    ("negative state cap", lambda d: d["planning"].update(max_states_checked=-1), r"planning\.max_states_checked = -1 is out of range"),
    ("unknown aim refinement", lambda d: d["strike"].update(aim_refine="newton"),
     r"strike\.aim_refine = 'newton' must be 'gauss_newton' or 'sampled'"),
    ("no Gauss-Newton step", lambda d: d["strike"].update(aim_refine_steps_held=0), r"strike\.aim_refine_steps_held = 0 is out of range"),
    ("unknown stage C refinement", lambda d: d["strike"].update(aim_refine_held="grid"),
     r"strike\.aim_refine_held = 'grid' must be 'gauss_newton' or 'sampled'"),
]


@pytest.mark.parametrize("name,mutate,pattern", BAD_CASES, ids=[c[0] for c in BAD_CASES])
def test_bad_values_are_refused_with_key_and_allowed(name: str, mutate, pattern: str) -> None:
    d = _data()
    mutate(d)
    with pytest.raises(ConfigError, match=pattern):
        config_from_dict(d)


def _write(tmp_path: Path, mutate) -> Path:
    import tomli_w  # noqa: PLC0415

    d = _data()
    mutate(d)
    p = tmp_path / "bad.toml"
    p.write_bytes(tomli_w.dumps(d).encode())
    return p


@pytest.mark.parametrize("name,mutate,pattern", BAD_CASES, ids=[c[0] for c in BAD_CASES])
def test_cli_refuses_bad_config_without_traceback(tmp_path: Path, capsys, name: str, mutate, pattern: str) -> None:
    path = _write(tmp_path, mutate)
    code = main(["throw", "--config", str(path)])
    err = capsys.readouterr().err
    assert code == 2
    assert re.search(pattern, err), err
    assert "Traceback" not in err


def test_cli_bad_toml_and_missing_file(tmp_path: Path, capsys) -> None:
    p = tmp_path / "broken.toml"
    p.write_text("[ball\nradius = ")
    assert main(["throw", "--config", str(p)]) == 2
    assert "not valid TOML" in capsys.readouterr().err
    assert main(["throw", "--config", str(tmp_path / "none.toml")]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_console_script_exit_code_for_bad_config(tmp_path: Path) -> None:
    path = _write(tmp_path, lambda d: d["ball"].update(mass_kg=-1.0))
    proc = subprocess.run([sys.executable, "-m", "ttrobot.cli", "throw", "--config", str(path)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert "ball.mass_kg = -1.0 is out of range" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_models_are_of_the_physics_not_the_sensing(cfg) -> None:
    import dataclasses

    from ttrobot.config import conditions_difference, replace

    noisy = replace(cfg, camera=dataclasses.replace(cfg.camera, noise_std_m=0.002),
                    launcher=dataclasses.replace(cfg.launcher, vx_m_s=(-6.5, -5.5)))
    assert noisy.world_hash() == cfg.world_hash()  # camera and launcher are conditions
    assert noisy.conditions_hash() != cfg.conditions_hash()
    diff = conditions_difference(cfg.conditions(), noisy)
    assert "camera.noise_std_m: 0.0 -> 0.002" in diff and any(d.startswith("launcher.vx_m_s") for d in diff)
    assert conditions_difference(None, noisy) == []
    bouncier = replace(cfg, table=dataclasses.replace(cfg.table, restitution=0.8))
    assert bouncier.world_hash() != cfg.world_hash()  # physics: a model is refused


def test_arm_limit_vectors_are_derived_in_one_place() -> None:
    arm = load_config().arm
    m = arm.motors
    assert arm.max_velocity_rad_s.tolist() == [x.max_velocity_rad_s for x in m]
    assert arm.max_torque_n_m.tolist() == [x.max_torque_n_m for x in m]
    assert arm.damping_n_m_s.tolist() == [x.damping_n_m_s for x in m]
    for i, x in enumerate(m):  # a continuous joint has no position limit; the others keep their own
        assert arm.lower_rad[i] == (-math.inf if x.continuous else x.lower_rad)
        assert arm.upper_rad[i] == (math.inf if x.continuous else x.upper_rad)
    assert arm.continuous.any() and not arm.continuous.all()  # the paper's arm has both kinds: the test can fail
    v = arm.max_velocity_rad_s
    v *= 0  # each read is a fresh array: scaling one never changes the config
    assert arm.max_velocity_rad_s.tolist() == [x.max_velocity_rad_s for x in m]
