"""The arm's per-step shortcuts give what their long forms give: the watch's peaks, the drives' commands, and the
tracker's model at an encoders' reading."""

from __future__ import annotations

from typing import Any

import numpy as np
import pybullet as pb
import pytest

from ttrobot.config import Config
from ttrobot.control.tracking import TrajectoryTracker
from ttrobot.sim.world import World


def test_the_watch_records_every_steps_peaks(cfg: Config) -> None:
    """Peaks are taken only on steps past a joint's bars: they still equal the running max of |qd| and |tau| (an idle
    drive gives none) over every step, through torque commands that idle, saturate and swing the arm."""
    rng = np.random.default_rng(3)
    with World(cfg, with_arm=True) as w:
        arm = w.arm
        assert arm is not None
        w.park_ball()
        arm.reset(np.array([0.0, 0.5, 1.5, 0.0, -0.6, 0.0]))
        peak_v, peak_tau = np.zeros(6), np.zeros(6)
        for k in range(240):
            if k % 2 == 0:
                tau = rng.normal(0.0, 0.4, 6) * arm.max_torque * rng.integers(0, 2, 6)  # some drives idle
                arm.command_torques(tau)
            w.step()
            st = arm.state()
            peak_v = np.maximum(peak_v, np.abs(st.qd_rad_s))
            peak_tau = np.maximum(peak_tau, np.abs(arm.applied_torque))
            assert arm.peak_abs_velocity.tobytes() == peak_v.tobytes()
            assert arm.peak_abs_torque.tobytes() == peak_tau.tobytes()
        assert np.all(peak_v > 0.0)


def _long_form(arm: Any, tau: np.ndarray) -> tuple[list[float], list[float], list[float]]:
    """The drives' (on, target, force) as command_torques made them one joint at a time, the whole command checked."""
    t = np.asarray(tau, float)
    if t.shape != (6,) or not np.isfinite(t @ t):
        t = np.zeros(6)
    on, target, force = [], [], []
    for x, hi, v in zip(t.tolist(), arm.max_torque.tolist(), arm.max_velocity.tolist()):
        if x == 0.0:
            on.append(0.0), target.append(0.0), force.append(0.0)
        else:
            on.append(1.0), target.append(v if x > 0 else -v), force.append(min(abs(x), hi))
    return on, target, force


def _cases(arm: Any, rng: np.random.Generator) -> list[np.ndarray]:
    """Torque commands within and past the peaks, idle drives (a zero, a negative zero), NaN, inf, absurd, short."""
    peak = arm.max_torque
    return [rng.uniform(-0.9, 0.9, 6) * peak, rng.uniform(-2.0, 2.0, 6) * peak, np.zeros(6),
            np.array([1.0, -0.0, 0.0, -1.0, 2.0, -3.0]), np.array([np.nan, 1, 1, 1, 1, 1]),
            np.array([np.inf, 1, 1, 1, 1, 1]), np.full(6, 1e160), np.ones(5)]


def test_the_compiled_drives_move_the_arm_alike(cfg: Config) -> None:
    """The drives' command from compiled code (``sim/_bullet_kernel.drive_command``) sets the same drives as
    PyBullet's Python call: the same on/off and, a step later, the same joint states, case by case."""
    rng = np.random.default_rng(4)
    with World(cfg, with_arm=True) as fast, World(cfg, with_arm=True) as slow:
        assert fast.arm is not None and slow.arm is not None and fast.arm._bullet is not None
        slow._fast = None
        slow.arm.drop_bullet_c()
        for w in (fast, slow):
            w.park_ball()
            w.arm.reset(np.array([0.0, 0.5, 1.5, 0.0, -0.6, 0.0]))  # type: ignore[union-attr]
        for tau in _cases(fast.arm, rng):
            got = []
            for w in (fast, slow):
                with np.errstate(over="ignore"):
                    w.arm.command_torques(tau)  # type: ignore[union-attr]
                w.step()
                got.append((list(w.arm._on), w.arm.state().q_rad.tobytes(), w.arm.state().qd_rad_s.tobytes()))  # type: ignore[union-attr]
            assert got[0] == got[1], tau
            with np.errstate(over="ignore"):
                assert got[0][0] == _long_form(fast.arm, tau)[0]


def test_the_drives_commands_equal_their_long_form(cfg: Config, monkeypatch: pytest.MonkeyPatch) -> None:
    sent: list[tuple[Any, ...]] = []
    monkeypatch.setattr(pb, "setJointMotorControlArray", lambda *a, **k: sent.append(a))
    rng = np.random.default_rng(4)
    with World(cfg, with_arm=True) as w:
        arm = w.arm
        assert arm is not None
        w._fast = None
        arm.drop_bullet_c()  # PyBullet's Python call (the compiled one: test_the_compiled_drives_move_the_arm_alike)
        for tau in _cases(arm, rng):
            with np.errstate(over="ignore"):  # (1e160 squared)
                arm.command_torques(tau)
                on, target, force = _long_form(arm, tau)
            got = sent[-1]
            assert (list(got[4]), list(got[5]), list(arm._on)) == (target, force, on), tau


def test_the_tracker_at_an_encoders_reading_gives_the_numpy_law_bit_for_bit(cfg: Config) -> None:
    """At the arm's own reading the tracker takes M and the bias from the arm (M @ a + bias, the compiled law around
    it): the same torques as the numpy reference through ``ArmHandle.inverse_dynamics``."""

    class Line:
        duration_s = 0.3

        def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            s = min(max(t / self.duration_s, 0.0), 1.0)
            return np.full(6, 0.4 * s), np.full(6, 0.4 / self.duration_s), np.zeros(6)

    with World(cfg, with_arm=True) as w:
        arm = w.arm
        assert arm is not None
        w.park_ball()
        arm.reset(np.array([0.0, 0.5, 1.5, 0.0, -0.6, 0.0]))
        fast = TrajectoryTracker.from_config(cfg, Line(), arm.inverse_dynamics)
        ref = TrajectoryTracker.from_config(cfg, Line(), arm.inverse_dynamics)
        for _ in range(120):
            st = arm.state()
            a, b = fast.torque(w.t, st.q_rad, st.qd_rad_s), ref.torque_numpy(w.t, st.q_rad, st.qd_rad_s)
            assert a.tobytes() == b.tobytes()
            arm.command_torques(a)
            w.step()
