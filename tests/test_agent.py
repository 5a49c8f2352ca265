"""The agent's state machine: its stage order on a real episode, and every failure outcome with the arm safe."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from ttrobot.agent import _HANDLERS, Agent, Stage, check_models
from ttrobot.config import Config
from ttrobot.episode import run_episode
from ttrobot.errors import ModelError
from ttrobot.estimation.estimator import Estimate, NoStrike
from ttrobot.planning.contact_ready import ContactReadyPlanner, PlanFailed, StepTimes, TooLate, Unreachable
from ttrobot.rng import episode_streams
from ttrobot.sim.launcher import Launcher
from ttrobot.sim.throw import FlightTracker
from ttrobot.sim.world import World
from ttrobot.strike.planner import NoStrikePlan

SEED = 4


@dataclass
class OracleEstimator:
    """Answers with the simulator's true crossing: isolates the state machine from the estimator's error."""

    p_s: np.ndarray
    t_s: float
    v0: np.ndarray

    def estimate(self, samples: list) -> Estimate:
        zero = np.zeros(3)
        return Estimate(self.p_s, self.t_s, self.v0, self.v0, self.p_s, self.t_s, zero, 0.0, samples[1].t_s, False)


class FixedOmega:
    def __init__(self, omega: np.ndarray | NoStrikePlan) -> None:
        self.omega = omega

    def try_plan(self, v0: np.ndarray, p_s: np.ndarray, p_L: np.ndarray, hand: object = None) -> np.ndarray | NoStrikePlan:
        return self.omega


def _truth(cfg: Config, seed: int) -> OracleEstimator:
    p0, v0, w0 = Launcher(cfg).sample(episode_streams(seed)[0])
    with World(cfg, with_arm=False) as w:
        w.launch_ball(p0, v0, w0)
        tr = FlightTracker(cfg, 0.0)
        while tr.crossing is None:
            w.step()
            tr.update(w)
    return OracleEstimator(np.asarray(tr.crossing.p_m), float(tr.crossing.t_s), v0)


@pytest.fixture(scope="module")
def world(cfg: Config):
    with World(cfg, with_arm=True) as w:
        yield w


def _play(cfg: Config, world: World, estimator, planner=None, omega=None):
    agent = Agent(cfg, estimator, planner or ContactReadyPlanner(cfg),
                  FixedOmega(np.array([0.0, -4.0, 0.0]) if omega is None else omega), world.arm.inverse_dynamics)
    res = run_episode(cfg, world, agent, SEED, q_start_rad=np.asarray(cfg.agent.ready_q_rad),
                      target_pL_m=np.array([2.0, 0.76]), after_landing_s=0.6)
    return agent, res


def test_stages_run_in_the_papers_order_and_the_ball_is_met(cfg: Config, world: World) -> None:
    agent, res = _play(cfg, world, _truth(cfg, SEED))
    starts = res.agent["stage_start_s"]
    order = [k for k in ("wait", "A", "B", "C", "D", "return", "ready") if k in starts]
    assert order == ["wait", "A", "B", "C", "D", "return", "ready"], starts
    assert [starts[k] for k in order] == sorted(starts[k] for k in order)
    # A starts at the second camera sample; B a decision budget later (charged to the clock)
    assert starts["A"] == pytest.approx(1 / cfg.camera.rate_hz, abs=1e-9)
    assert starts["B"] == pytest.approx(starts["A"] + cfg.agent.decision_budget_s, abs=1.5 / cfg.sim.physics_hz)
    assert res.intercepted
    assert res.limit_violations == 0 and res.collisions == []
    # stage C's CPU time beside its wall time, and counted in the decision's CPU total
    tm = res.agent["timings_ms"]
    assert 0.0 <= tm["strike_velocity_cpu"] <= tm["decision_total_cpu"]
    # after the return the arm is back at the ready pose (within 2 cm of joint angle: it is still settling)
    assert np.abs(world.arm.state().q_rad - np.asarray(cfg.agent.ready_q_rad)).max() < 0.02


def test_every_stage_has_its_own_handler() -> None:
    assert set(_HANDLERS) == set(Stage)
    assert len({h.__name__ for h in _HANDLERS.values()}) == len(Stage)


class _Planner:
    def __init__(self, outcome) -> None:
        self.outcome = outcome

    def plan(self, q, p_s, t_budget):
        return self.outcome


_T = StepTimes(0.0, 0.0, 0.0)
FAILURES = [
    ("no strike", lambda cfg: NoStrike("outside_window", "p_s z 0.9 m"), None, None, "no_strike:outside_window"),
    ("unreachable", None, Unreachable("out_of_reach", "wrist 1.2 m from the shoulder", _T), None, "unreachable"),
    ("plan failed", None, PlanFailed("timeout", "no path", _T), None, "plan_failed"),
    ("too late", None, "too_late", None, "too_late"),
    ("no strike velocity", None, None, NoStrikePlan("bad_target", "off the table"), "no_strike_velocity:bad_target"),
]


@pytest.mark.parametrize("name,est,plan,omega,outcome", FAILURES, ids=[f[0] for f in FAILURES])
def test_every_failure_is_an_outcome_and_the_arm_stays_safe(cfg: Config, world: World, name, est, plan, omega,
                                                            outcome: str) -> None:
    truth = _truth(cfg, SEED)
    estimator = truth if est is None else type("E", (), {"estimate": lambda self, s: est(cfg)})()
    planner = None
    if plan == "too_late":
        real = ContactReadyPlanner(cfg)
        ok = real.plan(np.asarray(cfg.agent.ready_q_rad), truth.p_s, 1.0)
        planner = _Planner(TooLate(ok.duration_s, 0.01, ok.trajectory, _T))
    elif plan is not None:
        planner = _Planner(plan)
    agent, res = _play(cfg, world, estimator, planner, omega)
    assert res.outcome == outcome
    assert agent.stage_name == "safe"
    assert res.agent["failure"] == outcome
    assert res.limit_violations == 0 and res.collisions == []
    # holding where it failed, give or take what a passing ball's knock moves it (0.05 rad)
    q_end = world.arm.state().q_rad
    assert np.abs(q_end - np.asarray(res.agent["q_at_failure_rad"])).max() < 0.05


def test_bad_samples_never_crash_the_agent(cfg: Config, world: World) -> None:
    from ttrobot.estimation.estimator import StrikePointEstimator

    agent = Agent(cfg, StrikePointEstimator.prior_only(cfg), ContactReadyPlanner(cfg), FixedOmega(np.zeros(3)),
                  world.arm.inverse_dynamics)
    agent.begin(np.asarray(cfg.agent.ready_q_rad), None)
    nan = type("S", (), {"t_s": 0.0, "p_m": np.array([np.nan, 0.0, 0.0])})()
    tau = agent.control(0.004, [nan, nan], world.arm.state())
    assert np.all(np.isfinite(tau))
    assert agent.record()["failure"] == "no_strike:non_finite"


def test_missing_models_name_the_command_that_makes_them(cfg: Config, tmp_path: Path) -> None:
    with pytest.raises(ModelError, match="ttrobot train residual"):
        check_models(cfg, tmp_path)
    (tmp_path / "residual").mkdir()
    (tmp_path / "residual" / "card.json").write_text("{}")
    with pytest.raises(ModelError, match="ttrobot train aim"):  # the robot's strike planner ([strike] planner = aim)
        check_models(cfg, tmp_path)
    with pytest.raises(ModelError, match="ttrobot train aim"):
        check_models(cfg, tmp_path / "nowhere", use_residual=False)  # the ablation needs only the strike model
    forest = dataclasses.replace(cfg, strike=dataclasses.replace(cfg.strike, planner="forest"))
    with pytest.raises(ModelError, match="ttrobot train strike"):
        check_models(forest, tmp_path)


def test_episode_is_deterministic(cfg: Config, world: World) -> None:
    truth = _truth(cfg, SEED)
    a = _play(cfg, world, truth)[1].to_json()
    b = _play(cfg, world, truth)[1].to_json()
    for r in (a, b):
        r["agent"].pop("timings_ms")
        r["agent"].pop("over_budget")
    assert a == b


class TighteningEstimator:
    """A tracking estimator stand-in: the true crossing plus an error that shrinks as samples arrive (3 cm at 6 samples)."""

    tracks = True

    class s:  # noqa: N801 - the TrackingEstimator's settings attribute
        min_samples = 6

    def __init__(self, truth: OracleEstimator) -> None:
        self.truth = truth

    def estimate(self, samples: list) -> Estimate | NoStrike:
        n = len(samples)
        if n < 6:
            return NoStrike("too_few_samples", f"{n}")
        off = np.array([0.0, 0.03, -0.02]) * 6.0 / n  # 36 mm at 6 samples, 3.6 mm at 60
        p = self.truth.p_s + off
        std = np.array([0.0, 0.2, 0.2]) / n
        zero = np.zeros(3)
        return Estimate(p, self.truth.t_s, self.truth.v0, self.truth.v0, p, self.truth.t_s, zero, 0.0, samples[-1].t_s,
                        False, p_s_std_m=std, t_s_std_s=0.001, n_samples=n, method="tracking")


def test_tracking_commits_early_and_corrects_the_moving_target(cfg: Config, world: World) -> None:
    truth = _truth(cfg, SEED)
    agent, res = _play(cfg, world, TighteningEstimator(truth))
    rec = res.agent
    # moved before the error was small (std 0.2 m / n <= decide_std_m = 1 cm needs n >= 20), then corrected
    assert rec["decision_samples"] is not None and rec["corrections"] >= 3, rec
    final = np.asarray(rec["p_s_final_m"])
    assert np.linalg.norm(final - truth.p_s) < 0.006  # the last estimate the arm followed (6 mm: the stand-in's error)
    assert res.intercepted
    assert res.limit_violations == 0 and res.collisions == []
    # the corrections are charged: every one took effect correction_budget_s after it was computed
    assert all(ms >= 0 for ms in rec["correction_ms"])


class _SpinAim:
    """A strike planner that takes the ball at the plane: the held orientation lands ``held_miss`` m off, the search's best on target."""

    aims_orientation = True

    def __init__(self, uses_ball: bool, held_miss: float) -> None:
        self.uses_ball_at_plane, self.held_miss = uses_ball, held_miss
        self.seen: list = []

    def try_aim(self, v0, p_s, p_L, offset=None, hand=None, **ball):  # noqa: ANN001, ANN003, ANN201
        from ttrobot.strike.aim import Aim

        self.seen.append(ball)
        return Aim(offset[0], offset[1], np.zeros(3), np.asarray(p_L, float) + [self.held_miss, 0.0])

    def aims(self, v0, p_s, p_L, k=4, hand=None, **ball):  # noqa: ANN001, ANN003, ANN201
        from ttrobot.strike.aim import Aim

        yield Aim(0.2, -0.1, np.zeros(3), np.asarray(p_L, float))


def test_the_orientation_is_chosen_again_when_the_ball_known_later_asks_for_it(cfg: Config) -> None:
    """Stage B's re-aim: only for a planner that reads the ball at the plane, only when the held orientation misses."""
    est = Estimate(np.array([0.4, 0.75, 0.25]), 0.5, np.array([-5.8, 0.0, 0.2]), np.zeros(3), np.zeros(3), 0.5, np.zeros(3),
                   0.0, 0.1, False, v_s_m_s=np.array([-3.5, 0.0, 1.0]), w_s_rad_s=np.array([0.0, -150.0, 40.0]))
    crp = ContactReadyPlanner(cfg)
    for uses_ball, miss, expect in ((True, 0.30, True), (True, 0.05, False), (False, 0.30, False)):
        sp = _SpinAim(uses_ball, miss)
        agent = Agent(cfg, OracleEstimator(est.p_s_m, 0.5, est.v0_m_s), crp, sp, lambda *a: np.zeros(6))
        agent.begin(np.asarray(cfg.agent.ready_q_rad), np.array([2.0, 0.7]))
        agent._offset = (0.0, 0.0)
        # one correction checks the held orientation, the next searches (never both in one correction's budget)
        assert agent._reaim(est) is None
        assert (agent._reaim_miss is not None) == expect, (uses_ball, miss)
        got = agent._reaim(est)
        assert (got is not None) == expect, (uses_ball, miss)
        if expect:
            assert got[0] == (0.2, -0.1) and got[1].shape == (3, 3)
            # the planner was given the estimate's incoming velocity and spin at the plane
            assert np.array_equal(sp.seen[0]["w_s_rad_s"], est.w_s_rad_s)


def test_a_corrected_trajectory_has_arrived_once_its_tail_is_within_a_milliradian() -> None:
    """Stage B's end for the tracking agent: a quintic shift's last few ms move the arm by microradians."""
    from ttrobot.agent import _settled
    from ttrobot.planning.retarget import Retargeted
    from ttrobot.planning.timing import time_parameterize

    base = time_parameterize(np.array([np.zeros(6), np.full(6, 0.3)]), np.full(6, 9.0), np.full(6, 25.0))
    traj = Retargeted.of(base, 0.1, 0.27, np.full(6, 0.1))
    end = traj.duration_s
    assert _settled(traj, end - 0.015) and _settled(traj, end + 1.0)
    assert not _settled(traj, end - 0.1)


class _NeverInTime:
    """A contact-ready planner that answers every plan alike (``kind``: never reachable, too late, or the planner ran
    out), counting its calls."""

    hand_by_time = True

    def __init__(self, cfg: Config, kind: str = "unreachable") -> None:
        from ttrobot.planning.hands import Hand
        from ttrobot.planning.timing import time_parameterize

        self.rotations = {h: np.eye(3) for h in Hand}
        self.kind, self.calls = kind, 0
        self.a_correct = np.ones(6)
        self.traj = time_parameterize(np.array([np.zeros(6), np.full(6, 0.5)]), np.full(6, 3.0), np.full(6, 10.0))

    def plan(self, q, p, t_budget_s, hand=None, rotation=None):  # noqa: ANN001, ANN201
        self.calls += 1
        if self.kind == "too_late":
            return TooLate(5.0, float(t_budget_s), self.traj, _T, hand)
        if self.kind == "plan_failed":
            return PlanFailed("timeout", "test", _T)
        return Unreachable("out_of_reach", "test", _T)


class _ManyAims:
    aims_orientation = True
    uses_ball_at_plane = False

    def aims(self, v0, p_s, p_L, k=4, hand=None, **kw):  # noqa: ANN001, ANN003, ANN201
        from ttrobot.strike.aim import Aim

        return (Aim(0.1 * i, 0.0, np.zeros(3), np.asarray(p_L, float)) for i in range(k))


_EST = Estimate(np.array([0.4, 0.75, 0.25]), 1.0, np.array([-5.8, 0.0, 0.2]), np.zeros(3), np.zeros(3), 1.0,
                np.zeros(3), 0.0, 0.1, False)


@pytest.mark.parametrize("tries,plans,expect_plans,cut", [(2, 32, 3, None), (8, 4, 4, "plans"), (8, 32, 5, "work")])
def test_stage_a_stops_trying_at_its_count_cap_or_its_work_guard(cfg: Config, tries: int, plans: int,
                                                                 expect_plans: int, cut: str | None) -> None:
    """Stage A's anytime decision: at most ``decision_aim_tries`` faces per hand and ``decision_max_plans`` plans, and
    no further candidate once ``decision_deadline_share`` of the budget is spent by the counted work (here 1.5 ms a
    plan, nothing else: the guard at 7 ms stops after the fifth plan); the refusal stays typed."""
    ag = dataclasses.replace(cfg.agent, decision_aim_tries=tries, decision_max_plans=plans, decision_deadline_share=0.7,
                             decision_budget_s=0.010, decision_base_cost_s=0.0, decision_aim_cost_s=0.0,
                             decision_plan_cost_s=0.0015)
    c = dataclasses.replace(cfg, agent=ag)
    cr = _NeverInTime(c)
    agent = Agent(c, OracleEstimator(_EST.p_s_m, 1.0, _EST.v0_m_s), cr, _ManyAims(), lambda *a: np.zeros(6))
    agent.begin(np.asarray(c.agent.ready_q_rad), np.array([2.0, 0.7]))
    agent._a_work_s = 0.0
    out = agent._plan_with_aim(np.asarray(c.agent.ready_q_rad), _EST, 1.0)
    # within the caps: the first hand's two faces and its base pose (unreachable too: no other hand is tried)
    assert out.kind == "unreachable" and out.refusal.reason == "unreachable"
    assert cr.calls == agent._a_plans == expect_plans and agent._a_cut == cut, (agent._a_cut, agent.record())


def _untimed(rec: dict) -> dict:
    """A record less what was measured (wall and CPU times, the over-budget flag)."""
    return {k: v for k, v in rec.items() if k not in ("timings_ms", "over_budget")}


@pytest.mark.parametrize("kind", ["unreachable", "too_late", "plan_failed"])
def test_stage_a_decides_alike_however_slow_the_machine(cfg: Config, monkeypatch: pytest.MonkeyPatch, kind: str) -> None:
    """Issue 10's "same seed, same results": stage A's decision (its candidates, its cut, the replan's time on the
    simulated clock) reads no clock. Played twice, the second time on a machine 1000x slower (every reading of
    ``time.thread_time`` and ``time.perf_counter`` a second after the last), it tries the same plans and ends alike."""
    import time

    c = dataclasses.replace(cfg, launcher=dataclasses.replace(cfg.launcher, mode="whole_table"))

    def decide() -> tuple[int, str | None, float, dict]:
        cr = _NeverInTime(c, kind)
        est = OracleEstimator(_EST.p_s_m, 1.0, _EST.v0_m_s)
        est.tracks = True  # type: ignore[attr-defined]  # the tracking agent: a failed plan is tried again later
        agent = Agent(c, est, cr, _ManyAims(), lambda *a: np.zeros(6))
        q = np.asarray(c.agent.ready_q_rad)
        agent.begin(q, np.array([2.0, 0.7]))
        agent._decide(0.05, [], q, est=_EST)
        return cr.calls, agent._a_cut, agent._t_next_decision, _untimed(agent.record())

    import ttrobot.strike.aim  # noqa: F401  (its first import, outside the decisions)

    quick = decide()
    clock = iter(range(10**6, 10**9))
    monkeypatch.setattr(time, "thread_time", lambda: float(next(clock)))
    monkeypatch.setattr(time, "perf_counter", lambda: float(next(clock)))
    slow = decide()
    monkeypatch.undo()
    assert quick[0] >= (1 if kind == "plan_failed" else 2)  # the decision tried fallbacks (each behind the guard)
    assert slow == quick
    if kind == "plan_failed":  # the failed attempt was charged its counted work, never less than the budget
        assert quick[2] >= 0.05 + c.agent.decision_budget_s


def test_the_decisions_record_times_every_plan_and_every_face_drawn(cfg: Config, monkeypatch: pytest.MonkeyPatch) -> None:
    """The record's stage A times cover all its work: ``ik`` / ``ompl`` / ``timing`` sum every plan's steps (a late
    fallback's decision makes several), and ``aim_search`` counts the faces drawn as well as the search (each face's
    refinement runs as it is drawn, inside the plan loop). On a clock that reads a second later at every reading, each
    search and each draw (the last, finding no more faces, too) is one second."""
    import time

    ag = dataclasses.replace(cfg.agent, decision_aim_tries=2, decision_max_plans=32, decision_deadline_share=1.0,
                             decision_budget_s=1.0)
    c = dataclasses.replace(cfg, agent=ag)

    class Timed(_NeverInTime):
        def plan(self, q, p, t_budget_s, hand=None, rotation=None):  # noqa: ANN001, ANN201
            self.calls += 1
            return Unreachable("out_of_reach", "test", StepTimes(ik_s=0.001, plan_s=0.002, timing_s=0.004))

    cr = Timed(c)
    agent = Agent(c, OracleEstimator(_EST.p_s_m, 1.0, _EST.v0_m_s), cr, _ManyAims(), lambda *a: np.zeros(6))
    q = np.asarray(c.agent.ready_q_rad)
    agent.begin(q, np.array([2.0, 0.7]))
    clock = iter(range(10**6, 10**9))
    monkeypatch.setattr(time, "perf_counter", lambda: float(next(clock)))
    agent._decide(0.05, [], q, est=_EST)
    monkeypatch.undo()
    tm = agent.record()["timings_ms"]
    n = agent.record()["stage_a_plans"]
    assert n == cr.calls == 3  # the first hand's two faces and its base pose (all unreachable: no other hand)
    assert (tm["ik"], tm["ompl"], tm["timing"]) == pytest.approx((1.0 * n, 2.0 * n, 4.0 * n))
    assert tm["aim_search"] == pytest.approx(1e3 * (1 + 3))  # the search, two faces and the draw that found none


class _FlagsAim:
    """An aim planner that records, per call, whether each array it was handed is writeable (numba compiles a kernel
    once per array type, and read-only is another type)."""

    aims_orientation = True
    uses_ball_at_plane = False

    def __init__(self) -> None:
        self.calls: list[tuple[str, tuple[bool | None, ...]]] = []

    def _note(self, name: str, *arrays: object) -> None:
        self.calls.append((name, tuple(getattr(getattr(a, "flags", None), "writeable", None) for a in arrays)))

    def aims(self, v0, p_s, p_L, k=4, hand=None, **kw):  # noqa: ANN001, ANN003, ANN201
        from ttrobot.strike.aim import Aim

        self._note("aims", v0, p_s, kw.get("p0_m"))
        yield Aim(0.0, 0.0, np.zeros(3), np.asarray(p_L, float))

    def try_plan(self, v0, p_s, p_L, offset=None, hand=None, **kw):  # noqa: ANN001, ANN003, ANN201
        self._note("try_plan", v0, p_s, kw.get("p0_m"))
        return np.zeros(3)


@pytest.mark.parametrize("launcher", ["ranges", "whole_table"])
def test_warm_up_hands_the_aim_planner_the_estimators_own_arrays(cfg: Config, launcher: str) -> None:
    """The warm-up runs the aim planner on the tracking estimator's own estimate (its vectors read-only views, as in
    play), so that the first decision of a process compiles no kernel for that array type (measured: its aim search
    ~10 ms where the next ones take ~1), as well as on fresh writeable arrays."""
    from ttrobot.config import with_launcher
    from ttrobot.estimation.ekf import SpinEKF

    c = with_launcher(cfg, launcher)
    sp = _FlagsAim()
    agent = Agent(c, SpinEKF(c), ContactReadyPlanner(c), sp, lambda *a: np.zeros(6))
    agent.warm_up()
    assert ("aims", (False, False, False)) in sp.calls  # the estimate's read-only v0, p_s and first sample
    assert ("try_plan", (False, False, False)) in sp.calls  # stage C's held-orientation search on them too
    assert ("aims", (True, True, None)) in sp.calls  # and the nominal writeable ball (no first sample)
