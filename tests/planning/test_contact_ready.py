"""The contact-ready module's public call: typed outcomes, recorded step times, the pose it reaches."""

from __future__ import annotations

import numpy as np
import pytest

from tests.planning.reach import REACHED_Y_MIN_M
from ttrobot.config import Config
from ttrobot.planning.contact_ready import ContactReadyPlanner, PlanFailed, PlanResult, TooLate, Unreachable
from ttrobot.planning.kinematics import rotation_angle


@pytest.fixture(scope="module")
def crp(cfg: Config) -> ContactReadyPlanner:
    return ContactReadyPlanner(cfg)


def _ready(cfg: Config) -> np.ndarray:
    return np.array(cfg.agent.ready_q_rad)


def test_window_targets_plan_to_the_pre_strike_pose(cfg: Config, crp: ContactReadyPlanner) -> None:
    sw = cfg.strike_window
    rng = np.random.default_rng(31)
    for _ in range(30):
        # the part of the window the default pre-strike pose reaches
        p = np.array([sw.plane_x_m, rng.uniform(REACHED_Y_MIN_M, sw.y_max_m), rng.uniform(sw.z_min_m, sw.z_max_m)])
        out = crp.plan(_ready(cfg), p, t_budget_s=0.6)
        assert isinstance(out, PlanResult), out
        p_end, R_end = crp.kin.fk(out.trajectory.sample(out.duration_s)[0])
        # the trajectory ends exactly on the IK goal: within the IK tolerances of the config
        assert np.linalg.norm(p_end - p) <= cfg.planning.ik_tolerance_m
        assert rotation_angle(R_end, crp.R_pre) <= cfg.planning.ik_tolerance_rad
        assert crp.collision.path_valid(out.path_rad)
        assert out.duration_s <= out.budget_s
        assert out.times.ik_s > 0 and out.times.plan_s > 0 and out.times.timing_s > 0
        assert out.times.total_s == pytest.approx(out.times.ik_s + out.times.plan_s + out.times.timing_s)


def test_a_per_ball_rotation_is_planned_to(cfg: Config, crp: ContactReadyPlanner) -> None:
    """plan(..., rotation=R) reaches R (an aim offset of the base pose), collision-free, and not the base pose."""
    from ttrobot.planning.kinematics import offset_rotation

    p = np.array([cfg.strike_window.plane_x_m, 0.8, 0.25])
    for yaw, tilt in ((0.4, 0.0), (-0.4, 0.2), (0.2, -0.3)):
        R = offset_rotation(crp.R_pre, yaw, tilt)
        out = crp.plan(_ready(cfg), p, t_budget_s=0.6, rotation=R)
        assert isinstance(out, PlanResult), out
        p_end, R_end = crp.kin.fk(out.trajectory.sample(out.duration_s)[0])
        assert np.linalg.norm(p_end - p) <= cfg.planning.ik_tolerance_m
        assert rotation_angle(R_end, R) <= cfg.planning.ik_tolerance_rad
        # the offset is really there: the pose is as far from the base as the offset says (to the IK tolerance)
        assert rotation_angle(R_end, crp.R_pre) > 0.9 * max(abs(yaw), abs(tilt))
        assert crp.collision.path_valid(out.path_rad)


def test_offset_rotation_turns_about_the_world_vertical_and_the_handle(cfg: Config, crp: ContactReadyPlanner) -> None:
    from ttrobot.planning.kinematics import offset_rotation

    R0 = crp.R_pre
    Ry = offset_rotation(R0, 0.3, 0.0)
    # yaw: every axis turned about z by 0.3 rad (their heights unchanged); the face looks further toward +y
    assert np.allclose(Ry[2], R0[2], atol=1e-12)
    assert Ry[1, 2] > R0[1, 2]
    Rt = offset_rotation(R0, 0.0, 0.3)
    # tilt: the handle (first column) stays, the normal turns by 0.3 rad
    assert np.allclose(Rt[:, 0], R0[:, 0], atol=1e-12)
    assert float(np.arccos(np.clip(Rt[:, 2] @ R0[:, 2], -1, 1))) == pytest.approx(0.3, abs=1e-9)
    assert np.allclose(offset_rotation(R0, 0.0, 0.0), R0, atol=1e-15)


def test_a_target_outside_reach_is_unreachable(cfg: Config, crp: ContactReadyPlanner) -> None:
    out = crp.plan(_ready(cfg), np.array([1.6, 0.765, 0.3]), t_budget_s=0.6)
    assert isinstance(out, Unreachable) and out.reason == "out_of_reach"
    assert "stretch" in out.detail


def test_a_target_inside_the_table_is_unreachable_by_collision(cfg: Config, crp: ContactReadyPlanner) -> None:
    # every IK branch for a blade centre 2 cm above the table puts the disc into it
    out = crp.plan(_ready(cfg), np.array([0.4, 0.765, 0.02]), t_budget_s=0.6)
    assert isinstance(out, Unreachable) and out.reason == "collision"


@pytest.mark.parametrize(
    "q, p, budget",
    [
        pytest.param(np.full(6, np.nan), np.array([0.4, 0.7, 0.3]), 0.5, id="nan-joints"),
        pytest.param(np.zeros(6), np.array([np.inf, 0.7, 0.3]), 0.5, id="inf-target"),
        pytest.param(np.zeros(5), np.array([0.4, 0.7, 0.3]), 0.5, id="short-joints"),
        pytest.param(np.zeros(6), np.array([0.4, 0.7, 0.3]), float("nan"), id="nan-budget"),
    ],
)
def test_bad_input_is_a_typed_answer_not_an_exception(crp: ContactReadyPlanner, q: np.ndarray, p: np.ndarray, budget: float) -> None:
    out = crp.plan(q, p, budget)
    assert isinstance(out, Unreachable) and out.reason == "bad_input"


def test_too_little_time_is_said_before_moving(cfg: Config, crp: ContactReadyPlanner) -> None:
    p = np.array([0.4, cfg.strike_window.y_max_m, cfg.strike_window.z_min_m])  # a far corner
    out = crp.plan(_ready(cfg), p, t_budget_s=0.1)
    assert isinstance(out, TooLate)
    assert out.duration_s > out.budget_s == pytest.approx(0.1 - cfg.planning.arrival_margin_s)


def test_a_start_in_collision_is_a_plan_failure(cfg: Config, crp: ContactReadyPlanner) -> None:
    q_in_table = _ready(cfg) + np.array([0.0, 0.9, 0.0, 0.0, 0.0, 0.0])
    out = crp.plan(q_in_table, np.array([0.4, 0.7, 0.3]), t_budget_s=0.6)
    assert isinstance(out, PlanFailed) and out.reason == "invalid_start"


def test_the_same_call_gives_the_same_plan(cfg: Config, crp: ContactReadyPlanner) -> None:
    p = np.array([0.4, 0.45, 0.2])
    a = crp.plan(_ready(cfg), p, 0.6, rng=np.random.default_rng(5))
    b = crp.plan(_ready(cfg), p, 0.6, rng=np.random.default_rng(5))
    c = crp.plan(_ready(cfg), p, 0.6)
    d = crp.plan(_ready(cfg), p, 0.6)
    assert isinstance(a, PlanResult) and isinstance(b, PlanResult) and isinstance(c, PlanResult) and isinstance(d, PlanResult)
    np.testing.assert_array_equal(a.path_rad, b.path_rad)
    np.testing.assert_array_equal(c.path_rad, d.path_rad)


def test_back_to_the_ready_pose(cfg: Config, crp: ContactReadyPlanner) -> None:
    out = crp.plan(_ready(cfg), np.array([0.4, 1.1, 0.2]), t_budget_s=0.6)
    assert isinstance(out, PlanResult)
    # J1 wound up a turn since: the way back keeps the turn instead of unwinding it
    q_far = out.q_goal_rad + np.array([2 * np.pi, 0, 0, 0, 0, 0])
    back = crp.plan_to_configuration(q_far, _ready(cfg))
    assert isinstance(back, PlanResult) and back.ik is None
    np.testing.assert_allclose(back.q_goal_rad, _ready(cfg) + np.array([2 * np.pi, 0, 0, 0, 0, 0]), atol=1e-12)
    assert crp.collision.path_valid(back.path_rad)
    bad = crp.plan_to_configuration(_ready(cfg), _ready(cfg) + np.array([0.0, 0.9, 0.0, 0.0, 0.0, 0.0]))
    assert isinstance(bad, Unreachable) and bad.reason == "collision"
