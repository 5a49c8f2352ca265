"""The aim planner's physics prior: its batched IK is the arm's own, its fit recovers known constants, its physics is sane."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ttrobot.config import Config
from ttrobot.planning.kinematics import offset_rotation
from ttrobot.strike.aim_prior import StrikePrior, fit_constants


def test_batched_ik_is_the_arms_nearest_branch(cfg: Config) -> None:
    pr = StrikePrior.from_config(cfg)
    rng = np.random.default_rng(0)
    yaw, tilt = rng.uniform(-0.5, 0.5, 40), rng.uniform(-0.35, 0.35, 40)
    p = np.column_stack([np.full(40, cfg.strike_window.plane_x_m), rng.uniform(0.55, 1.1, 40), rng.uniform(0.15, 0.4, 40)])
    Q = pr.ik(p, pr.rotations(yaw, tilt))
    for i in range(40):
        R = offset_rotation(pr.R_base, yaw[i], tilt[i])
        assert np.allclose(pr.rotations(yaw[i:i + 1], tilt[i:i + 1])[0], R, atol=1e-12)
        sol = pr.kin.ik(p[i], R, pr.q_ref)
        assert np.allclose(Q[i], sol.q_rad, atol=1e-9)  # the same closed form, batched: equal to rounding
        assert np.allclose(pr.ik_one(p[i], R), sol.q_rad, atol=1e-9)
        P, _ = pr.kin.fk(Q[i])
        assert np.allclose(P, p[i], atol=1e-9)


def test_the_held_orientations_compiled_ik_is_ik_one(cfg: Config) -> None:
    """Stage C's one IK for every action (``ik_pose``) is :meth:`StrikePrior.ik_one`'s branch, to an ulp or two; NaN
    where there is none."""
    from ttrobot.strike._prior_kernel import ik_pose

    pr = StrikePrior.from_config(cfg)
    rng = np.random.default_rng(1)
    none = 0
    for _ in range(300):
        R = offset_rotation(pr.R_base, *rng.uniform(-0.6, 0.6, 2))
        p = np.array([cfg.strike_window.plane_x_m, rng.uniform(-0.2, 1.8), rng.uniform(0.0, 0.7)])
        a, b = ik_pose(p, np.ascontiguousarray(R), *pr._arm_args[1:9]), pr.ik_one(p, R)
        assert np.array_equal(np.isnan(a), np.isnan(b))
        assert np.allclose(a, b, atol=1e-13, equal_nan=True)
        none += int(np.isnan(a[0]))
    assert 0 < none < 300  # both kinds were asked


def test_the_held_pose_is_the_blade_points_ik_bit_for_bit(cfg: Config) -> None:
    """Stage C's held pose in one compiled call (``held_pose``: the blade point, then its IK) gives the floats of
    numpy's :func:`blade_point` then ``ik_pose``, under both blade rules (the whole table's and at p_s), where the
    floor holds the blade up, and NaN where the arm does not reach."""
    from ttrobot.strike._prior_kernel import ik_pose
    from ttrobot.strike.aim_prior import blade_point

    rng = np.random.default_rng(4)
    none = floor = 0
    for advance in (0.017, -1.0):
        pr = dataclasses.replace(StrikePrior.from_config(cfg), advance_s=advance, blade_z_min_m=0.12, blade_drop_m=0.02)
        for _ in range(300):
            A = np.zeros((4, 5))
            A[:, :2] = rng.uniform([-0.6, -0.4], [0.6, 0.4])
            A[:, 2:] = rng.uniform(-20.0, 20.0, (4, 3))
            v = rng.uniform([-8.0, -1.5, -1.0], [-1.5, 1.5, 2.5])
            p = np.array([cfg.strike_window.plane_x_m, rng.uniform(-0.2, 1.8), rng.uniform(0.0, 0.7)])
            R0 = pr.rotations(A[:1, 0], A[:1, 1])[0]
            np.testing.assert_array_equal(pr._rotation(A[0, :2]), R0)  # the held pose's lean form, the same floats
            c = blade_point(p, v, R0[:, 2], pr.gap_m, advance, pr.blade_z_min_m, pr.blade_drop_m)
            ref = ik_pose(c, R0, *pr._arm_args[1:9])
            got = pr.held_pose(v, p, A)
            np.testing.assert_array_equal(got, ref)
            none += int(np.isnan(ref[0]))
            floor += int(advance > 0.0 and c[2] == pr.blade_z_min_m)
            np.testing.assert_array_equal(pr(v, p, A), pr(v, p, A, got[None, :]))  # the batch finds the same pose itself
    assert 0 < none < 600 and floor > 0


def test_the_c_librarys_trig_is_odd_and_even_to_the_bit() -> None:
    """The compiled IK makes each of its elbow's and shoulder's angles once and takes the other branch's as their negative
    (``_ik_row``): sin and atan2 odd, cos even, exactly, in the C library numba calls. A library where that fails would
    change the prior's floats (the reference test would still hold them within ~1e-12); this says so first."""
    import math

    import numba

    @numba.njit
    def asymmetric(x: np.ndarray, y: np.ndarray) -> int:
        bad = 0
        for i in range(x.shape[0]):
            bad += (math.sin(-x[i]) != -math.sin(x[i])) + (math.cos(-x[i]) != math.cos(x[i])) \
                + (math.atan2(-y[i], x[i] - 1.5) != -math.atan2(y[i], x[i] - 1.5))
        return bad

    rng = np.random.default_rng(0)
    x = np.concatenate([rng.uniform(0.0, np.pi, 200_000), np.exp(rng.uniform(-30.0, 1.1, 50_000))])
    assert asymmetric(x, rng.uniform(-2.0, 2.0, len(x))) == 0


def test_the_prior_returns_a_ball_over_the_net_and_faster_swings_send_it_further(cfg: Config) -> None:
    pr = StrikePrior.from_config(cfg)
    v_in, p_s = np.array([-2.5, 0.0, 0.8]), np.array([cfg.strike_window.plane_x_m, 0.8, 0.25])
    A = np.array([[0.0, 0.0, w4, 0.0, 0.0] for w4 in (10.0, 13.0, 16.0)])
    out = pr(v_in, p_s, A)
    # the paper's base pose at J4 10-16 rad/s returns such balls to the opponent's half (README, issue 5)
    assert np.all(out[:, 0] > cfg.table.length_m / 2) and np.all(out[:, 0] < cfg.table.length_m + 1.0)
    assert np.all(np.diff(out[:, 0]) > 0.0)  # a faster roll, a longer ball
    assert np.all(out[:, 2] > cfg.net.height_m)  # over the net's top


def test_the_fit_recovers_the_constants_that_made_the_landings(cfg: Config) -> None:
    truth = (1200.0, 500.0, 0.70, 0.6)
    pr = StrikePrior.from_config(cfg, truth)
    rng = np.random.default_rng(1)
    n = 60
    v_in = np.column_stack([rng.uniform(-3.5, -1.5, n), rng.uniform(-0.3, 0.3, n), rng.uniform(0.0, 1.5, n)])
    p_s = np.column_stack([np.full(n, cfg.strike_window.plane_x_m), rng.uniform(0.6, 1.0, n), rng.uniform(0.18, 0.35, n)])
    A = np.column_stack([rng.uniform(-0.3, 0.3, n), rng.uniform(-0.2, 0.2, n), rng.uniform(10.5, 18.0, n),
                         rng.uniform(-3.0, 2.0, n), rng.uniform(-2.0, 0.0, n)])
    pL = pr.batch(v_in, p_s, A)[:, :2]
    got, err = fit_constants(StrikePrior.from_config(cfg), v_in, p_s, A, None, pL)
    # noise-free landings of the prior itself: the fit brings them within a few mm (a least-squares optimum of a
    # smooth map), where the starting constants miss them by decimetres
    assert err["median_m"] < 0.005
    assert got[2] == pytest.approx(truth[2], abs=0.02)


def test_the_compiled_prior_equals_the_numpy_reference(cfg: Config) -> None:
    pr = StrikePrior.from_config(cfg, (900.0, 390.0, 0.68, 0.85))
    rng = np.random.default_rng(3)
    n = 400
    v_in = np.column_stack([rng.uniform(-8.0, -1.5, n), rng.uniform(-1.5, 1.5, n), rng.uniform(-1.0, 2.5, n)])
    # p_s over the window and beyond it (rows the arm cannot reach: no landing, "as low as can be" at the net)
    p_s = np.column_stack([np.full(n, cfg.strike_window.plane_x_m), rng.uniform(0.0, 1.9, n), rng.uniform(0.0, 0.9, n)])
    A = np.column_stack([rng.uniform(-0.6, 0.6, n), rng.uniform(-0.4, 0.4, n), rng.uniform(-25.0, 25.0, n),
                         rng.uniform(-7.2, 7.2, n), rng.uniform(-7.2, 7.2, n)])
    A[::7, 2:5] = 0.0  # no swing at all
    A[1::9, 3] = 0.0
    got, ref = pr.batch(v_in, p_s, A), pr.batch_numpy(v_in, p_s, A)
    assert 0.1 < np.mean(np.isnan(ref[:, 0])) < 0.9  # both reachable and unreachable rows
    np.testing.assert_array_equal(np.isnan(got), np.isnan(ref))
    # the same formulas in the same order; numpy's vectorised sin/cos/exp and BLAS's 3x3 products differ from the C
    # library's scalar ones in the last bit or two, which Newton's steps and the flight carry to ~1e-13 m
    np.testing.assert_allclose(got, ref, rtol=0.0, atol=1e-10)
    ok = ~np.isnan(ref[:, 0])
    assert np.max(np.abs(got - ref)[ok]) < 1e-10
    # given contact-ready poses and constants (the fit's rows), and one ball for many actions of one orientation (stage C)
    q_cr = pr.ik(p_s, pr.rotations(A[:, 0], A[:, 1]))
    c = (1300.0, 600.0, 0.8, 0.5)
    np.testing.assert_allclose(pr.batch(v_in, p_s, A, q_cr, c), pr.batch_numpy(v_in, p_s, A, q_cr, c), rtol=0.0, atol=1e-10)
    i = int(np.flatnonzero(ok)[0])
    held = A.copy()
    held[:, :2] = A[i, :2]
    one = pr(v_in[i], p_s[i], held)
    np.testing.assert_allclose(one, pr.batch_numpy(np.repeat(v_in[i:i + 1], n, 0), np.repeat(p_s[i:i + 1], n, 0), held),
                               rtol=0.0, atol=1e-10)
    with pytest.raises(ValueError, match="rows"):
        pr.batch(v_in[:3], p_s[:2], A[:3])
