"""The striking point estimator: prior + residual from two samples, and a typed "no strike" for every bad input."""

from __future__ import annotations

import math
import subprocess
import sys
from typing import NamedTuple

import numpy as np
import pytest

from ttrobot.estimation.estimator import REASONS, Estimate, NoStrike, StrikePointEstimator
from ttrobot.estimation.model import Normaliser, ResidualMLP
from ttrobot.physics.prior import physics_prior, prior_features

DT = 1 / 240
P0 = np.array([2.70, 0.70, 0.55])
V0 = np.array([-5.75, 0.05, 0.10])


class S(NamedTuple):
    """A stand-in for ttrobot.sim.camera.Sample (the estimator must not need the simulator)."""

    t_s: float
    p_m: np.ndarray


def _samples(p0=P0, v0=V0, t0=0.0, dt=DT):
    return [S(t0, np.asarray(p0, float)), S(t0 + dt, np.asarray(p0, float) + np.asarray(v0, float) * dt)]


@pytest.fixture(scope="module")
def mlp():
    rng = np.random.default_rng(0)
    X = rng.normal(size=(50, 10))
    Y = np.stack([1e-3 * rng.normal(size=50), 0.05 + 0.02 * rng.normal(size=50), 0.13 + 0.02 * rng.normal(size=50)], 1)
    norm = Normaliser.fit(X, Y, 1.1, (0.001, 0.001, 0.001))
    return ResidualMLP(0.3 * rng.normal(size=(8, 10)), 0.1 * rng.normal(size=8), 0.3 * rng.normal(size=(3, 8)),
                       0.1 * rng.normal(size=3), norm)


@pytest.fixture(scope="module")
def est(cfg, mlp):
    return StrikePointEstimator(cfg, mlp)


def _prior(cfg, samples):
    (t0, p0), (t1, p1) = samples[0], samples[1]
    return physics_prior(p0, p1, t1 - t0, plane_x_m=cfg.strike_window.plane_x_m, gravity_m_s2=cfg.sim.gravity_m_s2,
                         ball_radius_m=cfg.ball.radius_m, base_xyz_m=cfg.arm.base_xyz_m)


def test_estimate_is_prior_plus_residual(cfg, est, mlp):
    s = _samples(t0=1.25)  # times are in the samples' clock: a later launch shifts t_k and t_s, nothing else
    e = est.estimate(s)
    assert isinstance(e, Estimate) and e.ok
    pr = _prior(cfg, s)
    dy, dz, dt = mlp.predict(prior_features(pr)[None])[0]
    # the hot path (plain floats, folded normalisation) against the dataset path (numpy prior, unfolded MLP)
    tol = 1e-12  # rounding of O(1) values
    np.testing.assert_allclose(e.p_k_m, pr.pk_m, rtol=0, atol=tol)
    np.testing.assert_allclose(e.delta_m, [0.0, dy, dz], rtol=0, atol=tol)
    np.testing.assert_allclose(e.p_s_m, pr.pk_m + [0.0, dy, dz], rtol=0, atol=tol)
    assert e.t_k == pytest.approx(1.25 + pr.tk_s, abs=tol)
    assert e.t_s == pytest.approx(1.25 + pr.tk_s + dt, abs=tol)
    np.testing.assert_allclose(e.v0_m_s, V0, rtol=0, atol=1e-9)  # eq. 1 of exact samples; 1e-9: (p1 - p0) / dt rounding
    np.testing.assert_array_equal(e.p0_m, P0)
    assert e.t_data_s == 1.25 + DT and e.used_residual


def test_prior_only_is_the_ablation(cfg):
    est = StrikePointEstimator.prior_only(cfg)
    s = _samples()
    e = est.estimate(s)
    assert isinstance(e, Estimate) and not e.used_residual
    pr = _prior(cfg, s)
    np.testing.assert_allclose(e.p_s_m, pr.pk_m, rtol=0, atol=1e-12)  # p_s = p_k exactly up to rounding
    assert e.t_s == e.t_k and e.delta_t_s == 0.0
    np.testing.assert_array_equal(e.delta_m, 0.0)


def test_every_sample_form_gives_the_same_answer(est):
    s = _samples()
    ref = est.estimate(s)
    pairs = [(x.t_s, x.p_m) for x in s]
    rows = np.array([[x.t_s, *x.p_m] for x in s])
    lists = [[x.t_s, list(x.p_m)] for x in s]
    for form in (pairs, rows, lists, tuple(s) + (S(1.0, np.zeros(3)),)):  # extra samples beyond two are ignored
        got = est.estimate(form)
        assert isinstance(got, Estimate)
        np.testing.assert_array_equal(got.p_s_m, ref.p_s_m)
        assert got.t_s == ref.t_s


nan, inf = math.nan, math.inf
BAD = {
    "none": ([], "too_few_samples"),
    "one": (_samples()[:1], "too_few_samples"),
    "nan-position": ([S(0.0, np.array([nan, 0.7, 0.5])), _samples()[1]], "non_finite"),
    "inf-position": ([_samples()[0], S(DT, np.array([2.6, inf, 0.5]))], "non_finite"),
    "nan-time": ([S(nan, P0), _samples()[1]], "non_finite"),
    "inf-time": ([_samples()[0], S(inf, P0)], "non_finite"),
    "zero-dt": (_samples(dt=0.0), "bad_time_step"),
    "negative-dt": (_samples(dt=-DT), "bad_time_step"),
    "moving-away": (_samples(v0=(5.0, 0.0, 0.0)), "moving_away"),
    "no-x-motion": (_samples(v0=(0.0, 0.1, 0.0)), "moving_away"),
    "past-plane": (_samples(p0=(0.30, 0.7, 0.3)), "past_plane"),
    "wide-of-window": (_samples(v0=(-5.75, 2.5, 0.1)), "outside_window"),
    "too-high": (_samples(p0=(2.7, 0.7, 2.5), v0=(-12.0, 0.0, 2.0)), "outside_window"),
    "two-vector": ([S(0.0, np.array([2.7, 0.7])), _samples()[1]], "malformed"),
    "text": ([("a", "bcd"), _samples()[1]], "malformed"),
    "scalar-sample": ([3.0, 4.0], "malformed"),
    "not-a-sequence": (42, "malformed"),
}


@pytest.mark.parametrize("samples,reason", list(BAD.values()), ids=list(BAD))
def test_bad_input_is_a_typed_no_strike(est, samples, reason):
    for e in (est, StrikePointEstimator.prior_only(est.cfg)):
        got = e.estimate(samples)
        assert isinstance(got, NoStrike) and not got.ok
        assert got.reason == reason, got.detail
        assert got.reason in REASONS and got.detail


def test_estimator_needs_neither_simulator_nor_torch():
    code = (
        "import sys, numpy as np\n"
        "from ttrobot.config import load_config\n"
        "from ttrobot.estimation.estimator import StrikePointEstimator\n"
        "e = StrikePointEstimator.prior_only(load_config())\n"
        "r = e.estimate([(0.0, np.array([2.7, 0.7, 0.55])), (1/240, np.array([2.676, 0.7, 0.5505]))])\n"
        "assert r.ok, r\n"
        "bad = [m for m in ('pybullet', 'torch', 'sklearn', 'ttrobot.sim') if m in sys.modules]\n"
        "assert not bad, bad\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_the_answer_is_frozen(est):
    e = est.estimate(_samples())
    assert isinstance(e, Estimate)
    with pytest.raises(ValueError):
        e.p_s_m[1] = 0.0  # read-only: a caller cannot change an estimate another caller also holds
