"""The computed-torque tracker: sim-free closed loops against a known model, and one short execution in PyBullet."""

from __future__ import annotations

import numpy as np
import pytest

from tests.control.tracking_checks import assert_law_is_numpys
from tests.planning.reach import REACHED_Y_MIN_M
from ttrobot.config import Config
from ttrobot.control.tracking import TrajectoryTracker
from ttrobot.planning.timing import time_parameterize

INERTIA = np.array([0.3, 0.35, 0.1, 0.004, 0.003, 0.0002])  # kg m^2, the arm's order of magnitude
TAU_MAX = np.array([12.0, 12.0, 12.0, 12.0, 6.87, 6.87])


def _gravity(q: np.ndarray) -> np.ndarray:
    return np.array([0.0, -4.0 * np.sin(q[1]), -1.0 * np.sin(q[1] + q[2]), 0.0, 0.0, 0.0])


def _model(scale: float = 1.0):  # type: ignore[no-untyped-def]
    def inverse_dynamics(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        return scale * (INERTIA * qdd + _gravity(q))

    return inverse_dynamics


def _simulate(tracker: TrajectoryTracker, q0: np.ndarray, t_end: float, dt: float = 1.0 / 960) -> tuple[np.ndarray, float]:
    """Semi-implicit Euler of the true plant I qdd = tau - g(q); returns the final q and the largest |e|."""
    q, qd, t, worst = q0.copy(), np.zeros(6), 0.0, 0.0
    while t < t_end:
        tau = tracker.torque(t, q, qd)
        assert np.all(np.abs(tau) <= TAU_MAX + 1e-12)
        qdd = (tau - _gravity(q)) / INERTIA
        qd = qd + qdd * dt
        q = q + qd * dt
        t += dt
        worst = max(worst, float(np.max(np.abs(tracker.trajectory.sample(t)[0] - q))))
    return q, worst


def _tracker(cfg: Config, scale: float = 1.0) -> tuple[TrajectoryTracker, np.ndarray, np.ndarray]:
    q0 = np.array(cfg.agent.ready_q_rad)
    q1 = q0 + np.array([-0.6, 0.5, -0.45, 0.0, -0.2, -0.6])
    v = np.array([m.max_velocity_rad_s for m in cfg.arm.motors]) * cfg.planning.velocity_scale
    traj = time_parameterize(np.array([q0, q1]), v, np.array(cfg.planning.acceleration_limit_rad_s2))
    trk = TrajectoryTracker(traj, _model(scale), np.array(cfg.control.kp), np.array(cfg.control.kd),
                            np.array(cfg.control.ki), TAU_MAX, cfg.control.track_integral_limit_rad_s)
    return trk, q0, q1


def test_an_exact_model_tracks_closely_and_holds_the_end(cfg: Config) -> None:
    trk, q0, q1 = _tracker(cfg)
    q, worst = _simulate(trk, q0, trk.trajectory.duration_s + 0.2)
    # with the exact model only the one-step lag of a 960 Hz loop is left: ~1e-4 rad
    assert worst < 1e-3
    np.testing.assert_allclose(q, q1, atol=1e-4)  # and it holds the end pose


def test_a_wrong_model_still_converges(cfg: Config) -> None:
    # the model 20 % off in inertia and gravity: the feedback makes up the difference
    trk, q0, q1 = _tracker(cfg, scale=0.8)
    q, worst = _simulate(trk, q0, trk.trajectory.duration_s + 0.5)
    assert worst < 0.05  # rad: a visible but bounded lag while the trajectory accelerates
    # the P-D loop alone leaves 20 % of gravity / kp: ~1e-3 rad on J2 at rest
    np.testing.assert_allclose(q, q1, atol=3e-3)


def test_torques_are_clipped_and_bad_readings_give_zero(cfg: Config) -> None:
    trk, q0, _ = _tracker(cfg)
    tau = trk.torque(0.1, q0 + 1.0, np.full(6, -20.0))  # far off the trajectory
    assert np.all(np.abs(tau) <= TAU_MAX)
    assert np.any(np.abs(tau) == TAU_MAX)
    for q, qd in ((np.full(6, np.nan), np.zeros(6)), (np.zeros(6), np.full(6, np.inf)), (np.zeros(5), np.zeros(6))):
        assert not np.any(trk.torque(0.1, q, qd))


def test_a_short_execution_in_pybullet_reaches_the_target(cfg: Config) -> None:
    from ttrobot.experiments.planners import run_execution

    sw = cfg.strike_window
    # a far, low corner of the part of the window the default pre-strike pose reaches
    targets = np.array([[sw.plane_x_m, REACHED_Y_MIN_M + 0.01, sw.z_min_m + 0.03],
                        [sw.plane_x_m, 0.9, 0.4]])
    runs = run_execution(cfg, targets, show_progress=False)
    for r in runs:
        assert r.kind == "ok"
        assert r.position_error_m <= 0.005  # the requirement: 5 mm and 2 deg at the trajectory's end
        assert r.orientation_error_deg <= 2.0
        assert r.violations == 0
        assert r.arm_contacts == 0
        assert r.peak_torque_fraction <= 1.0 + 1e-9
        assert r.settle_s <= cfg.control.track_hold_s


@pytest.mark.parametrize("t", [-1.0, 0.0])
def test_before_the_start_it_holds_the_start(cfg: Config, t: float) -> None:
    trk, q0, _ = _tracker(cfg)
    tau = trk.torque(t, q0, np.zeros(6))
    np.testing.assert_allclose(tau, _gravity(q0), atol=1e-9)  # gravity compensation only


def test_the_compiled_law_gives_the_numpy_laws_torques_bit_for_bit() -> None:
    """``torque`` (compiled, ``ki`` 0) against ``torque_numpy`` on a moving trajectory, readings near and far (some
    saturating the motors), read-only encoder arrays as the arm hands them out; and a non-finite reading gives zeros."""
    rng = np.random.default_rng(5)
    M = np.diag([2.0, 1.5, 0.8, 0.05, 0.02, 3.5e-4]) + 0.01

    def model(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        return M @ np.asarray(qdd, float) + 0.3 * np.sin(q) + 0.01 * qd

    traj = time_parameterize(np.array([np.zeros(6), np.full(6, 0.8)]), np.full(6, 3.0), np.full(6, 20.0))
    kp, kd = np.full(6, 400.0), np.full(6, 40.0)
    args = (traj, model, kp, kd, np.zeros(6), np.array([30.0, 30.0, 10.0, 2.0, 1.0, 0.3]), 0.1, np.full(6, 0.02))
    # (one tracker for both: without the integral term neither call keeps state the other reads)
    assert_law_is_numpys(TrajectoryTracker(*args), traj, np.linspace(-0.05, traj.duration_s + 0.1, 300), rng, 0.5, 2,
                         np.nan)
