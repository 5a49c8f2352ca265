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
