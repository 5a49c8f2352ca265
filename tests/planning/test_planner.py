"""OMPL joint-space planning: valid paths, determinism for a seed, typed failures, the planners the bindings expose."""

from __future__ import annotations

import numpy as np
import pytest

from ttrobot.config import Config
from ttrobot.errors import ConfigError
from ttrobot.planning import ompl_extra
from ttrobot.planning.collision import ArmCollisionModel
from ttrobot.planning.planner import JointPlanner, available_planners, unavailable_paper_planners


@pytest.fixture(scope="module")
def model(cfg: Config) -> ArmCollisionModel:
    return ArmCollisionModel(cfg, cfg.planning.collision_margin_m, cfg.planning.collision_step_m)


def _planner(model: ArmCollisionModel, name: str = "RRTConnect") -> JointPlanner:
    return JointPlanner(model, model.kin.lower_rad, model.kin.upper_rad, name)


# From near the ready pose to the paddle hanging beside the pedestal below the table's level
# (blade centre at x = -0.07, z = -0.13): the straight joint motion sweeps the paddle through the
# table's end, so the planner has to go round.
_Q_START = np.array([0.0, 0.554, 1.677, 0.0, -0.661, 0.0])
_Q_GOAL = np.array([1.5, 1.55, 1.4, 0.0, -0.98, 0.0])


def test_a_planned_path_avoids_what_the_straight_line_hits(model: ArmCollisionModel) -> None:
    assert model.valid(_Q_START)[0] and model.valid(_Q_GOAL)[0]
    assert not model.motion_valid(_Q_START, _Q_GOAL)
    out = _planner(model).plan(_Q_START, _Q_GOAL, 2.0, seed=3)
    assert out.ok, out.status
    np.testing.assert_array_equal(out.path_rad[0], _Q_START)
    np.testing.assert_array_equal(out.path_rad[-1], _Q_GOAL)
    assert len(out.path_rad) >= 3  # it had to turn somewhere
    assert model.path_valid(out.path_rad)


def test_planning_is_deterministic_for_a_seed(model: ArmCollisionModel) -> None:
    a = _planner(model).plan(_Q_START, _Q_GOAL, 2.0, seed=7)
    b = _planner(model).plan(_Q_START, _Q_GOAL, 2.0, seed=7)
    # a run in between with another seed must not disturb the next one with seed 7
    _planner(model).plan(_Q_START, _Q_GOAL, 2.0, seed=8)
    c = _planner(model).plan(_Q_START, _Q_GOAL, 2.0, seed=7)
    assert a.ok and b.ok and c.ok
    np.testing.assert_array_equal(a.path_rad, b.path_rad)
    np.testing.assert_array_equal(a.path_rad, c.path_rad)
    assert a.raw_waypoints == b.raw_waypoints == c.raw_waypoints


def test_an_impossible_problem_is_a_typed_timeout(model: ArmCollisionModel) -> None:
    # the elbow would have to fold through itself (q3 = pi) to get there
    q_a = np.array([0.0, 0.3, 1.9, 0.0, 0.0, 0.0])
    q_b = q_a.copy()
    q_b[2] = 2 * np.pi - 1.9
    out = _planner(model).plan(q_a, q_b, 0.05, seed=1)
    assert out.status == "timeout" and not out.ok
    assert out.path_rad.shape == (0, 6)


@pytest.mark.parametrize("name", ["RRTConnect", *(() if ompl_extra.unavailable_reason() else ("TRRT",))])
def test_a_solve_ends_on_its_work_cap_alike_on_any_machine(model: ArmCollisionModel, name: str) -> None:
    """``max_states``: a solve ends once it has checked that many configurations, a count, not a clock: the impossible
    problem above ends on the cap (long before its generous time limit for the bindings' planner), with the same count
    every time; the shim's planner, which cannot be stopped, finds nothing past the cap and runs out its time limit."""
    q_a = np.array([0.0, 0.3, 1.9, 0.0, 0.0, 0.0])
    q_b = q_a.copy()
    q_b[2] = 2 * np.pi - 1.9
    limit = 30.0 if name == "RRTConnect" else 0.1
    jp = JointPlanner(model, model.kin.lower_rad, model.kin.upper_rad, name, range_rad=1.0, max_states=2000, quiet=True)
    a, b = jp.plan(q_a, q_b, limit, seed=1), jp.plan(q_a, q_b, limit, seed=1)
    assert a.status == b.status == "timeout" and "the cap" in a.ompl_status
    # it ended on the count (its 30 s would check millions), the same count each time
    assert 2000 <= a.states_checked == b.states_checked < 2100
    with pytest.raises(ConfigError, match="max_states"):
        JointPlanner(model, model.kin.lower_rad, model.kin.upper_rad, max_states=-1)


def test_invalid_start_and_goal_are_reported(model: ArmCollisionModel) -> None:
    in_table = _Q_START + np.array([0.0, 0.9, 0.0, 0.0, 0.0, 0.0])
    assert _planner(model).plan(in_table, _Q_GOAL, 0.05, seed=1).status == "invalid_start"
    assert _planner(model).plan(_Q_START, in_table, 0.05, seed=1).status == "invalid_goal"


def test_the_bindings_expose_the_papers_main_planners() -> None:
    names = available_planners()
    for n in ("RRT", "RRTConnect", "PRM", "RRTstar"):
        assert n in names
    missing = unavailable_paper_planners()
    # whatever the paper names is either available or listed with a reason
    for n in ("TRRT", "BiTRRT", "PDST", "EST"):
        assert (n in names) != (n in missing)
        if n in missing:
            assert "bindings" in missing[n]


@pytest.mark.parametrize("name", ["RRT", "PRM", "RRTstar", "KPIECE1", "BITstar"])
def test_other_planners_find_valid_paths(model: ArmCollisionModel, name: str) -> None:
    if name not in available_planners():
        pytest.skip(f"{name} not exposed by these OMPL bindings")
    # an easy problem (ready pose to a strike-window goal) and a generous limit: this test is about
    # the glue to each planner, not its speed, and must not depend on the machine's load
    q_goal = np.array([-0.631, 1.074, 1.22, 0.0, -0.722, -0.631])
    out = _planner(model, name).plan(_Q_START, q_goal, 5.0, seed=2)
    assert out.ok, out.status
    assert model.path_valid(out.path_rad)
    assert out.first_solution_s is not None and out.first_solution_s <= out.solve_s


def test_an_unknown_planner_is_a_config_error(model: ArmCollisionModel) -> None:
    with pytest.raises(ConfigError, match="RRTConnect"):
        _planner(model, "NoSuchPlanner")


@pytest.mark.skipif(ompl_extra.unavailable_reason() is not None, reason=str(ompl_extra.unavailable_reason()))
@pytest.mark.parametrize("name", ompl_extra.EXTRA_PLANNERS)
def test_the_shims_planners_go_round_and_repeat_for_a_seed(model: ArmCollisionModel, name: str) -> None:
    """OMPL's own TRRT, BiTRRT, PDST and EST through the C shim: a valid path round the table, the same for a seed."""
    a = _planner(model, name).plan(_Q_START, _Q_GOAL, 5.0, seed=11)
    b = _planner(model, name).plan(_Q_START, _Q_GOAL, 5.0, seed=11)
    assert a.ok, (a.status, a.ompl_status)
    assert "solution" in a.ompl_status.lower()  # OMPL's own word for the solve, passed through the shim
    np.testing.assert_array_equal(a.path_rad[0], _Q_START)
    np.testing.assert_array_equal(a.path_rad[-1], _Q_GOAL)
    assert len(a.path_rad) >= 3 and model.path_valid(a.path_rad)
    assert a.states_checked > 0  # the planner really called back into the collision model
    np.testing.assert_array_equal(a.path_rad, b.path_rad)


@pytest.mark.skipif(ompl_extra.unavailable_reason() is not None, reason=str(ompl_extra.unavailable_reason()))
def test_the_shim_refuses_an_unknown_planner() -> None:
    with pytest.raises(ValueError, match="not one of"):
        ompl_extra.solve("RRTsharp", np.zeros(6), np.ones(6), np.zeros(6), np.ones(6), 0.1, 0.0,
                         lambda q: True, lambda a, b: 1.0)


def test_the_straight_motion_first_changes_no_answer(model: ArmCollisionModel) -> None:
    """With try_direct the answer equals the planner's shortcut path: the straight motion when it is free, else the same plan."""
    q_free = _Q_START + np.array([0.3, -0.1, 0.1, 0.2, 0.1, 0.3])
    assert model.motion_valid(_Q_START, q_free)
    plain = _planner(model).plan(_Q_START, q_free, 2.0, seed=5)
    direct = JointPlanner(model, model.kin.lower_rad, model.kin.upper_rad, "RRTConnect", try_direct=True).plan(
        _Q_START, q_free, 2.0, seed=5)
    np.testing.assert_array_equal(plain.path_rad, direct.path_rad)
    assert direct.ompl_status == "direct motion valid" and plain.ompl_status != direct.ompl_status
    round_ = JointPlanner(model, model.kin.lower_rad, model.kin.upper_rad, "RRTConnect", try_direct=True).plan(
        _Q_START, _Q_GOAL, 2.0, seed=5)
    np.testing.assert_array_equal(round_.path_rad, _planner(model).plan(_Q_START, _Q_GOAL, 2.0, seed=5).path_rad)


def test_a_planners_own_settings_reach_it(model: ArmCollisionModel) -> None:
    q_goal = _Q_START + np.array([0.3, -0.1, 0.1, 0.2, 0.1, 0.3])
    assert model.valid(q_goal)[0] and model.motion_valid(_Q_START, q_goal)
    jp = JointPlanner(model, model.kin.lower_rad, model.kin.upper_rad, "FMT", params={"NumSamples": 50})
    out = jp.plan(_Q_START, q_goal, 5.0, seed=1)
    assert out.ok, out.status
    # with OMPL's default 1000 samples FMT checks ~35,000 configurations here; 50 samples check a few thousand
    assert out.states_checked < 10_000, out.states_checked
    with pytest.raises(ConfigError, match="no setting"):
        JointPlanner(model, model.kin.lower_rad, model.kin.upper_rad, "RRTConnect", params={"NumSamples": 50})


def test_a_straight_paths_length_is_numpys_float() -> None:
    """One segment's length (its squares summed in floats) is numpy's norm's float, bit for bit; longer paths too."""
    from ttrobot.planning.planner import path_length

    rng = np.random.default_rng(6)
    for _ in range(500):
        P = rng.normal(0.0, rng.choice([1e-3, 1.0, 30.0]), (int(rng.integers(1, 5)), 6))
        want = float(np.sum(np.linalg.norm(np.diff(P, axis=0), axis=1))) if len(P) > 1 else 0.0
        assert path_length(P) == want


def test_the_start_check_kept_between_plans_answers_for_each_start(model: ArmCollisionModel) -> None:
    """A decision's plans share one start (the encoders' reading), checked once: a new start is checked afresh, so a
    colliding start after a free one (and the free one again, and back) is answered as the check answers it."""
    rng = np.random.default_rng(3)
    Q = rng.uniform(-2.0, 2.0, (400, 6))
    bad = Q[~model.valid(Q)][0]
    jp = JointPlanner(model, model.kin.lower_rad, model.kin.upper_rad, try_direct=True)
    near = _Q_START + 0.05
    for q0, want in ((_Q_START, "exact"), (_Q_START.copy(), "exact"), (bad, "invalid_start"), (bad, "invalid_start"),
                     (_Q_START, "exact")):
        assert jp.plan(q0, near, 1.0, seed=1).status == want
