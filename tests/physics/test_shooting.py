"""The shooting solve: its flight (RK4 against the closed form of the paper's law) and the launch it finds."""

from __future__ import annotations

import numpy as np
import pytest

from ttrobot.config import load_config
from ttrobot.physics.shooting import FlightModel, solve_launch

LAB = "src/ttrobot/configs/lab.toml"


def test_rk4_flight_equals_the_closed_form_of_the_papers_law() -> None:
    m = FlightModel.from_config(load_config())
    rng = np.random.default_rng(0)
    for _ in range(5):
        p0 = np.array([2.7, rng.uniform(0.2, 1.3), rng.uniform(0.3, 0.9)])
        v0 = np.array([rng.uniform(-7.5, -5.0), rng.uniform(-0.4, 0.4), rng.uniform(-0.5, 1.5)])
        a, b = m._fly_rk4(p0, v0, None), m._fly_linear(p0, v0, np.zeros(3))
        assert a.bounces == b.bounces
        # RK4 at 1/240 s on a smooth flight, events by the secant rule: far below a millimetre
        assert np.allclose(a.bounce_m, b.bounce_m, atol=1e-6, equal_nan=True)
        assert np.allclose(a.crossing_m, b.crossing_m, atol=1e-6, equal_nan=True)
        # the velocity there (what the aim planner's strike prior reflects off the paddle): RK4's error, far below 1 mm/s
        assert np.allclose(a.crossing_v_m_s, b.crossing_v_m_s, atol=1e-6, equal_nan=True)
        assert a.net_z_m == pytest.approx(b.net_z_m, abs=1e-4)  # linear interpolation within a step (4 mm of x)


@pytest.mark.parametrize("path", [None, LAB])
def test_solve_launch_meets_the_bounce_and_the_crossing(path: str | None) -> None:
    cfg = load_config(path)
    m = FlightModel.from_config(cfg)
    w0 = np.array([0.0, 200.0, -80.0]) if path else np.zeros(3)  # lab: backspin and sidespin through Magnus
    got = solve_launch(np.array([2.7, 1.0, 0.6]), w0, 0.8, 0.5, 0.25, m, speed_m_s=(4.0, 8.0))
    assert got is not None
    v0, fl = got
    assert fl.bounces == 1
    # Newton's tolerance is 1e-5 m
    assert fl.bounce_m[0] == pytest.approx(0.8, abs=2e-5)
    assert fl.crossing_m[1:] == pytest.approx([0.5, 0.25], abs=2e-5)
    assert 3.6 <= float(np.linalg.norm(v0)) <= 8.8  # guesses within 10% of the speed range are tried


def test_solve_launch_says_none_for_an_impossible_throw() -> None:
    m = FlightModel.from_config(load_config())
    # a crossing at the window's top after a bounce right at the plane, from a low launch: no flight does it
    assert solve_launch(np.array([2.7, 0.7, 0.3]), np.zeros(3), 0.45, 0.7, 0.48, m, speed_m_s=(4.0, 8.0)) is None


def test_the_float_flight_and_the_launcher_keep_the_numpy_forms_floats_bit_for_bit() -> None:
    """``_fly_linear`` and the launcher's guesses run in Python floats: these are the floats the 3-vector numpy forms
    gave (pinned from them before the change), so every throw and every aim stays the same."""
    from ttrobot.rng import episode_streams
    from ttrobot.sim.launcher import Launcher

    cfg = load_config()
    fl = FlightModel.from_config(cfg).fly(np.array([2.7, 0.7, 0.35]), np.array([-6.0, 0.3, 1.0]))
    hx = [float(x).hex() for x in (*fl.crossing_m, fl.crossing_t_s, *fl.bounce_m, fl.net_z_m, *fl.crossing_v_m_s)]
    assert hx == ["0x1.9999999999994p-2", "0x1.a147ae147ae14p-1", "0x1.cbf211a7d9f60p-4", "0x1.c037095f72e20p-2",
                  "0x1.1d0b8b776d064p-1", "0x1.9d448af25944cp-1", "0x1.47ae147ae147bp-6", "0x1.3f73c5d6ebaa0p-2",
                  "-0x1.6c09b1f2da187p+1", "0x1.233af4c248139p-3", "0x1.6877119a8c780p+0"]
    launcher = Launcher(cfg)
    v3 = launcher.sample(episode_streams(3)[0])[1]
    v11 = launcher.sample(episode_streams(11)[0])[1]
    assert [float(x).hex() for x in v3] == ["-0x1.a221c43dac5efp+2", "-0x1.c5e60d10e807bp-2", "-0x1.d2dd51bef4c88p-1"]
    assert [float(x).hex() for x in v11] == ["-0x1.2df88655dd433p+2", "-0x1.65af4606f7e6dp+0", "0x1.39ecd28f21f1ep-1"]
