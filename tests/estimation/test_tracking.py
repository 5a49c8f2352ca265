"""The tracking estimator: every sample fitted with BallAero, outliers set aside, the bounce predicted and then observed."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from ttrobot.config import Config, replace
from ttrobot.estimation.tracking import TrackingEstimator
from ttrobot.physics.bounce import TableBounce
from ttrobot.physics.forces import BallAero
from ttrobot.physics.projectile import drag_state

RATE = 240.0


def _noisy(cfg: Config, sigma: float) -> Config:
    return replace(cfg, camera=dataclasses.replace(cfg.camera, noise_std_m=sigma))


def _flight(cfg: Config, p0: np.ndarray, v0: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, float, np.ndarray]:
    """Closed-form linear-drag flight with the simulated table's bounce: positions at ``t`` and the crossing (t_s, p_s)."""
    aero, tb, r, a = BallAero.from_config(cfg), TableBounce.from_config(cfg), cfg.ball.radius_m, cfg.strike_window.plane_x_m
    g, k = aero.g_m_s2, aero.k_lin_1_s
    fine = np.arange(0.0, 1.0, 1e-5)
    P = np.array([drag_state(p0, v0, float(x), g, k)[0] for x in fine])
    ib = int(np.argmax(P[:, 2] <= r))
    t_b = fine[ib]
    pb, vb = drag_state(p0, v0, t_b, g, k)
    vb2, _ = tb.apply(vb)
    pb = pb.copy()
    pb[2] = r

    def at(x: float) -> np.ndarray:
        return drag_state(p0, v0, x, g, k)[0] if x < t_b else drag_state(pb, vb2, x - t_b, g, k)[0]

    post = np.array([drag_state(pb, vb2, float(x), g, k)[0] for x in fine])
    ic = int(np.argmax(post[:, 0] <= a))
    return np.array([at(float(x)) for x in t]), t_b + fine[ic], post[ic]


P0, V0 = np.array([2.70, 0.75, 0.55]), np.array([-5.8, 0.1, 0.1])


def test_noisy_samples_before_the_bounce_put_p_s_within_millimetres(cfg: Config) -> None:
    c = _noisy(cfg, 0.002)
    est = TrackingEstimator(c)
    rng = np.random.default_rng(0)
    t = np.arange(48) / RATE
    P, t_s, p_s = _flight(c, P0, V0, t)
    errs = []
    for _ in range(20):
        e = est.estimate([(float(x), p + rng.normal(0, 0.002, 3)) for x, p in zip(t, P)])
        assert e.ok and e.method == "tracking"
        errs.append(np.linalg.norm(e.p_s_m[1:] - p_s[1:]))
    # 48 samples at 2 mm: the issue measured ~2 mm for a least-squares fit; 6 mm leaves room for the bounce's lever
    assert np.median(errs) < 0.006
    # its own uncertainty is of the right size (within a factor of 3 of the scatter)
    assert 1 / 3 < float(np.max(e.p_s_std_m)) / np.median(errs) < 3 * 3


def test_outliers_and_drops_are_set_aside(cfg: Config) -> None:
    c = _noisy(cfg, 0.001)
    est = TrackingEstimator(c)
    rng = np.random.default_rng(1)
    t = np.arange(40) / RATE
    P, t_s, p_s = _flight(c, P0, V0, t)
    keep = rng.random(len(t)) > 0.2  # 20% of the frames dropped
    S = [(float(x), p + rng.normal(0, 0.001, 3)) for x, p, k in zip(t, P, keep) if k]
    clean = est.estimate(S)
    S[5] = (S[5][0], S[5][1] + np.array([0.0, 0.3, -0.2]))  # wrong detections 20-36 cm off
    S[17] = (S[17][0], S[17][1] + np.array([0.2, 0.0, 0.0]))
    bad = est.estimate(S)
    assert bad.ok and bad.n_rejected >= 2
    # the fit without the outliers is the clean fit (to 0.5 mm: one clean sample may be set aside with them)
    assert np.linalg.norm(bad.p_s_m - clean.p_s_m) < 0.0005
    assert abs(bad.t_s - t_s) < 0.002  # 2 ms: the residual's own bar for t_s


def test_samples_after_the_bounce_take_over(cfg: Config) -> None:
    c = _noisy(cfg, 0.002)
    est = TrackingEstimator(c)
    rng = np.random.default_rng(2)
    t = np.arange(int(0.48 * RATE)) / RATE
    P, t_s, p_s = _flight(c, P0, V0, t)
    e = est.estimate([(float(x), p + rng.normal(0, 0.002, 3)) for x, p in zip(t, P) if x < t_s - 0.03])
    assert e.ok
    # ~25 post-bounce samples on top of ~80 before: well under the 5 mm aim
    assert np.linalg.norm(e.p_s_m[1:] - p_s[1:]) < 0.003
    assert abs(e.t_s - t_s) < 0.001


@pytest.mark.parametrize("bad,reason", [([], "too_few_samples"), ([(0.0, [1, 2])] * 8, "malformed"),
                                        ([(0.0, [np.nan, 0, 0])] * 8, "non_finite")])
def test_bad_input_is_a_typed_no_strike(cfg: Config, bad: list, reason: str) -> None:
    r = TrackingEstimator(cfg).estimate(bad)
    assert not r.ok and r.reason == reason


def test_a_ball_moving_away_is_refused(cfg: Config) -> None:
    t = np.arange(10) / RATE
    r = TrackingEstimator(cfg).estimate([(float(x), P0 + np.array([3.0, 0, 0]) * x) for x in t])
    assert not r.ok and r.reason == "moving_away"


def test_magnus_with_spin_as_a_state_on_data_from_ballaero(cfg: Config) -> None:
    """A spinning ball with quadratic drag and lift, integrated by scipy from BallAero itself: spin in the state fits it."""
    air = dataclasses.replace(cfg.air, drag_coefficient=0.4, lift_coefficient=0.3, spin_decay_1_s=0.5)
    c = replace(cfg, air=air)
    aero = BallAero.from_config(c)
    w0 = np.array([0.0, -150.0, 20.0])  # strong topspin and some sidespin (rad/s)
    p0, v0 = np.array([1.40, 0.7, 0.30]), np.array([-6.0, 0.2, 0.6])

    def f(_t: float, x: np.ndarray) -> np.ndarray:
        v, w = x[3:6], x[6:9]
        return np.concatenate([v, aero.acceleration(v, w), aero.spin_rate(w)])

    def plane(_t: float, x: np.ndarray) -> float:
        return x[0] - c.strike_window.plane_x_m

    plane.terminal = True  # type: ignore[attr-defined]
    t = np.arange(20) / RATE
    sol = solve_ivp(f, (0, 1), np.concatenate([p0, v0, w0]), rtol=1e-10, atol=1e-12, events=plane, dense_output=True)
    assert sol.t_events[0].size == 1 and sol.y_events[0][0][2] > c.ball.radius_m  # crosses before any bounce
    p_true, t_true = sol.y_events[0][0][:3], float(sol.t_events[0][0])
    S = [(float(x), sol.sol(x)[:3]) for x in t]
    spun = TrackingEstimator(c).estimate(S)
    assert spun.ok
    # 20 noise-free samples over 80 ms: 1 mm (RK4 at 2 ms and the spin prior's pull) against >= 5 mm ignoring lift
    assert np.linalg.norm(spun.p_s_m[1:] - p_true[1:]) < 0.001
    assert abs(spun.t_s - t_true) < 0.0005
    no_lift = TrackingEstimator(replace(cfg, air=dataclasses.replace(air, lift_coefficient=0.0))).estimate(S)
    assert no_lift.ok and np.linalg.norm(no_lift.p_s_m[1:] - p_true[1:]) > 0.005
