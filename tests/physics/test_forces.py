"""The force law: each term against its formula, and the paper's world reduced to linear drag."""

import dataclasses

import numpy as np

from ttrobot.config import load_config
from ttrobot.physics.forces import BallAero


def test_paper_world_is_linear_drag_only() -> None:
    cfg = load_config()
    aero = BallAero.from_config(cfg)
    assert aero.linear_only
    v = np.array([-5.0, 0.3, 1.0])
    a = aero.acceleration(v, np.array([0.0, 300.0, 0.0]))  # spin acts on nothing without C_L
    expected = -cfg.air.c_air_n_s_m / cfg.ball.mass_kg * v + np.array([0.0, 0.0, -cfg.sim.gravity_m_s2])
    np.testing.assert_allclose(a, expected, rtol=1e-12)  # same arithmetic: only rounding


def test_quadratic_drag_and_magnus_terms() -> None:
    cfg = load_config()
    air = dataclasses.replace(cfg.air, c_air_n_s_m=0.0, density_kg_m3=1.2, drag_coefficient=0.5, lift_coefficient=1.0)
    aero = BallAero.from_config(dataclasses.replace(cfg, air=air))
    m, r = cfg.ball.mass_kg, cfg.ball.radius_m
    area = np.pi * r * r
    v, w = np.array([-6.0, 0.0, 0.0]), np.array([0.0, 100.0, 0.0])  # backspin for a ball flying toward -x
    a = aero.acceleration(v, w)
    drag = -0.5 * 1.2 * 0.5 * area * 6.0 * v / m
    lift = 0.5 * 1.2 * 1.0 * area * r * np.cross(w, v) / m
    np.testing.assert_allclose(a, drag + lift + np.array([0, 0, -cfg.sim.gravity_m_s2]), rtol=1e-12)
    assert lift[2] > 0  # backspin lifts
    batch = aero.acceleration(np.stack([v, v]), np.stack([w, w]))
    np.testing.assert_allclose(batch[1], a, rtol=1e-12)
