"""The time parameterisation: within every joint's velocity and acceleration limit, on the path, rest to rest."""

from __future__ import annotations

import numpy as np
import pytest

from ttrobot.planning.timing import time_parameterize

V = np.array([27.9, 27.9, 27.9, 27.9, 7.2, 7.2])
A = np.array([25.0, 25.0, 50.0, 100.0, 100.0, 100.0])


def _paths(rng: np.random.Generator) -> list[np.ndarray]:
    out = []
    for _ in range(60):
        m = int(rng.integers(2, 6))
        scale = rng.choice([0.01, 0.3, 3.0, 30.0])  # tiny, short (triangle), long (coasting) moves
        out.append(np.cumsum(rng.uniform(-scale, scale, (m, 6)), axis=0))
    return out


def test_limits_are_never_exceeded_and_the_path_is_followed() -> None:
    rng = np.random.default_rng(21)
    for P in _paths(rng):
        tr = time_parameterize(P, V, A)
        t = np.linspace(0.0, tr.duration_s, 801)
        q, qd, qdd = tr.sample_many(t)
        # the profile is exact: only rounding may exceed a limit (1e-9 relative)
        assert np.all(np.abs(qd) <= V * (1 + 1e-9))
        assert np.all(np.abs(qdd) <= A * (1 + 1e-9))
        np.testing.assert_allclose(q[0], P[0], atol=1e-12)
        np.testing.assert_allclose(q[-1], P[-1], atol=1e-9)
        # every sample lies on one of the path's segments (no corner cutting)
        dmin = np.full(len(q), np.inf)
        for a, b in zip(P[:-1], P[1:]):
            d = b - a
            s = np.clip(((q - a) @ d) / max(float(d @ d), 1e-30), 0.0, 1.0)
            dmin = np.minimum(dmin, np.linalg.norm(q - (a + s[:, None] * d), axis=1))
        assert dmin.max() < 1e-9 * max(1.0, float(np.abs(P).max()))


def test_velocity_is_the_derivative_of_position() -> None:
    P = np.array([np.zeros(6), [0.5, -0.3, 1.2, 0.0, 0.8, -0.7], [0.9, 0.1, 1.0, 0.2, 0.0, 0.0]])
    tr = time_parameterize(P, V, A)
    h = 1e-6
    for t in np.linspace(0.001, tr.duration_s - 0.001, 50):
        q_p, qd_p, _ = tr.sample(t + h)
        q_m, qd_m, _ = tr.sample(t - h)
        _, qd, qdd = tr.sample(t)
        # central differences at h = 1e-6 s: 1e-6 rad/s except within h of an acceleration switch
        np.testing.assert_allclose((q_p - q_m) / (2 * h), qd, atol=1e-4)


def test_the_limiting_joint_runs_at_its_limit() -> None:
    # a long J1 move coasts at J1's top speed; a short one is a triangle at J1's acceleration
    for dist, coasts in ((60.0, True), (0.2, False)):
        P = np.array([np.zeros(6), [dist, 0, 0, 0, 0, 0]])
        tr = time_parameterize(P, V, A)
        _, qd, qdd = tr.sample_many(np.linspace(0, tr.duration_s, 2001))
        assert np.abs(qdd[:, 0]).max() == pytest.approx(A[0])
        if coasts:
            assert np.abs(qd[:, 0]).max() == pytest.approx(V[0])
            assert tr.duration_s == pytest.approx(dist / V[0] + V[0] / A[0])
        else:
            assert tr.duration_s == pytest.approx(2 * np.sqrt(dist / A[0]))


def test_rest_before_and_after() -> None:
    P = np.array([np.zeros(6), np.ones(6)])
    tr = time_parameterize(P, V, A)
    for t in (-1.0, 0.0, tr.duration_s, tr.duration_s + 1.0):
        _, qd, qdd = tr.sample(t)
        assert not np.any(qd) and not np.any(qdd)
    assert time_parameterize(np.zeros((1, 6)), V, A).duration_s == 0.0


def test_the_compiled_peak_share_equals_numpy_bit_for_bit() -> None:
    from ttrobot.planning.timing import _peak_share, _peak_share_numpy

    rng = np.random.default_rng(5)
    s_grid = np.linspace(0.0, 1.0, 11)
    for _ in range(200):
        m, c, g = (rng.normal(0.0, rng.choice([0.1, 3.0]), (11, 6)) for _ in range(3))
        f = rng.normal(0.0, 1.0, 6)
        lim = rng.uniform(0.5, 12.0, 6)
        V = float(rng.uniform(0.5, 30.0))
        # accelerations from triangles (V never reached) to long coasts, as the torque timing's candidates span
        cand = np.exp(np.linspace(np.log(rng.uniform(0.1, 10.0)), np.log(rng.uniform(10.0, 4000.0)), int(rng.integers(1, 41))))
        # only IEEE arithmetic and square roots, in the same order: the same floats, not merely close
        np.testing.assert_array_equal(_peak_share(s_grid, m, c, g, f, lim, V, cand),
                                      _peak_share_numpy(s_grid, m, c, g, f, lim, V, cand))


def test_linspace_gives_numpys_floats() -> None:
    """The timing's and the motion checks' own linspace: numpy's floats bit for bit (the unit interval's kept grids
    included, each a fresh array), for ends of either order and sign and counts from 2 to thousands."""
    from ttrobot.planning.timing import linspace

    rng = np.random.default_rng(8)
    for _ in range(400):
        n = int(rng.choice([2, 3, 11, 40, 16, int(rng.integers(2, 5000))]))
        a, b = (0.0, 1.0) if rng.random() < 0.3 else tuple(float(x) for x in rng.normal(0.0, rng.choice([1e-3, 1.0, 50.0]), 2))
        got = linspace(a, b, n)
        assert got.tobytes() == np.linspace(a, b, n).tobytes(), (a, b, n)
        got[0] = 7.0  # a caller's own array: the kept grid is not changed
        assert linspace(a, b, n).tobytes() == np.linspace(a, b, n).tobytes()
    assert linspace(0.5, 0.5, 4).tobytes() == np.linspace(0.5, 0.5, 4).tobytes()


def _along_numpy(limit: np.ndarray, dq: np.ndarray) -> float:
    """The path parameter's limit as the timing computed it in numpy before (the reference)."""
    mag = np.abs(dq)
    moving = mag > 0.0
    return float(np.min(limit[moving] / mag[moving]))


def test_the_segments_limits_are_numpys_floats() -> None:
    """Each segment's top speed and acceleration (floats in a list now, not numpy's masked arrays) are the very floats
    of the masked numpy form, for paths with joints at rest, a segment with none moving, tiny and long moves."""
    rng = np.random.default_rng(12)
    for P in _paths(rng):
        P[:, rng.integers(0, 6)] = 0.3  # a joint at rest all along
        P = np.vstack([P[:1], P])  # a first segment along which nothing moves
        tr = time_parameterize(P, V, A)
        segs = [(a, b - a) for a, b in zip(P[:-1], P[1:]) if np.any(b != a)]
        assert len(tr._segs) == len(segs)
        for g, (_, dq) in zip(tr._segs, segs):
            Vs, As = _along_numpy(V, dq), _along_numpy(A, dq)
            tri = Vs * Vs / As >= 1.0
            assert g.s_ddot_max == As
            assert g.s_dot_max == (As * np.sqrt(1.0 / As) if tri else Vs)


def test_the_torque_timing_takes_the_arms_rows_as_its_calls() -> None:
    """Bullet's model through the arm's ``inverse_dynamics_rows`` (one Bullet call a row without the per-call glue):
    the same floats as each row through ``inverse_dynamics``, and the timing's grid of three terms is those calls
    (the trajectories alike: ``tests/planning/test_dynamics.py``)."""
    from ttrobot.config import load_config, with_launcher
    from ttrobot.planning.timing import model_terms
    from ttrobot.sim.world import World

    cfg = with_launcher(load_config(), "whole_table")
    rng = np.random.default_rng(4)
    with World(cfg, with_arm=True) as w:
        arm = w.arm
        assert arm is not None
        Q, QD, QDD = (rng.normal(0.0, 1.0, (9, 6)) for _ in range(3))
        rows = arm.inverse_dynamics_rows(Q, QD, QDD)
        each = np.array([arm.inverse_dynamics(q, qd, qdd) for q, qd, qdd in zip(Q, QD, QDD)])
        assert rows.shape == (9, 6) and rows.tobytes() == each.tobytes()
        z6, dq = np.zeros(6), rng.normal(0.0, 1.0, 6)
        grid = [arm.inverse_dynamics(q, z6, z6) for q in Q] + [arm.inverse_dynamics(q, z6, dq) for q in Q] + \
            [arm.inverse_dynamics(q, dq, z6) for q in Q]
        assert model_terms(arm.inverse_dynamics)(Q, dq).tobytes() == np.array(grid).tobytes()
        plain = model_terms(lambda q, qd, qdd: arm.inverse_dynamics(q, qd, qdd))  # the one-call-a-row path
        assert plain(Q, dq).tobytes() == np.array(grid).tobytes()


def test_the_searchs_leading_run_is_the_peak_shares() -> None:
    """The search's compiled answer (the last of the leading run of candidates whose peak share is at most 1, -1 when
    the first is over) is the one the shares give, over candidates from all good to all over (NaN counts as over)."""
    from ttrobot.planning._timing_kernel import leading_good
    from ttrobot.planning.timing import _peak_share

    rng = np.random.default_rng(15)
    s_grid = np.linspace(0.0, 1.0, 11)
    seen = set()
    for k in range(300):
        m, c, g = (rng.normal(0.0, rng.choice([0.1, 3.0]), (11, 6)) for _ in range(3))
        if k % 50 == 0:
            g[3, 2] = np.nan
        f = rng.normal(0.0, 1.0, 6)
        lim = rng.uniform(0.5, 12.0, 6) * (1e3 if k % 7 == 0 else 1.0)  # some limits no candidate reaches
        V = float(rng.uniform(0.5, 30.0))
        cand = np.exp(np.linspace(np.log(rng.uniform(0.1, 10.0)), np.log(rng.uniform(10.0, 4000.0)), 40))
        ok = _peak_share(s_grid, m, c, g, f, lim, V, cand) <= 1.0
        want = int(np.argmin(ok)) - 1 if not ok.all() else len(cand) - 1
        got = leading_good(s_grid, m, c, g, f, lim, V, cand)
        assert got == want
        seen.add("none" if want < 0 else "all" if want == len(cand) - 1 else "some")
    assert seen == {"none", "all", "some"}


def test_compiled_duration_bounds_are_the_references_floats() -> None:
    """``duration_bounds`` (one compiled pass) gives ``duration_bounds_reference``'s floats on random paths of 1-4
    waypoints, some with a still joint or a repeated waypoint (no moving segment: 0 s), under random limits."""
    from ttrobot.planning.timing import duration_bounds, duration_bounds_reference

    rng = np.random.default_rng(4)
    for _ in range(400):
        v, a, cap = rng.uniform(1, 30, 6), rng.uniform(5, 60, 6), rng.uniform(1, 120, 6)
        P = rng.normal(0.0, 1.0, (int(rng.integers(1, 5)), 6))
        if len(P) > 1 and rng.random() < 0.3:
            P[1] = P[0]
        if rng.random() < 0.3:
            P[:, int(rng.integers(0, 6))] = 0.25
        assert duration_bounds(P, v, a, cap) == duration_bounds_reference(P, v, a, cap)
