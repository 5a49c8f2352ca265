"""Forehand and backhand: the backhand reaches the window's left, is the forehand's mirror image, and strikes as one."""

from __future__ import annotations

import numpy as np

from ttrobot.config import Config
from ttrobot.planning.contact_ready import ContactReadyPlanner, PlanResult
from ttrobot.planning.hands import OMEGA_MIRROR, Hand, hand_order, mirror_point
from ttrobot.planning.kinematics import IKSolution


def test_the_two_hands_reach_the_whole_window(cfg: Config) -> None:
    crp = ContactReadyPlanner(cfg)
    sw, q_ref = cfg.strike_window, np.asarray(cfg.agent.ready_q_rad)
    used = set()
    for y in np.linspace(sw.y_min_m, sw.y_max_m, 7):
        for z in (sw.z_min_m, 0.5 * (sw.z_min_m + sw.z_max_m), sw.z_max_m):
            sol, hand = crp.ik_hand(np.array([sw.plane_x_m, y, z]), q_ref)
            assert isinstance(sol, IKSolution), (y, z)
            used.add(hand)
            if y > 0.6:  # right of the forehand's edge (which leans right at the window's top) the preferred hand reaches
                assert hand == hand_order(cfg, np.array([0.0, y, z]))[0]
    assert used == {Hand.FOREHAND, Hand.BACKHAND}
    # the forehand alone does not reach the window's left edge; the backhand does, where today's pose stops (y < 0.55)
    p = np.array([sw.plane_x_m, sw.y_min_m, 0.25])
    assert not isinstance(crp.ik(p, q_ref, hand=Hand.FOREHAND), IKSolution)
    assert isinstance(crp.ik(p, q_ref, hand=Hand.BACKHAND), IKSolution)


def test_backhand_is_the_forehands_mirror_image(cfg: Config) -> None:
    crp = ContactReadyPlanner(cfg)
    q_ref = np.asarray(cfg.agent.ready_q_rad)
    flip = np.array([-1.0, 1.0, 1.0, -1.0, 1.0, -1.0])  # turns about z and x change sign in the mirror
    for p in ([0.4, 0.9, 0.2], [0.4, 1.1, 0.4], [0.4, 0.7, 0.3]):
        fore = crp.ik(np.array(p), q_ref, hand=Hand.FOREHAND)
        back = crp.ik(mirror_point(cfg, np.array(p)), q_ref * flip, hand=Hand.BACKHAND)
        assert isinstance(fore, IKSolution) and isinstance(back, IKSolution)
        assert np.allclose(back.q_rad, fore.q_rad * flip, atol=1e-9)  # analytic IK: exact to rounding
    # and the swing: J4 at -w moves the backhand's blade as +w moves the forehand's, mirrored
    fore = crp.ik(np.array([0.4, 0.9, 0.2]), q_ref, hand=Hand.FOREHAND)
    back = crp.ik(mirror_point(cfg, np.array([0.4, 0.9, 0.2])), q_ref * flip, hand=Hand.BACKHAND)
    assert isinstance(fore, IKSolution) and isinstance(back, IKSolution)
    jf, jb = crp.kin.jacobian(fore.q_rad)[:3, 3:], crp.kin.jacobian(back.q_rad)[:3, 3:]
    assert np.allclose(jb * OMEGA_MIRROR, np.diag([1.0, -1.0, 1.0]) @ jf, atol=1e-9)


def test_plan_says_which_hand(cfg: Config) -> None:
    crp = ContactReadyPlanner(cfg)
    q = np.asarray(cfg.agent.ready_q_rad)
    left = crp.plan(q, np.array([0.4, 0.33, 0.3]), 1.0)
    right = crp.plan(q, np.array([0.4, 1.0, 0.3]), 1.0)
    assert isinstance(left, PlanResult) and left.hand is Hand.BACKHAND
    assert isinstance(right, PlanResult) and right.hand is Hand.FOREHAND
