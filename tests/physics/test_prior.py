"""The physics prior (paper eqs. 1-2) against projectile cases worked by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ttrobot.physics.prior import FEATURE_NAMES, finite_difference_velocity, physics_prior, prior_features, prior_scalar
from ttrobot.physics.projectile import ideal_plane_crossing

BASE = (-0.10, 0.765, 0.25)
# Closed forms evaluated in double precision: only rounding separates them from the code's numbers.
TOL = 1e-12


def _prior(p0, v0, *, g=9.81, r=0.02, a=0.40, dt=1 / 240):
    """The prior from two samples that lie exactly on the straight line p0 + v0 t (so eq. 1 returns v0)."""
    p0 = np.asarray(p0, float)
    p1 = p0 + np.asarray(v0, float) * dt
    return physics_prior(p0, p1, dt, plane_x_m=a, gravity_m_s2=g, ball_radius_m=r, base_xyz_m=BASE)


def test_finite_difference_velocity_is_eq_1():
    v = finite_difference_velocity(np.array([2.7, 0.7, 0.5]), np.array([2.676, 0.7005, 0.501]), 1 / 240)
    # (p1 - p0) * 240 by hand: (-0.024, 0.0005, 0.001) * 240
    np.testing.assert_allclose(v, [-5.76, 0.12, 0.24], rtol=0, atol=1e-9)  # 1e-9: decimal inputs are not exact in binary


def test_straight_flight_without_bounce():
    # x: 2.0 -> 0.4 at 4 m/s takes 0.4 s; y = 0.5 + 0.2 * 0.4 = 0.58; z = 1.0 - 9.81 * 0.16 / 2 = 0.2152 (> r: no bounce)
    pr = _prior((2.0, 0.5, 1.0), (-4.0, 0.2, 0.0))
    assert pr is not None and not pr.bounced
    assert pr.tk_s == pytest.approx(0.4, abs=TOL)
    np.testing.assert_allclose(pr.pk_m, [0.4, 0.58, 0.2152], rtol=0, atol=TOL)


def test_lossless_bounce_mirrors_the_parabola():
    # Launched level from z0 with r the surface height: it reaches z = r at t_h = sqrt(2 (z0 - r) / g); a lossless
    # bounce mirrors the flight in time about t_h, so at t > t_h the height is z0 - g (2 t_h - t)^2 / 2.
    z0, r, g = 0.5, 0.02, 10.0
    pr = _prior((2.4, 0.7, z0), (-5.0, 0.0, 0.0), g=g, r=r)  # plane after 2.0 / 5 = 0.4 s
    t_h = math.sqrt(2 * (z0 - r) / g)
    assert t_h < 0.4
    assert pr is not None and pr.bounced
    assert pr.pk_m[2] == pytest.approx(z0 - g * (2 * t_h - 0.4) ** 2 / 2, abs=TOL)
    assert pr.pk_m[1] == pytest.approx(0.7, abs=TOL)
    assert pr.tk_s == pytest.approx(0.4, abs=TOL)


def test_distance_to_the_base():
    pr = _prior((2.7, 0.765, 0.25), (-5.0, 0.0, 1.0))
    assert pr is not None
    assert pr.d_m == pytest.approx(2.8, abs=TOL)  # straight along x from the base at x = -0.10


@pytest.mark.parametrize("v0", [(5.0, 0.0, 0.0), (0.0, 0.1, 0.0)], ids=["moving-away", "no-x-motion"])
def test_no_crossing_gives_none(v0):
    assert _prior((2.0, 0.7, 0.5), v0) is None


def test_features_in_declared_order():
    pr = _prior((2.7, 0.7, 0.55), (-5.8, 0.1, 0.2))
    assert pr is not None
    x = prior_features(pr)
    assert len(FEATURE_NAMES) == x.shape[0] == 10
    np.testing.assert_array_equal(x[0:3], pr.p0_m)
    np.testing.assert_array_equal(x[3:6], pr.v0_m_s)
    assert x[6] == pr.d_m
    np.testing.assert_array_equal(x[7:10], pr.pk_m)


def test_scalar_twin_matches_the_numpy_prior():
    """The control loop's plain-float prior equals the numpy one (built on ideal_plane_crossing) over launcher-like throws."""
    rng = np.random.default_rng(3)
    dt, a, g, r = 1 / 240, 0.40, 9.81, 0.02
    n_bounced = 0
    for _ in range(500):
        p0 = rng.uniform([2.0, 0.3, 0.05], [2.8, 1.2, 0.8])
        p1 = p0 + rng.uniform([-7.0, -0.5, -0.5], [-3.0, 0.5, 0.5]) * dt
        ref = physics_prior(p0, p1, dt, plane_x_m=a, gravity_m_s2=g, ball_radius_m=r, base_xyz_m=BASE)
        got = prior_scalar(0.0, *p0, dt, *p1, a, g, r, *BASE)
        assert ref is not None and got is not None
        vx, vy, vz, d, yk, zk, tk, _, _ = got
        # same operations in the same order: agreement to rounding (1e-12 m, s; values are O(1))
        np.testing.assert_allclose([vx, vy, vz, d, yk, zk, tk], [*ref.v0_m_s, ref.d_m, ref.pk_m[1], ref.pk_m[2], ref.tk_s],
                                   rtol=0, atol=TOL)
        n_bounced += ref.bounced
    assert 50 < n_bounced < 450  # both branches were exercised


def test_prior_uses_ideal_plane_crossing():
    p0, v0 = np.array([2.7, 0.7, 0.55]), np.array([-5.8, 0.1, 0.2])
    pr = _prior(p0, v0)
    ref = ideal_plane_crossing(p0, finite_difference_velocity(p0, p0 + v0 / 240, 1 / 240), 0.40, 9.81, 0.02)
    assert pr is not None and ref is not None
    np.testing.assert_array_equal(pr.pk_m, ref.p_m)
    assert pr.tk_s == ref.t_s and pr.bounced == ref.bounced
