"""The bounce: Nakashima's slide/roll law (each regime against its formula, the switch, frames, a moving
surface), and the table law the estimators use, with the simulated table held to it."""

from __future__ import annotations

import numpy as np
import pytest

from ttrobot.config import Config
from ttrobot.physics.bounce import TableBounce, nakashima_bounce

R = 0.02


def _slip(v: np.ndarray, w: np.ndarray, n: np.ndarray) -> np.ndarray:
    vt = v - (v @ n) * n
    return vt + np.cross(w, -R * n)


def test_rolling_leaves_no_slip_and_keeps_the_hollow_shell_ratio() -> None:
    v, w = np.array([-3.0, 0.0, -2.7]), np.zeros(3)
    vo, wo, roll = nakashima_bounce(v, w, restitution=0.75, friction=0.5, radius_m=R)
    assert roll
    np.testing.assert_allclose(vo, [-1.8, 0.0, 2.025], atol=1e-12)  # 0.6 v_x (tt3d's A_roll), -e v_z
    np.testing.assert_allclose(_slip(vo, wo, np.array([0, 0, 1.0])), 0.0, atol=1e-12)  # rolls: no slip


def test_sliding_takes_mu_times_the_normal_impulse() -> None:
    v, w = np.array([-6.0, 0.0, -1.0]), np.array([0.0, 300.0, 0.0])  # backspin: slip 12 m/s
    vo, wo, roll = nakashima_bounce(v, w, restitution=0.87, friction=0.3, radius_m=R)
    assert not roll
    dv = 0.3 * 1.87 * 1.0
    np.testing.assert_allclose(vo, [-6.0 + dv, 0.0, 0.87], atol=1e-12)
    np.testing.assert_allclose(wo, [0.0, 300.0 - dv / (2 / 3 * R), 0.0], atol=1e-9)  # r Δω = Δv / f


def test_the_two_regimes_meet_at_the_switch() -> None:
    # alpha = mu (1 + e) |v_n| / |v_s| = 0.4 exactly: sliding and rolling give the same answer
    vn = 2.0
    slip = 0.5 * 1.75 * vn / 0.4
    v = np.array([-slip, 0.0, -vn])
    a = nakashima_bounce(v, np.zeros(3), restitution=0.75, friction=0.5, radius_m=R)
    b = nakashima_bounce(v, np.zeros(3), restitution=0.75, friction=0.5 * (1 - 1e-9), radius_m=R)
    assert a[2] and not b[2]
    np.testing.assert_allclose(a[0], b[0], atol=1e-8)  # continuous through the switch (to mu's nudge)
    np.testing.assert_allclose(a[1], b[1], atol=1e-6)


def test_any_normal_and_a_moving_surface_are_the_table_case_rotated_and_shifted() -> None:
    rng = np.random.default_rng(0)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    rot = q * np.sign(np.linalg.det(q))
    u = np.array([0.5, -1.0, 2.0])
    v = rng.normal(size=(20, 3)) * 4.0
    v[:, 2] = -np.abs(v[:, 2]) - 0.5
    w = rng.normal(size=(20, 3)) * 200.0
    vo, wo, roll = nakashima_bounce(v, w, restitution=0.8, friction=0.4, radius_m=R)
    vr, wr, rr = nakashima_bounce(v @ rot.T + u, w @ rot.T, restitution=0.8, friction=0.4, radius_m=R,
                                  normal=rot[:, 2], surface_velocity_m_s=u)
    np.testing.assert_array_equal(roll, rr)
    np.testing.assert_allclose(vr, vo @ rot.T + u, atol=1e-9)  # rounding of a rotation only
    np.testing.assert_allclose(wr, wo @ rot.T, atol=1e-7)
    # spin about the normal is untouched, and the bounce never adds kinetic energy
    np.testing.assert_allclose(wo[:, 2], w[:, 2], atol=1e-12)
    e_in = 0.5 * (v**2).sum(1) + 0.5 * (2 / 3) * R**2 * (w**2).sum(1)
    e_out = 0.5 * (vo**2).sum(1) + 0.5 * (2 / 3) * R**2 * (wo**2).sum(1)
    assert np.all(e_out <= e_in + 1e-9)


def test_restitution_and_coulomb_friction() -> None:
    b = TableBounce(0.75, 0.5, 0.02, rolling_cap=False)
    v, _ = b.apply(np.array([-5.0, 0.0, -3.0]))
    assert np.allclose(v, [-5.0 + 0.5 * 1.75 * 3.0, 0.0, 2.25])
    # with the rolling cap (a real table), the slip stops where the contact point rolls: v_t / kappa off
    v, w = TableBounce(0.75, 0.5, 0.02).apply(np.array([-5.0, 0.0, -3.0]))
    assert np.allclose(v[0], -5.0 + 5.0 / 2.5)
    assert np.isclose(v[0] - 0.02 * w[1], 0.0)  # rolling: the contact point at rest


def test_the_simulated_table_bounces_by_the_model(cfg: Config) -> None:
    from ttrobot.sim.world import World

    model = TableBounce.from_config(cfg)
    with World(cfg, with_arm=False) as w:
        for v0 in (np.array([-5.0, 0.2, -2.5]), np.array([-4.0, -0.3, -3.2])):
            w.launch_ball(np.array([1.0, 0.7, 0.25]), v0)
            hist = []
            while w.t < 0.2:
                w.step()
                hist.append(w.ball_truth())
            j = int(np.argmin([p[2] for p, _ in hist]))
            g = cfg.sim.gravity_m_s2 / cfg.sim.physics_hz
            v_in, v_out = hist[j - 3][1].copy(), hist[j + 3][1].copy()
            v_in[2] -= 3 * g
            v_out[2] += 3 * g
            # 0.05 m/s: linear drag over the 6 steps and the contact's step phase (measured spread 0.02)
            assert np.allclose(model.apply(v_in)[0], v_out, atol=0.05), (model.apply(v_in)[0], v_out)


def test_the_table_law_with_its_rolling_cap_is_nakashimas(cfg: Config) -> None:
    rng = np.random.default_rng(0)
    v = np.column_stack([rng.uniform(-7, -2, 200), rng.uniform(-1, 1, 200), rng.uniform(-4, -0.5, 200)])
    w = rng.uniform(-300, 300, (200, 3))
    vo, wo = TableBounce(0.87, 0.3, 0.02).apply(v, w)
    vn, wn, _ = nakashima_bounce(v, w, restitution=0.87, friction=0.3, radius_m=0.02)
    np.testing.assert_allclose(vo, vn, atol=1e-9)  # the same law written twice: only rounding differs
    np.testing.assert_allclose(wo, wn, atol=1e-6)  # rad/s: spins of 100s of rad/s, rounding of 1/r
    assert not TableBounce.from_config(cfg).rolling_cap  # the paper's ball brakes its spin (rolling friction 1.0)


@pytest.mark.parametrize("rolling_cap", [True, False])
def test_the_float_bounce_is_the_array_bounce_bit_for_bit(rolling_cap: bool) -> None:
    """``TableBounce.apply_scalar`` (the launcher's search; compiled) and its Python reference ``apply_scalar_py`` give
    the very floats of ``apply``, spin and slip of every size (rolling and sliding), no slip at all, and NaN in."""
    tb = TableBounce(0.75, 0.25, 0.02, rolling_cap=rolling_cap)
    rng = np.random.default_rng(3)
    V = rng.normal(0.0, 4.0, (2000, 3)) * 10.0 ** rng.integers(-3, 3, (2000, 1))
    W = rng.normal(0.0, 200.0, (2000, 3)) * rng.integers(0, 2, (2000, 1))
    V[0], W[0] = [0.0, 0.0, -3.0], [0.0, 0.0, 0.0]  # no slip: u = 0
    V[1], W[1] = [np.nan, 0.0, -3.0], [0.0, 0.0, 0.0]
    V[2], W[2] = [-3.0, 0.0, np.nan], [0.0, 10.0, 0.0]
    for v, w in zip(V, W):
        vo, wo = tb.apply(v, w)
        want = [float(x).hex() for x in (*vo, *wo)]
        assert [float(x).hex() for x in tb.apply_scalar(*v.tolist(), *w.tolist())] == want
        assert [float(x).hex() for x in tb.apply_scalar_py(*v.tolist(), *w.tolist())] == want
