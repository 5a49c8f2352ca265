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


def test_whole_table_takes_the_backhand_where_the_forehand_is_near_its_reach(cfg: Config) -> None:
    """Under the whole-table launcher a striking point between ``backhand_below_y_m`` and
    ``whole_table_backhand_below_y_m`` gets the backhand first (a forehand's aimed face there is often out of reach);
    the narrow launcher keeps the paper's choice; the backhand's pre-strike pose reaches across that band."""
    import dataclasses  # noqa: PLC0415

    from ttrobot.config import with_launcher  # noqa: PLC0415

    whole, narrow = with_launcher(cfg, "whole_table"), with_launcher(cfg, "ranges")
    lo, hi = cfg.planning.backhand_below_y_m, cfg.planning.whole_table_backhand_below_y_m
    assert lo < hi
    y_mid = 0.5 * (lo + hi)
    assert hand_order(whole, np.array([0.4, y_mid, 0.3])) == (Hand.BACKHAND, Hand.FOREHAND)
    assert hand_order(narrow, np.array([0.4, y_mid, 0.3])) == (Hand.FOREHAND, Hand.BACKHAND)
    for c in (whole, narrow):
        assert hand_order(c, np.array([0.4, hi + 0.01, 0.3]))[0] is Hand.FOREHAND
        assert hand_order(c, np.array([0.4, lo - 0.01, 0.3]))[0] is Hand.BACKHAND
    # the key set to backhand_below_y_m: the narrow launcher's choice under the whole table too
    same = dataclasses.replace(whole, planning=dataclasses.replace(whole.planning, whole_table_backhand_below_y_m=lo))
    assert hand_order(same, np.array([0.4, y_mid, 0.3]))[0] is Hand.FOREHAND
    crp = ContactReadyPlanner(whole)
    sw, q_ref = whole.strike_window, np.asarray(whole.agent.ready_q_rad)
    for y in np.linspace(lo, hi, 4):
        for z in (sw.z_min_m, 0.5 * (sw.z_min_m + sw.z_max_m), sw.z_max_m):
            assert isinstance(crp.ik(np.array([sw.plane_x_m, y, z]), q_ref, hand=Hand.BACKHAND), IKSolution), (y, z)


def test_the_strike_data_keep_the_narrow_split_of_the_hands(cfg: Config) -> None:
    """The strike data's random striker takes its hand by ``backhand_below_y_m`` under both launchers (the forehand's
    strikes near its reach keep the one landing model's aim there), while stage A's play under the whole table takes
    the backhand in the band up to ``whole_table_backhand_below_y_m``."""
    from ttrobot.config import with_launcher  # noqa: PLC0415
    from ttrobot.strike.striker import contact_ready_q  # noqa: PLC0415

    whole = with_launcher(cfg, "whole_table")
    lo, hi = cfg.planning.backhand_below_y_m, cfg.planning.whole_table_backhand_below_y_m
    crp = ContactReadyPlanner(whole)
    sw, q_ref = whole.strike_window, np.asarray(whole.agent.ready_q_rad)
    p = np.array([sw.plane_x_m, 0.5 * (lo + hi), 0.5 * (sw.z_min_m + sw.z_max_m)])
    assert crp.ik_hand(p, q_ref)[1] is Hand.BACKHAND  # the play's
    q, hand = contact_ready_q(whole, crp, p)
    assert hand is Hand.FOREHAND and q is not None  # the data's
    assert contact_ready_q(whole, crp, np.array([p[0], lo - 0.02, p[2]]))[1] is Hand.BACKHAND
