"""The hitting controller on the simulated arm: the commanded wrist speed at contact, within every limit."""

from __future__ import annotations

import numpy as np
import pytest

from ttrobot.config import Config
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
