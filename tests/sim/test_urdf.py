"""The arm's URDF carries the config's motor table, and the shipped asset is the default rendering."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pybullet as pb

from ttrobot.config import Config
from ttrobot.sim.urdf import JOINT_NAMES, build_arm_urdf
from ttrobot.sim.world import World

ASSET = Path(__file__).parents[2] / "src" / "ttrobot" / "assets" / "arm.urdf"


def test_shipped_urdf_is_the_rendering_of_the_default_config(cfg: Config) -> None:
    assert ASSET.read_text() == build_arm_urdf(cfg.arm), "regenerate assets/arm.urdf with build_arm_urdf"


def test_urdf_joint_limits_equal_the_motor_table(cfg: Config) -> None:
    root = ET.fromstring(ASSET.read_text())
    joints = {j.get("name"): j for j in root.findall("joint") if j.get("type") != "fixed"}
    assert list(joints) == list(JOINT_NAMES)
    for mot in cfg.arm.motors:
        j = joints[mot.name]
        lim = j.find("limit")
        assert lim is not None
        assert float(lim.get("effort")) == mot.max_torque_n_m
        assert float(lim.get("velocity")) == mot.max_velocity_rad_s
        if mot.continuous:
            assert j.get("type") == "continuous"
        else:
            assert j.get("type") == "revolute"
            assert float(lim.get("lower")) == mot.lower_rad
            assert float(lim.get("upper")) == mot.upper_rad


def test_pybullet_reads_the_same_limits(cfg: Config) -> None:
    with World(cfg, with_arm=True) as w:
        assert w.arm is not None
        for jid, mot in zip(w.arm.joint_ids, cfg.arm.motors):
            info = pb.getJointInfo(w.arm.body, jid, physicsClientId=w.client)
            assert info[1].decode() == mot.name
            assert info[10] == mot.max_torque_n_m and info[11] == mot.max_velocity_rad_s
            if not mot.continuous:
                assert (info[8], info[9]) == (mot.lower_rad, mot.upper_rad)


def test_torque_commands_are_clipped_and_unsafe_commands_become_zero(cfg: Config) -> None:
    with World(cfg, with_arm=True) as w:
        arm = w.arm
        assert arm is not None
        arm.command_torques(np.full(6, 100.0))
        w.step()
        # J1-J5 at their peaks; J6's tiny inertia would pass its top speed in this one step at its peak
        np.testing.assert_array_equal(arm.applied_torque[:5], arm.max_torque[:5])
        assert 0.0 < arm.applied_torque[5] < arm.max_torque[5]
        arm.command_torques(np.array([np.nan, 0, 0, 0, 0, 0]))
        w.step()
        np.testing.assert_array_equal(arm.applied_torque, np.zeros(6))


def test_each_joint_keeps_its_own_top_speed_under_peak_torque(cfg: Config) -> None:
    """Bullet's velocity cap is one per body: the handle must keep J5/J6 at 8.05 rad/s and let J1-J4 reach 31."""
    import numpy as np

    with World(cfg, with_arm=True) as w:
        arm = w.arm
        assert arm is not None
        for j, steps in ((3, 400), (5, 200)):
            w.launch_ball(np.array([2.6, 0.7, 0.3]), np.zeros(3))
            # the handle hanging straight down from a level forearm: J4 whirls the paddle round without
            # it meeting anything (open-loop holding torques let the rest of the arm drift meanwhile)
            arm.reset(np.array([0.0, 0.554, 1.677, 0.0, -0.66, 0.0]))
            peak = 0.0
            for _ in range(steps):
                st = arm.state()
                tau = arm.inverse_dynamics(st.q_rad, st.qd_rad_s, np.zeros(6))
                tau[j] = arm.max_torque[j]
                arm.command_torques(tau)
                w.step()
                peak = max(peak, abs(arm.state().qd_rad_s[j]))
            # within the handle's 2% tolerance of the joint's own limit, and not held at 8.05 for J4
            assert peak <= arm.max_velocity[j] * 1.02
            assert peak >= arm.max_velocity[j] * 0.95


def test_a_drive_the_coupling_overpowers_is_clamped_at_its_top_speed(cfg: Config) -> None:
    """A joint carried past its top speed while its drive gives no torque (or too little to brake it) is held at
    v_max by the driver's full peak torque: without the clamp an idle joint coasts on past the limit."""
    with World(cfg, with_arm=True) as w:
        arm = w.arm
        assert arm is not None
        w.launch_ball(np.array([2.6, 0.7, 0.3]), np.zeros(3))
        qd = np.zeros(6)
        qd[4] = 1.10 * arm.max_velocity[4]  # set up past the limit (a reset, before any command)
        arm.reset(np.array([0.0, 0.554, 1.677, 0.0, -0.66, 0.0]), qd)
        arm.command_torques(np.zeros(6))
        for _ in range(3):
            w.step()
        assert arm.clamps >= 1
        assert abs(arm.state().qd_rad_s[4]) <= arm.max_velocity[4] * 1.002
