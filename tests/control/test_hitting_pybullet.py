"""The hitting controller on the simulated arm: the commanded wrist speed at contact, within every limit."""

from __future__ import annotations

import numpy as np
import pytest

from ttrobot.config import Config
from ttrobot.control.hitting import HittingController
from ttrobot.episode import strike_episode
from ttrobot.sim.world import World
from ttrobot.strike.striker import truth_source


@pytest.mark.parametrize("omega", [(0.0, -7.0, 4.0), (3.0, -6.5, -5.0)], ids=["pitch-yaw", "all-three"])
def test_commanded_velocity_at_contact_in_pybullet(cfg: Config, omega: tuple[float, float, float]) -> None:
    w = np.array(omega)
    with World(cfg, with_arm=True) as world:
        o = strike_episode(cfg, world, 2024, lambda v0, ps: w, truth_source())
        arm = world.arm
        assert arm is not None
        peak_v = arm.peak_abs_velocity.copy()
        peak_tau = arm.peak_abs_torque.copy()
        vmax, tmax = arm.max_velocity.copy(), arm.max_torque.copy()
    assert o.contact and o.violations == 0 and not o.guard_tripped
    # 0.1 rad/s (1-2% of the commanded speeds): the rigid-body model is PyBullet's own, friction is fed
    # forward; what is left is the coupling through the holding joints in the last steps before contact
    assert np.all(np.abs(o.qd_contact_rad_s[3:] - w) < 0.1), o.qd_contact_rad_s
    # the holding joints stayed still (their speed at contact: 0.05 rad/s moves the blade < 0.1 mm per step)
    assert np.all(np.abs(o.qd_contact_rad_s[:3]) < 0.05)
    assert np.all(peak_tau <= tmax * (1 + 1e-9))
    assert np.all(peak_v <= vmax * 1.02)  # the arm handle's own tolerance for a saturated drive
    assert np.all(o.max_abs_q_rad[4:] < np.array([m.upper_rad for m in cfg.arm.motors[4:]]))


def test_reading_model_gives_the_same_torques_as_the_model_calls(cfg: Config) -> None:
    """At the encoders' reading the controller makes ``M a + bias`` itself (``ArmHandle.reading_dynamics``): the
    same torques, bit for bit, as through ``inverse_dynamics`` one call at a time, through wait, swing, brake, rest.
    With the arm's compiled model (an arm handle's ``inverse_dynamics``: the default) the law is one compiled call: the
    same torques to rounding (the model is Bullet's to rounding), the same phases and integrals."""
    with World(cfg, with_arm=True) as world:
        arm = world.arm
        assert arm is not None
        q0 = np.array([0.0, 0.66, 1.7, 0.0, -0.79, 0.04])
        arm.reset(q0)
        compiled = HittingController(cfg, arm.inverse_dynamics)
        fast = HittingController(cfg, arm.inverse_dynamics)
        fast._chain = None  # M and the bias at the reading
        slow = HittingController(cfg, lambda q, qd, qdd: arm.inverse_dynamics(q, qd, qdd))  # no reading_dynamics
        assert compiled._chain is not None and fast._reading is not None and slow._reading is None
        assert slow._chain is None
        for ctrl in (compiled, fast, slow):
            ctrl.schedule(q0, np.array([3.0, -6.5, -5.0]), 0.1)
        dt = 1.0 / cfg.control.control_hz
        phases = set()
        for k in range(int(0.25 / dt)):
            st = arm.state()
            t = k * dt
            tau = compiled.torques(t, st.q_rad, st.qd_rad_s)
            ref = slow.torques(t, st.q_rad, st.qd_rad_s)
            assert fast.torques(t, st.q_rad, st.qd_rad_s).tobytes() == ref.tobytes(), (t, fast.phase)
            np.testing.assert_allclose(tau, ref, rtol=0.0, atol=1e-10)
            assert compiled.phase == slow.phase
            phases.add(fast.phase)
            arm.command_torques(tau)
            while world.t < t + dt - 1e-12:
                world.step()
        assert phases == {"wait", "swing", "brake", "rest"}
        assert fast._integral == slow._integral and fast.guard_tripped.tolist() == slow.guard_tripped.tolist()
        np.testing.assert_allclose(compiled._integral, slow._integral, rtol=0.0, atol=1e-12)
