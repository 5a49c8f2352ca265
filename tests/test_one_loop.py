"""One loop: `throw --seed N`, `demo --seed N` and evaluate's episode of throw seed N throw the same ball."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ttrobot.agent import Player
from ttrobot.config import load_config
from ttrobot.experiments import evaluate
from ttrobot.experiments.throw import throw


def test_throw_demo_and_evaluate_throw_the_same_ball(small_models: tuple[Path, Path]) -> None:
    cfg_path, models = small_models
    cfg = load_config(cfg_path)
    _, episodes = evaluate.run(cfg, 11, 2, models_dir=models, show_progress=False)
    player = Player(cfg, models)  # what `ttrobot demo --seed N` plays
    try:
        for e in episodes:
            n = int(e["seed"])
            t = throw(cfg, n)
            d = player.play(n)
            # the same seed draws the same launch: equal to the last bit, no tolerance needed
            assert t.p0.tolist() == e["p0_m"] == d.p0_m
            assert t.v0.tolist() == e["v0_m_s"] == d.v0_m_s
        # and another throw seed is another ball (the test could fail)
        assert throw(cfg, int(episodes[0]["seed"])).p0.tolist() != throw(cfg, int(episodes[1]["seed"])).p0.tolist()
    finally:
        player.close()


def test_throw_samples_are_the_episode_camera(cfg) -> None:  # type: ignore[no-untyped-def]
    from ttrobot.episode import EpisodeRunner
    from ttrobot.sim.throw import park_configuration
    from ttrobot.sim.world import World

    with World(cfg, with_arm=True) as w:
        r = EpisodeRunner(cfg, w, 5, q_start_rad=park_configuration(), target_pL_m=None)
        first = r.camera.all_samples[0]
    t = throw(cfg, 5)
    # the first camera sample is at the launch with the episode's own camera noise: the same draw
    assert np.array_equal(np.asarray(t.samples[0].p_m), np.asarray(first.p_m))
    assert t.end_reason in {"left_table_area", "hit_floor", "hit_arm", "hit_pedestal", "at_rest", "below_floor", "timeout"}


def test_fig6_scores_the_agents_episodes_like_evaluate(small_models: tuple[Path, Path]) -> None:
    from ttrobot.experiments import landing

    cfg_path, models = small_models
    cfg = load_config(cfg_path)
    res = landing.run(cfg, 3, 13, models, show_progress=False)
    _, episodes = evaluate.run(cfg, 13, 3, models_dir=models, show_progress=False)
    assert [r["throw_seed"] for r in res.rows] == [e["seed"] for e in episodes]
    for r, e in zip(res.rows, episodes):
        # the same episode of the same agent: the same outcome and landing, to the last bit
        assert r["outcome"] == e["outcome"] and r["on_opponent_half"] == e["returned"] and r["contact"] == e["intercepted"]
        assert [r["target_x_m"], r["target_y_m"]] == e["target_pL_m"]
        err = e["landing_error_m"]
        assert (err is None and np.isnan(r["landing_error_m"])) or r["landing_error_m"] == err
    assert res.summary["on_opponent_half_share"] == sum(e["returned"] for e in episodes) / 3


def test_one_refusal_type(cfg) -> None:  # type: ignore[no-untyped-def]
    from ttrobot.control.hitting import HittingController
    from ttrobot.errors import Refusal
    from ttrobot.estimation.estimator import StrikePointEstimator
    from ttrobot.strike.planner import NoStrikePlan

    est = StrikePointEstimator.prior_only(cfg).estimate([])
    sched = HittingController(cfg, lambda q, qd, qdd: np.zeros(6)).schedule(np.full(6, np.nan), np.zeros(3), 0.5)
    # the estimator's, the hitting controller's and the planner's "no" are one type, with a reason and a detail
    for no in (est, sched, NoStrikePlan("bad_target", "off the table")):
        assert type(no) is Refusal and not no.ok and no.reason and isinstance(no.detail, str)
    assert est.reason == "too_few_samples" and sched.reason == "bad_input"


def test_agent_stages_are_an_enum_that_records_as_its_strings() -> None:
    import json

    from ttrobot.agent import Stage

    assert [s.value for s in Stage] == ["wait", "A", "B", "C", "D", "return", "safe"]
    # records and traces keep the strings they carried before (same-seed JSON unchanged)
    assert json.dumps({Stage.B: [Stage.D, Stage.RETURN]}) == '{"B": ["D", "return"]}'


def test_a_run_without_a_ball_is_the_arm_alone_on_the_one_loop(cfg) -> None:  # type: ignore[no-untyped-def]
    """The planners' executions' mode: no camera sample, no contact, the clock from 0, ended by the caller's rule."""
    import numpy as np
    import pytest

    from ttrobot.episode import EpisodeRunner, HoldPose, play
    from ttrobot.errors import InputError
    from ttrobot.sim.world import World

    q = np.asarray(cfg.agent.ready_q_rad, float)
    with World(cfg) as w:
        runner = EpisodeRunner(cfg, w, 3, q_start_rad=q, target_pL_m=None, ball=False)
        with pytest.raises(InputError, match="stop rule"):
            play(runner, HoldPose(cfg, w), q)  # without a stop rule it would never end
        runner = EpisodeRunner(cfg, w, 3, q_start_rad=q, target_pL_m=None, ball=False)
        assert w.t == 0.0
        play(runner, HoldPose(cfg, w), q, stop=lambda r: r.world.t >= 0.5)
        assert w.step_count == round(0.5 * cfg.sim.physics_hz)
        assert len(runner.camera.delivered(w.t)) == 0 and w.contacts == []
        assert w.ball_truth()[0][2] > 100.0  # parked far above the scene, falling freely
        # held by its motors: 1 mrad is ~50x the hold's measured sag, and far below any motion
        assert float(np.max(np.abs(w.arm.state().q_rad - q))) < 1e-3


def test_contact_ready_failures_say_no_with_the_one_refusal_type(cfg) -> None:  # type: ignore[no-untyped-def]
    from ttrobot.errors import Refusal
    from ttrobot.planning.contact_ready import ContactReadyPlanner

    crp = ContactReadyPlanner(cfg)
    q = np.asarray(cfg.agent.ready_q_rad, float)
    far = crp.plan(q, np.array([0.40, 5.0, 0.2]), 0.5)  # 5 m to the side: out of reach
    late = crp.plan(q, np.array([0.40, 1.1, 0.25]), 0.01)  # 10 ms to get there
    bad = crp.plan(np.full(6, np.nan), np.array([0.40, 0.8, 0.2]), 0.5)
    assert (far.kind, late.kind, bad.kind) == ("unreachable", "too_late", "unreachable")
    for out in (far, late, bad):
        no = out.refusal  # type: ignore[union-attr]
        assert type(no) is Refusal and not no.ok and no.reason == out.kind
    assert far.refusal.detail.startswith("out_of_reach")  # type: ignore[union-attr]
    assert bad.refusal.detail.startswith("bad_input")  # type: ignore[union-attr]
    assert "s available" in late.refusal.detail  # type: ignore[union-attr]


def test_the_agents_collaborators_meet_their_protocols(cfg) -> None:  # type: ignore[no-untyped-def]
    from ttrobot.estimation.estimator import StrikePointEstimator as PaperEstimator
    from ttrobot.estimation.tracking import TrackingEstimator
    from ttrobot.planning.contact_ready import ContactReadyPlanner
    from ttrobot.seams import ContactReady, StrikePlanner, StrikePointEstimator
    from ttrobot.strike.planner import StrikeVelocityPlanner

    assert isinstance(PaperEstimator.prior_only(cfg), StrikePointEstimator)
    assert isinstance(TrackingEstimator(cfg), StrikePointEstimator)
    assert isinstance(ContactReadyPlanner(cfg), ContactReady)
    assert not isinstance(PaperEstimator.prior_only(cfg), ContactReady)  # the check can fail
    assert hasattr(StrikeVelocityPlanner, "try_plan") and "try_plan" in StrikePlanner.__dict__
    from ttrobot.seams import OrientationAimer
    from ttrobot.strike.aim import AimPlanner

    for name in ("aims", "try_aim", "try_plan", "aims_orientation"):  # what the agent calls on an aiming planner
        assert name in OrientationAimer.__dict__ or name in OrientationAimer.__annotations__
        assert hasattr(AimPlanner, name)
    assert not hasattr(StrikeVelocityPlanner, "aims")  # the paper's forest does not aim: the agent's aimer is None


class _Counting:
    """An :class:`ttrobot.episode.EpisodeAgent` holding a pose, which records the step and time of each call."""

    def __init__(self, hold, world) -> None:  # type: ignore[no-untyped-def]
        self.hold, self.world = hold, world
        self.ticks: list[tuple[int, float]] = []

    def begin(self, q_rad, target) -> None:  # type: ignore[no-untyped-def]
        self.hold.begin(q_rad, target)

    def control(self, t_s, samples, joints):  # type: ignore[no-untyped-def]
        self.ticks.append((self.world.step_count, t_s))
        return self.hold.control(t_s, samples, joints)

    def record(self) -> dict:
        return {}


def test_the_controller_ticks_at_control_hz_and_the_drives_hold_its_command(cfg) -> None:  # type: ignore[no-untyped-def]
    """play() asks the agent every physics_hz / control_hz steps, from t = 0; between ticks the command stands."""
    import dataclasses

    import numpy as np

    from ttrobot.config import replace
    from ttrobot.episode import EpisodeRunner, HoldPose, control_steps, play
    from ttrobot.sim.world import World

    q = np.asarray(cfg.agent.ready_q_rad, float)
    for hz, every in ((cfg.sim.physics_hz, 1), (cfg.sim.physics_hz / 4, 4)):
        c = replace(cfg, control=dataclasses.replace(cfg.control, control_hz=hz))
        assert control_steps(c) == every
        with World(c) as w:
            agent = _Counting(HoldPose(c, w), w)
            torques: list[np.ndarray] = []
            runner = EpisodeRunner(c, w, 3, q_start_rad=q, target_pL_m=None, ball=False)
            assert w.arm is not None
            play(runner, agent, q, on_step=lambda r, out=torques: out.append(r.arm.applied_torque),
                 stop=lambda r: r.world.step_count >= 40)
            assert [n for n, _ in agent.ticks] == list(range(0, 40, every))
            assert all(t == n * w.dt for n, t in agent.ticks)
            # J1 holds the base yaw against nothing but the others' coupling: well below its top speed, its drive
            # delivers the command, the same torque over every step of a tick
            for k in range(0, 40, every):
                assert all(abs(torques[i][0] - torques[k][0]) == 0.0 for i in range(k, k + every))
            assert float(np.max(np.abs(w.arm.state().q_rad - q))) < 1e-3  # and still holds the pose at 240 Hz
