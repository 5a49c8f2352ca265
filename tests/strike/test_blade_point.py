"""Where the blade waits under the whole-table launcher: where the ball meets its face, in the prior as in play."""

from __future__ import annotations

import dataclasses

import numpy as np

from ttrobot.config import Config
from ttrobot.physics.shooting import FlightModel
from ttrobot.rng import episode_streams
from ttrobot.sim.launcher import Launcher
from ttrobot.strike.aim_prior import StrikePrior, blade_point, blade_target, contact_advance_s


def _whole_table(cfg: Config) -> Config:
    return dataclasses.replace(cfg, launcher=dataclasses.replace(cfg.launcher, mode="whole_table"))


def test_the_resting_face_meets_the_ball_at_its_centre_advance_before_t_s() -> None:
    rng = np.random.default_rng(5)
    gap, adv = 0.026, 0.011
    for _ in range(20):
        p_s = np.array([0.4, rng.uniform(0.3, 1.2), rng.uniform(0.12, 0.5)])
        v = np.array([rng.uniform(-6.0, -0.2), rng.uniform(-1.0, 1.0), rng.uniform(-2.5, 3.0)])
        n = rng.normal(size=3) + np.array([3.0, 0.0, 0.0])
        n /= np.linalg.norm(n)
        c = blade_point(p_s, v, n, gap, adv)
        # at t_s the ball's centre is gap in front of the face's plane (it touches the resting face there)...
        assert abs(float((p_s - c) @ n) - gap) < 1e-12
        # ... and advance_s earlier it was right in front of the blade's centre (no offset across the face)
        d = p_s - adv * v - c
        assert np.linalg.norm(d - (d @ n) * n) < 1e-12
        # never below the window's floor (a low ball rising fast would put the blade out of the arm's reach)
        assert blade_point(p_s, v, n, gap, adv, 0.12)[2] >= 0.12
        # a negative advance: the paper's pose, the blade at p_s
        assert np.array_equal(blade_point(p_s, v, n, gap, -1.0), p_s)


def test_the_rule_is_the_whole_tables_only(cfg: Config) -> None:
    # the suite's cfg is the narrow launcher (the paper's figures): the blade at p_s, the prior unchanged
    assert contact_advance_s(cfg) < 0.0 and StrikePrior.from_config(cfg).advance_s < 0.0
    wt = _whole_table(cfg)
    assert contact_advance_s(wt) == cfg.strike.whole_table_contact_advance_s >= 0.0
    fm = FlightModel.from_config(wt)
    p0, v0, _ = Launcher(wt).sample(episode_streams(3)[0])  # a whole-table throw
    fl = fm.fly(p0, v0)
    assert np.all(np.isfinite(fl.crossing_m))
    p_s, n = np.asarray(fl.crossing_m, float), np.array([0.99026807, 0.0, 0.1391731])
    assert np.array_equal(blade_target(cfg, fm, v0, p_s, p0, n), p_s)
    got = blade_target(wt, fm, v0, p_s, p0, n)
    want = blade_point(p_s, np.asarray(fl.crossing_v_m_s, float), n, wt.ball.radius_m + wt.arm.blade_thickness_m / 2,
                       contact_advance_s(wt), wt.strike_window.z_min_m, wt.strike.whole_table_contact_drop_m)
    np.testing.assert_allclose(got, want, atol=1e-12)
    assert 0.02 < np.linalg.norm(got - p_s) < 0.1


def test_the_compiled_prior_places_the_blade_as_the_numpy_one(cfg: Config) -> None:
    pr = StrikePrior.from_config(_whole_table(cfg), (900.0, 390.0, 0.68, 0.85))
    rng = np.random.default_rng(4)
    n = 200
    v_in = np.column_stack([rng.uniform(-6.0, -0.2, n), rng.uniform(-1.0, 1.0, n), rng.uniform(-2.5, 3.0, n)])
    p_s = np.column_stack([np.full(n, 0.4), rng.uniform(0.3, 1.2, n), rng.uniform(0.12, 0.5, n)])
    A = np.column_stack([rng.uniform(-0.5, 0.5, n), rng.uniform(-0.35, 0.35, n), rng.uniform(10.5, 24.0, n),
                         rng.uniform(-5.0, 3.0, n), rng.uniform(-4.0, 0.0, n)])
    adv = np.where(np.arange(n) % 3 == 0, np.nan, pr.advance_s)  # rows of both rules (a narrow data set's and the whole table's)
    got, ref = pr.batch(v_in, p_s, A, advance_s=adv), pr.batch_numpy(v_in, p_s, A, advance_s=adv)
    np.testing.assert_array_equal(np.isnan(got), np.isnan(ref))
    np.testing.assert_allclose(got, ref, rtol=0.0, atol=1e-10)
    # the rule moves the landings (NaN rows are the paper's: the same as the prior without the rule)
    off = pr.batch(v_in, p_s, A, advance_s=np.full(n, np.nan))
    np.testing.assert_array_equal(got[::3], off[::3])
    ok = np.isfinite(got[:, 0]) & np.isfinite(off[:, 0])
    assert np.median(np.abs(got[ok, 0] - off[ok, 0])[np.arange(ok.sum()) % 3 != 0]) > 0.01
    # the prior's own rule (None) is the config's
    np.testing.assert_array_equal(pr.batch(v_in, p_s, A), pr.batch(v_in, p_s, A, advance_s=np.full(n, pr.advance_s)))


def test_one_blade_point_is_its_row_of_blade_points_bit_for_bit() -> None:
    """The agent's one blade point (floats, not numpy's (1, 3) arrays) is the aim prior's row for it, the very floats:
    the strike data, the prior and the agent place the blade alike. Advances at p_s (< 0, NaN), the floor binding."""
    from ttrobot.strike.aim_prior import blade_points

    rng = np.random.default_rng(17)
    for k in range(800):
        # the window's points, and points near 0 where every rounding of the sum shows (the floats, at any scale)
        p_s = np.array([0.4, rng.uniform(0.3, 1.2), rng.uniform(0.05, 0.5)]) * rng.choice([1.0, 1e-6, 0.0])
        v = rng.normal(0.0, rng.choice([0.1, 3.0]), 3)
        n = rng.normal(size=3)
        n /= np.linalg.norm(n)
        gap = float(rng.uniform(0.0, 0.05)) * (k % 2)
        adv = [float(rng.uniform(0.0, 0.03)), float(rng.uniform(0.0, 2.0)), 0.0, -1.0, float("nan")][k % 5]
        z_min = [-np.inf, 0.12, float(rng.uniform(0.0, 0.5))][k % 3]
        drop = float(rng.uniform(0.0, 0.02)) * (k % 3 == 0)
        one = blade_point(p_s, v, n, gap, adv, z_min, drop)
        row = blade_points(p_s, v, n, gap, np.array([adv]), z_min, drop)[0]
        assert one.shape == (3,) and one.tobytes() == row.tobytes(), (k, one, row)
