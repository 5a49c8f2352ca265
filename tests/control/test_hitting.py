"""The hitting controller on a simple arm model (no simulator): speed at contact, torque limits, holding, braking."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ttrobot.config import Config
from ttrobot.control.hitting import (
    BRAKE,
    REST,
    SWING,
    WAIT,
    HittingController,
    StrikeSchedule,
    joint_inertia_diagonal,
    max_speed_within_range,
)
from ttrobot.errors import Refusal

DT = 1.0 / 960.0


class CoupledArm:
    """A rigid 6-joint model: constant mass matrix with J1-J4 and J2-J5 coupling, gravity on J2, viscous friction.

    ``M qdd + g(q) + b qd = tau``, integrated with semi-implicit Euler at the physics rate; the
    controller's model ``inverse_dynamics`` leaves the friction out (as PyBullet's does).
    """

    def __init__(self, cfg: Config) -> None:
        M = np.diag([0.14, 0.19, 0.064, 0.0028, 0.004, 0.00035])
        M[0, 3] = M[3, 0] = 0.002  # J4 spinning pushes J1: the holding joints must resist it
        M[1, 4] = M[4, 1] = 0.002
        self.M = M
        self.Minv = np.linalg.inv(M)
        self.b = np.array([m.damping_n_m_s for m in cfg.arm.motors])
        self.tmax = np.array([m.max_torque_n_m for m in cfg.arm.motors])

    def gravity(self, q: np.ndarray) -> np.ndarray:
        g = np.zeros(6)
        g[1] = -3.5 * np.sin(q[1] + 0.7)
        return g

    def inverse_dynamics(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        return self.M @ qdd + self.gravity(q)

    def step(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        tau = np.clip(tau, -self.tmax, self.tmax)
        qdd = self.Minv @ (tau - self.gravity(q) - self.b * qd)
        qd = qd + DT * qdd
        return q + DT * qd, qd


Q_READY = np.array([0.0, 0.66, 1.7, 0.0, -0.79, 0.04])


def _run(cfg: Config, omega: np.ndarray, q0: np.ndarray = Q_READY, t_s: float = 0.5, t_end: float = 0.7):
    arm = CoupledArm(cfg)
    ctrl = HittingController(cfg, arm.inverse_dynamics)
    sched = ctrl.schedule(q0, omega, t_s)
    q, qd = q0.copy(), np.zeros(6)
    log = []
    t = 0.0
    while t < t_end:
        tau = ctrl.torques(t, q, qd)
        log.append((t, q.copy(), qd.copy(), tau.copy(), ctrl.phase))
        q, qd = arm.step(q, qd, tau)
        t += DT
    return sched, log, arm


def _at(log, t):
    return min(log, key=lambda r: abs(r[0] - t))


@pytest.mark.parametrize("omega", [(0.0, -7.0, 5.0), (4.0, -6.0, -6.0), (-10.0, 3.0, 1.0)], ids=["forward", "mixed", "roll"])
def test_reaches_commanded_velocity_before_contact(cfg: Config, omega: tuple[float, float, float]) -> None:
    w = np.array(omega)
    sched, log, arm = _run(cfg, w)
    assert isinstance(sched, StrikeSchedule) and not sched.limited.any()
    # contact comes 40-60 ms into the swing (measured in PyBullet); check from 30 ms on
    for t in np.arange(sched.t_trigger_s + 0.03, sched.t_brake_s, 0.005):
        qd = _at(log, t)[2]
        # 0.05 rad/s: 1% of a typical speed; the simple model is exact, so only the unmodelled friction is left
        assert np.all(np.abs(qd[3:] - w) < 0.05), (t, qd[3:], w)


def test_torques_within_limits_and_pose_held(cfg: Config) -> None:
    sched, log, arm = _run(cfg, np.array([-25.0, -7.5, 6.0]))
    assert isinstance(sched, StrikeSchedule)
    taus = np.array([r[3] for r in log])
    assert np.all(np.abs(taus) <= arm.tmax + 1e-9)
    dq = np.array([r[1][:3] - Q_READY[:3] for r in log])
    # J1-J3 hold the contact-ready pose to 5 mrad (0.9 mm at the blade per 0.17 m lever) through the swing
    assert np.max(np.abs(dq)) < 5e-3


def test_phases_wait_swing_brake_rest(cfg: Config) -> None:
    sched, log, _ = _run(cfg, np.array([0.0, -7.0, 5.0]))
    assert isinstance(sched, StrikeSchedule)
    phase = {round(r[0], 4): r[4] for r in log}
    ts = sorted(phase)
    first = {p: next(t for t in ts if phase[t] == p) for p in (SWING, BRAKE, REST)}
    assert phase[ts[0]] == WAIT
    assert abs(first[SWING] - sched.t_trigger_s) <= DT
    assert abs(first[BRAKE] - sched.t_brake_s) <= DT
    assert first[REST] > first[BRAKE]
    # at the end the wrist is at rest (below the configured rest speed) and held there
    assert np.all(np.abs(log[-1][2][3:]) < cfg.control.strike_rest_speed_rad_s)


def test_swing_never_reaches_the_j5_limit(cfg: Config) -> None:
    lim = cfg.arm.motors[4].lower_rad
    q0 = Q_READY.copy()
    q0[4] = lim + 0.4  # close to J5's lower limit, swinging toward it at top speed
    sched, log, _ = _run(cfg, np.array([0.0, -7.9, 0.0]), q0=q0)
    assert isinstance(sched, StrikeSchedule)
    assert sched.limited[1] and -7.9 < sched.omega_rad_s[1] < 0.0
    q5 = np.array([r[1][4] for r in log])
    assert q5.min() >= lim + 0.5 * cfg.control.strike_brake_margin_rad  # half the margin: braking is modelled conservatively


def test_range_check_formula() -> None:
    # w T + w^2 / (2 a) = room at the returned speed
    w = max_speed_within_range(0.5, 0.075, 800.0)
    assert w * 0.075 + w * w / 1600.0 == pytest.approx(0.5, rel=1e-12)
    assert max_speed_within_range(-0.1, 0.075, 800.0) == 0.0


def test_late_call_starts_the_swing_late_and_says_so(cfg: Config) -> None:
    arm = CoupledArm(cfg)
    ctrl = HittingController(cfg, arm.inverse_dynamics)
    sched = ctrl.schedule(Q_READY, np.array([0.0, -7.0, 0.0]), 0.5)
    assert isinstance(sched, StrikeSchedule)
    ctrl.torques(sched.t_trigger_s + 0.02, Q_READY, np.zeros(6))  # first asked 20 ms after the trigger
    assert ctrl.phase == SWING and ctrl.swing_started_s == pytest.approx(sched.t_trigger_s + 0.02)


def test_bad_input_is_no_strike_and_holds(cfg: Config) -> None:
    arm = CoupledArm(cfg)
    ctrl = HittingController(cfg, arm.inverse_dynamics)
    out = ctrl.schedule(Q_READY, np.array([np.nan, 0.0, 0.0]), 0.5)
    assert isinstance(out, Refusal) and out.reason == "bad_input"
    tau = ctrl.torques(0.6, Q_READY, np.zeros(6))
    assert np.all(np.isfinite(tau)) and ctrl.phase == WAIT


def test_inertia_diagonal_from_inverse_dynamics(cfg: Config) -> None:
    arm = CoupledArm(cfg)
    assert np.allclose(joint_inertia_diagonal(arm.inverse_dynamics, Q_READY), np.diag(arm.M), atol=1e-12)
    # the schedule's: the wrist's three alone (4 calls, not 7), the same floats as the whole diagonal's
    full = joint_inertia_diagonal(arm.inverse_dynamics, Q_READY)
    np.testing.assert_array_equal(joint_inertia_diagonal(arm.inverse_dynamics, Q_READY, (3, 4, 5)), full[3:6])


def test_velocity_commands_clipped_to_top_speed(cfg: Config) -> None:
    sched, _, _ = _run(cfg, np.array([100.0, 0.0, 0.0]), t_end=0.01)
    assert isinstance(sched, StrikeSchedule)
    vmax = cfg.arm.motors[3].max_velocity_rad_s
    assert sched.omega_rad_s[0] == pytest.approx(vmax * (1 - cfg.control.strike_velocity_margin))
    assert sched.limited[0]


def test_schedule_times_follow_the_config(cfg: Config) -> None:
    c = dataclasses.replace(cfg.control, strike_lead_s=0.05, strike_swing_s=0.04)
    cfg2 = dataclasses.replace(cfg, control=c)
    ctrl = HittingController(cfg2, CoupledArm(cfg2).inverse_dynamics)
    s = ctrl.schedule(Q_READY, np.zeros(3), 1.0)
    assert isinstance(s, StrikeSchedule)
    assert s.t_trigger_s == pytest.approx(0.95) and s.t_brake_s == pytest.approx(0.99)


def test_the_compiled_law_gives_the_model_calls_torques(cfg: Config) -> None:
    """With a compiled model (``ChainModel``, here a made-up chain) the one-call law (:func:`strike_law`) gives the
    model-call path's torques (:meth:`HittingController._drive` with the same model) to rounding, through the hold,
    the swing's saturated shares and the brake; the phases and integrals alike."""
    from ttrobot.planning.dynamics import ChainModel

    rng = np.random.default_rng(8)
    nb = 6
    rot = np.stack([np.linalg.qr(rng.normal(size=(3, 3)))[0] for _ in range(nb)])
    rot *= np.sign(np.linalg.det(rot))[:, None, None]
    axis = rng.normal(size=(nb, 3))
    axis /= np.linalg.norm(axis, axis=1)[:, None]
    model = ChainModel(np.arange(-1, nb - 1), np.arange(nb), axis, rot, rng.normal(0.0, 0.15, (nb, 3)),
                       np.array([3.0, 2.5, 1.5, 0.6, 0.3, 0.15]), rng.normal(0.0, 0.05, (nb, 3)),
                       rng.uniform(1e-4, 2e-2, (nb, 3)), np.array([0.0, 0.0, 9.81]))
    fused = HittingController(cfg, model)  # a compiled model: its packed form, one call a tick
    ref = HittingController(cfg, lambda q, qd, qdd: model(q, qd, qdd))  # any other callable: its calls
    assert fused._chain is not None and ref._chain is None
    q0 = rng.normal(0.0, 0.5, 6)
    for ctrl in (fused, ref):
        ctrl.schedule(q0, np.array([9.0, -8.0, 7.0]), 0.1)
    dt, scales = 1.0 / cfg.control.control_hz, []
    for k in range(int(0.25 / dt)):
        t = k * dt
        q = q0 + rng.normal(0.0, 0.05, 6)
        qd = rng.normal(0.0, 2.0, 6) * (1 + 10 * (k % 7 == 0))
        a, b = fused.torques(t, q, qd), ref.torques(t, q, qd)
        np.testing.assert_allclose(a, b, rtol=0.0, atol=1e-9)
        assert fused.phase == ref.phase
        scales.append(min(abs(a[i]) < cfg.arm.max_torque_n_m[i] * (1 - 1e-12) for i in range(6)))
    np.testing.assert_allclose(fused._integral, ref._integral, rtol=0.0, atol=1e-12)
    assert not all(scales)  # some ticks saturated a motor (the shares' path)
