"""The whole table's reach (issue 13): torque-aware timing, the hand-neutral ready pose, the other hand when late."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from ttrobot.agent import ready_pose
from ttrobot.config import Config, with_launcher
from ttrobot.planning.contact_ready import ContactReadyPlanner
from ttrobot.planning.hands import Hand
from ttrobot.planning.kinematics import IKSolution
from ttrobot.planning.timing import time_parameterize, time_parameterize_torque
from ttrobot.sim.world import World

V = np.array([27.9, 27.9, 27.9, 27.9, 7.2, 7.2])
A = np.array([25.0, 25.0, 50.0, 100.0, 100.0, 100.0])
CAP = np.array([200.0, 200.0, 300.0, 1000.0, 1000.0, 1000.0])


def _toy_dynamics(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
    """A configuration-dependent inertia, a velocity-squared term and gravity on J2: what the timing must bound."""
    m = np.array([0.13, 0.18, 0.05, 0.004, 0.004, 1e-4]) * (1.0 + 0.5 * np.sin(q[1]) ** 2)
    return m * qdd + 0.02 * qd * np.abs(qd) + np.array([0.0, 4.0 * np.cos(q[1]), 0.8, 0.0, 0.0, 0.0])


def _peak_share(traj, dyn, tau_max: np.ndarray, friction: np.ndarray) -> np.ndarray:  # type: ignore[no-untyped-def]
    t = np.linspace(0.0, traj.duration_s, 2001)
    q, qd, qdd = traj.sample_many(t)
    tau = np.array([dyn(a, b, c) for a, b, c in zip(q, qd, qdd)]) + friction * qd
    return np.max(np.abs(tau), axis=0) / tau_max


def test_torque_timing_keeps_the_torques_is_never_slower_and_stays_on_the_path() -> None:
    rng = np.random.default_rng(5)
    tau_max = np.array([12.0, 12.0, 12.0, 12.0, 6.87, 6.87])
    lim = 0.8 * tau_max
    b = np.full(6, 0.01)
    faster = 0
    for _ in range(40):
        P = np.cumsum(rng.uniform(-1.0, 1.0, (int(rng.integers(2, 4)), 6)), axis=0)
        fixed = time_parameterize(P, V, A)
        tt = time_parameterize_torque(P, V, A, _toy_dynamics, lim, CAP, b)
        assert tt.duration_s <= fixed.duration_s + 1e-12  # never slower than the fixed limits
        faster += tt.duration_s < 0.95 * fixed.duration_s
        share = _peak_share(tt, _toy_dynamics, lim, b)
        fixed_share = _peak_share(fixed, _toy_dynamics, lim, b)
        # within the limit where the fixed timing was (it is kept where it was not: gravity alone can be over);
        # 2% for the linear interpolation of the model between the 11 grid points of a ~1-rad segment
        assert np.all((share <= 1.02) | (share <= fixed_share + 1e-9))
        # the acceleration caps hold, and the motion is the same path (waypoints reached, straight between)
        qdd = tt.sample_many(np.linspace(0.0, tt.duration_s, 2001))[2]
        assert np.all(np.abs(qdd) <= CAP * (1 + 1e-9))
        for k in range(len(P)):
            assert np.any(np.all(np.abs(tt.sample_many(np.linspace(0, tt.duration_s, 4001))[0] - P[k]) < 2e-3, axis=1))
    assert faster >= 30  # most moves are faster (the toy's J1 takes ~90 rad/s^2 at 80% of 12 N m)


def test_torque_timing_keeps_the_fixed_limits_when_gravity_alone_is_over() -> None:
    P = np.array([[0.0, 0.0, 0.0, 0.0, 0.0, 0.0], [0.5, 0.5, 0.0, 1.0, 0.0, 0.0]])
    lim = np.array([12.0, 3.0, 12.0, 12.0, 6.87, 6.87])  # J2's gravity (4 N m) exceeds 3 N m on the whole path
    tt = time_parameterize_torque(P, V, A, _toy_dynamics, lim, CAP)
    assert tt.duration_s == pytest.approx(time_parameterize(P, V, A).duration_s, abs=1e-15)


@pytest.fixture(scope="module")
def whole() -> Iterator[tuple[Config, World, ContactReadyPlanner]]:
    from ttrobot.config import load_config  # noqa: PLC0415

    c = with_launcher(load_config(), "whole_table")
    w = World(c, with_arm=True)
    assert w.arm is not None
    yield c, w, ContactReadyPlanner(c, dynamics=w.arm.inverse_dynamics)
    w.close()


def _window(c: Config, ny: int = 6, nz: int = 3) -> list[np.ndarray]:
    sw, m = c.strike_window, c.launcher.whole_window_margin_m
    return [np.array([sw.plane_x_m, y, z]) for y in np.linspace(sw.y_min_m + m, sw.y_max_m - m, ny)
            for z in np.linspace(sw.z_min_m + m, sw.z_max_m - m, nz)]


def _fastest(crp: ContactReadyPlanner, q: np.ndarray, p: np.ndarray) -> float:
    best = np.inf
    for h in Hand:
        sol = crp.ik(p, q, hand=h)
        if isinstance(sol, IKSolution):
            best = min(best, crp.time_path(np.vstack([q, sol.q_rad])).duration_s)
    return best


def test_the_whole_table_moves_are_faster_and_within_the_arms_torques(whole: tuple[Config, World, ContactReadyPlanner]) -> None:
    c, w, crp = whole
    assert w.arm is not None and crp.dynamics is not None and crp.hand_by_time
    q0 = ready_pose(c)
    tau_max = c.arm.max_torque_n_m
    worst = np.zeros(6)
    for p in _window(c, 4, 2):
        for h in Hand:
            sol = crp.ik(p, q0, hand=h)
            if not isinstance(sol, IKSolution):
                continue
            P = np.vstack([q0, sol.q_rad])
            tt, fixed = crp.time_path(P), time_parameterize(P, crp.v_max, crp.a_max)
            assert tt.duration_s <= fixed.duration_s + 1e-12
            worst = np.maximum(worst, _peak_share(tt, w.arm.inverse_dynamics, tau_max, c.arm.damping_n_m_s))
    # the arm's own model (PyBullet's inverse dynamics) asks at most the configured share of each peak, to 2%
    # (the model is interpolated between 11 points of the segment)
    assert np.all(worst <= c.planning.whole_table_torque_share * 1.02), worst
    assert worst[0] > 0.6  # J1 is used: torque-bound now, not held at 25 rad/s^2 (0.25-0.5 of its peak)


def test_the_narrow_launcher_keeps_the_fixed_limits_and_the_papers_ready_pose(cfg: Config) -> None:
    w = World(cfg, with_arm=True)
    try:
        assert w.arm is not None
        crp = ContactReadyPlanner(cfg, dynamics=w.arm.inverse_dynamics)
        assert crp.dynamics is None and not crp.hand_by_time
        assert np.array_equal(ready_pose(cfg), np.asarray(cfg.agent.ready_q_rad))
        P = np.vstack([cfg.agent.ready_q_rad, np.zeros(6)])
        assert crp.time_path(P).duration_s == time_parameterize(P, crp.v_max, crp.a_max).duration_s
    finally:
        w.close()


def test_the_whole_table_ready_pose_is_hand_neutral_and_shortens_the_slowest_move(
        whole: tuple[Config, World, ContactReadyPlanner]) -> None:
    c, _w, crp = whole
    q_new, q_paper = ready_pose(c), np.asarray(c.agent.ready_q_rad)
    flip = np.array([-1.0, 1.0, 1.0, -1.0, 1.0, -1.0])
    assert np.allclose(q_new * flip, q_new)  # its own mirror image: as far from the forehand as from the backhand
    assert crp.collision.valid(q_new[None])[0]
    pts = _window(c)
    new = np.array([_fastest(crp, q_new, p) for p in pts])
    old = np.array([_fastest(crp, q_paper, p) for p in pts])
    assert np.all(np.isfinite(new))
    assert new.max() < old.max() - 0.05  # measured 0.248 against 0.320 s on 8 x 4 points
    # and IK from it picks the branches the strike data's poses (IK nearest ready_q_rad) have, where both reach
    same = total = 0
    for p in pts:
        for h in Hand:
            a, b = crp.ik(p, q_paper, hand=h), crp.ik(p, q_new, hand=h)
            if isinstance(a, IKSolution) and isinstance(b, IKSolution):
                total += 1
                same += bool(np.max(np.abs((a.q_rad - b.q_rad + np.pi) % (2 * np.pi) - np.pi)) < 1e-6)
    assert same >= total - 1 and total >= 20  # one edge point (y 0.32 m backhand) differs: measured 179 of 180


class _Planner:
    """A contact-ready planner whose forehand arrives too late and whose backhand is in time."""

    def __init__(self, hand_by_time: bool, fore_s: float) -> None:
        self.hand_by_time, self.fore_s, self.calls = hand_by_time, fore_s, []  # type: ignore[var-annotated]

    def plan(self, q, p_s, budget, rng=None, *, hand=None, rotation=None):  # type: ignore[no-untyped-def]
        from types import SimpleNamespace  # noqa: PLC0415

        from ttrobot.planning.contact_ready import StepTimes, TooLate  # noqa: PLC0415

        self.calls.append(hand)
        if hand is Hand.BACKHAND:
            return SimpleNamespace(kind="ok", duration_s=0.20, hand=Hand.BACKHAND)
        return TooLate(self.fore_s, budget - 0.12, None, StepTimes(), Hand.FOREHAND)


@pytest.mark.parametrize(("hand_by_time", "fore_s", "want"), [
    (True, 0.40, "ok"),         # the forehand cannot make it even by the tracking margin: the backhand's move is taken
    (True, 0.28, "too_late"),   # the tracking agent takes the late forehand (0.28 <= 0.36 - 0.075): the hand stays
    (False, 0.40, "too_late"),  # the paper's launcher: no other hand
])
def test_another_pose_is_taken_only_when_the_first_is_too_late(cfg: Config, hand_by_time: bool, fore_s: float,
                                                                 want: str) -> None:
    from types import SimpleNamespace  # noqa: PLC0415

    from ttrobot.agent import Agent  # noqa: PLC0415

    crp = _Planner(hand_by_time, fore_s)
    est = SimpleNamespace(tracks=True, estimate=None)
    agent = Agent(cfg, est, crp, SimpleNamespace(), lambda q, qd, qdd: np.zeros(6))  # type: ignore[arg-type]
    agent.begin(np.zeros(6), None)
    ball = SimpleNamespace(p_s_m=np.array([0.4, 0.6, 0.3]), v0_m_s=np.array([-6.0, 0.0, 0.0]), t_s=0.4)
    plan = agent._plan_with_aim(np.zeros(6), ball, 0.36)
    assert plan.kind == want
    assert (Hand.BACKHAND in crp.calls) == (want == "ok")
    # the forehand's base pose was tried first (late too here), then the other hand's
    assert agent.record().get("late_fallback") == ("other hand" if want == "ok" else None)
    assert crp.calls[:3] == ([None, Hand.FOREHAND, Hand.BACKHAND] if want == "ok" else [None])


class _AimedPlanner:
    """The aimed face's move arrives too late, the same hand's base pose in time."""

    hand_by_time = True

    def __init__(self) -> None:
        self.calls: list[tuple[object, bool]] = []
        self.rotations = {h: np.eye(3) for h in Hand}

    def plan(self, q, p_s, budget, rng=None, *, hand=None, rotation=None):  # type: ignore[no-untyped-def]
        from types import SimpleNamespace  # noqa: PLC0415

        from ttrobot.planning.contact_ready import StepTimes, TooLate  # noqa: PLC0415

        self.calls.append((hand, rotation is not None))
        if rotation is None:
            return SimpleNamespace(kind="ok", duration_s=0.20, hand=hand)
        return TooLate(0.40, budget - 0.12, None, StepTimes(), hand)


def test_too_late_with_the_aimed_face_takes_the_same_hands_base_pose(cfg: Config) -> None:
    from types import SimpleNamespace  # noqa: PLC0415

    from ttrobot.agent import Agent  # noqa: PLC0415
    from ttrobot.strike.aim import Aim  # noqa: PLC0415

    aim = Aim(0.3, -0.2, np.array([12.0, 0.0, 0.0]), np.array([2.0, 0.7]))
    strike = SimpleNamespace(aims_orientation=True, aims=lambda *a, **k: [aim])
    crp = _AimedPlanner()
    agent = Agent(cfg, SimpleNamespace(tracks=True), crp, strike, lambda q, qd, qdd: np.zeros(6))  # type: ignore[arg-type]
    agent.begin(np.zeros(6), np.array([2.0, 0.7, 0.0]))
    ball = SimpleNamespace(p_s_m=np.array([0.4, 0.9, 0.3]), v0_m_s=np.array([-6.0, 0.0, 0.0]), t_s=0.4)
    plan = agent._plan_with_aim(np.zeros(6), ball, 0.36)
    assert plan.kind == "ok" and plan.hand is Hand.FOREHAND
    assert crp.calls == [(Hand.FOREHAND, True), (Hand.FOREHAND, False)]  # aimed (late), then the base pose
    assert agent.record()["late_fallback"] == "base pose"
    assert agent._offset == (0.0, 0.0) and agent._rotation is None  # omega for the base pose at stage C


def _whole_table_ball(cfg: Config) -> tuple[Config, object]:
    """The whole-table world and an estimate of one of its balls (p_s, t_s, v0 and the first sample p0 by its flight)."""
    import dataclasses  # noqa: PLC0415
    from types import SimpleNamespace  # noqa: PLC0415

    from ttrobot.physics.shooting import FlightModel  # noqa: PLC0415
    from ttrobot.rng import episode_streams  # noqa: PLC0415
    from ttrobot.sim.launcher import Launcher  # noqa: PLC0415

    wt = dataclasses.replace(cfg, launcher=dataclasses.replace(cfg.launcher, mode="whole_table"))
    p0, v0, _ = Launcher(wt).sample(episode_streams(3)[0])
    fl = FlightModel.from_config(wt).fly(p0, v0)
    return wt, SimpleNamespace(p_s_m=np.asarray(fl.crossing_m, float), v0_m_s=np.asarray(v0, float), p0_m=np.asarray(p0, float),
                               t_s=0.4)


class _PsPlanner:
    """Every move is too late but the base pose's with the blade at p_s itself."""

    hand_by_time = True

    def __init__(self, p_s: np.ndarray) -> None:
        self.p_s, self.calls = p_s, []  # type: ignore[var-annotated]
        self.rotations = {h: np.eye(3)[:, [1, 2, 0]] for h in Hand}

    def plan(self, q, p, budget, rng=None, *, hand=None, rotation=None):  # type: ignore[no-untyped-def]
        from types import SimpleNamespace  # noqa: PLC0415

        from ttrobot.planning.contact_ready import StepTimes, TooLate  # noqa: PLC0415

        at_p_s = bool(np.array_equal(np.asarray(p, float), self.p_s))
        self.calls.append((hand, at_p_s))
        if at_p_s and rotation is None:
            return SimpleNamespace(kind="ok", duration_s=0.20, hand=hand or Hand.FOREHAND)
        return TooLate(0.40, budget - 0.12, None, StepTimes(), hand or Hand.FOREHAND)


def test_the_whole_tables_last_fallback_is_the_base_pose_with_the_blade_at_p_s(cfg: Config) -> None:
    from types import SimpleNamespace  # noqa: PLC0415

    from ttrobot.agent import Agent  # noqa: PLC0415

    wt, ball = _whole_table_ball(cfg)
    crp = _PsPlanner(ball.p_s_m)  # type: ignore[attr-defined]
    agent = Agent(wt, SimpleNamespace(tracks=True), crp, SimpleNamespace(), lambda q, qd, qdd: np.zeros(6))  # type: ignore[arg-type]
    agent.begin(np.zeros(6), None)
    plan = agent._plan_with_aim(np.zeros(6), ball, 0.36)
    assert plan.kind == "ok" and agent.record()["late_fallback"] == "base pose at p_s"
    assert not any(at for _, at in crp.calls[:-1]) and crp.calls[-1][1]  # the blade's point first, p_s only last
    assert agent._blade(ball, None, Hand.FOREHAND) is not None and agent._blade_pinned  # the corrections keep p_s
    assert np.array_equal(agent._blade(ball, None, Hand.FOREHAND), ball.p_s_m)  # type: ignore[attr-defined]
    # under the narrow launcher the blade is at p_s from the start: that fallback is never reached
    narrow = Agent(cfg, SimpleNamespace(tracks=True), _PsPlanner(ball.p_s_m), SimpleNamespace(),  # type: ignore[arg-type, attr-defined]
                   lambda q, qd, qdd: np.zeros(6))
    narrow.begin(np.zeros(6), None)
    assert np.array_equal(narrow._blade(ball, None, Hand.FOREHAND), ball.p_s_m)  # type: ignore[attr-defined]


class _OneHandAims:
    """The forehand reaches no aimed face (its base pose it does); the backhand's aimed face is reachable."""

    hand_by_time = True

    def __init__(self) -> None:
        self.calls: list[tuple[object, bool]] = []
        self.rotations = {h: np.eye(3)[:, [1, 2, 0]] for h in Hand}

    def plan(self, q, p, budget, rng=None, *, hand=None, rotation=None):  # type: ignore[no-untyped-def]
        from types import SimpleNamespace  # noqa: PLC0415

        self.calls.append((hand, rotation is not None))
        if hand is not Hand.BACKHAND and rotation is not None:
            return SimpleNamespace(kind="unreachable")
        return SimpleNamespace(kind="ok", duration_s=0.20, hand=hand or Hand.FOREHAND)


def test_no_reachable_aimed_face_takes_the_other_hands_aimed_face(cfg: Config) -> None:
    from types import SimpleNamespace  # noqa: PLC0415

    from ttrobot.agent import Agent  # noqa: PLC0415
    from ttrobot.strike.aim import Aim  # noqa: PLC0415

    wt, ball = _whole_table_ball(cfg)
    ball.p_s_m = np.array([0.4, 0.9, 0.3])  # type: ignore[attr-defined]  # the forehand's side: it is tried first
    aim = Aim(0.3, -0.2, np.array([12.0, 0.0, 0.0]), np.array([2.0, 0.7]))
    strike = SimpleNamespace(aims_orientation=True, aims=lambda *a, **k: [aim])
    crp = _OneHandAims()
    agent = Agent(wt, SimpleNamespace(tracks=True), crp, strike, lambda q, qd, qdd: np.zeros(6))  # type: ignore[arg-type]
    agent.begin(np.zeros(6), np.array([2.0, 0.7]))
    plan = agent._plan_with_aim(np.zeros(6), ball, 0.36)
    assert plan.kind == "ok" and plan.hand is Hand.BACKHAND and agent.record()["unreachable_fallback"] == "other hand"
    assert agent._offset == (0.3, -0.2) and agent._rotation is not None  # the backhand aims
    assert crp.calls[:2] == [(Hand.FOREHAND, True), (None, False)]  # the forehand's aimed face, then its base pose
    # under the narrow launcher (no hand by time) the forehand's base pose stands
    crp.hand_by_time = False
    agent.begin(np.zeros(6), np.array([2.0, 0.7]))
    assert agent._plan_with_aim(np.zeros(6), ball, 0.36).hand is Hand.FOREHAND


def test_the_duration_bounds_bracket_the_torque_timing() -> None:
    from ttrobot.planning.timing import duration_bounds  # noqa: PLC0415

    rng = np.random.default_rng(9)
    lim = 0.8 * np.array([12.0, 12.0, 12.0, 12.0, 6.87, 6.87])
    for _ in range(60):
        P = np.cumsum(rng.uniform(-1.0, 1.0, (int(rng.integers(2, 4)), 6)) * rng.choice([0.05, 1.0, 3.0]), axis=0)
        lo, hi = duration_bounds(P, V, A, CAP)
        d = time_parameterize_torque(P, V, A, _toy_dynamics, lim, CAP).duration_s
        assert lo - 1e-12 <= d <= hi + 1e-12
        assert hi == pytest.approx(time_parameterize(P, V, A).duration_s, rel=1e-12)  # the fixed limits' own


def test_can_wait_answers_as_the_torque_timing_does(whole: tuple[Config, World, ContactReadyPlanner]) -> None:
    """``Agent._can_wait`` settled by the duration bounds gives the answer of timing every move (which it did before),
    over the window and the times around each answer's switch."""
    from types import SimpleNamespace  # noqa: PLC0415

    from ttrobot.agent import Agent  # noqa: PLC0415

    c, w, crp = whole

    class Timed:  # the same planner without its bounds: every answer timed
        def __init__(self, inner: ContactReadyPlanner) -> None:
            self.inner = inner

        def __getattr__(self, name: str):  # type: ignore[no-untyped-def]
            if name == "duration_bounds":
                raise AttributeError(name)
            return getattr(self.inner, name)

    est = SimpleNamespace(tracks=True)
    fast = Agent(c, est, crp, SimpleNamespace(), lambda *a: np.zeros(6))  # type: ignore[arg-type]
    slow = Agent(c, est, Timed(crp), SimpleNamespace(), lambda *a: np.zeros(6))  # type: ignore[arg-type]
    q0 = ready_pose(c)
    answers = set()
    for p in _window(c, 4, 2):
        for t_s in np.linspace(0.15, 0.7, 23):
            ball = SimpleNamespace(p_s_m=p, t_s=float(t_s))
            a = fast._can_wait(0.0, ball, q0)  # type: ignore[arg-type]
            assert a == slow._can_wait(0.0, ball, q0)  # type: ignore[arg-type]
            answers.add(a)
    assert answers == {True, False}  # both answers met


class _AllLate:
    """Every move too late by the tracking margin; the backhand's the fastest."""

    hand_by_time = True

    def __init__(self, fore_s: float, back_s: float) -> None:
        self.fore_s, self.back_s, self.calls = fore_s, back_s, []  # type: ignore[var-annotated]
        self.rotations = {h: np.eye(3)[:, [1, 2, 0]] for h in Hand}

    def plan(self, q, p, budget, rng=None, *, hand=None, rotation=None):  # type: ignore[no-untyped-def]
        from ttrobot.planning.contact_ready import StepTimes, TooLate  # noqa: PLC0415

        self.calls.append(hand)
        d = self.back_s if hand is Hand.BACKHAND else self.fore_s
        return TooLate(d, budget - 0.12, None, StepTimes(), hand or Hand.FOREHAND)


@pytest.mark.parametrize(("back_s", "taken"), [
    (0.30, True),    # 0.30 <= 0.36 - 0.055: the fastest move tried arrives by the last resort's margin
    (0.31, False),   # 0.31 > 0.305: refused, too late
])
def test_no_move_in_time_takes_the_fastest_by_the_last_resorts_margin(cfg: Config, back_s: float, taken: bool) -> None:
    import dataclasses  # noqa: PLC0415
    from types import SimpleNamespace  # noqa: PLC0415

    from ttrobot.agent import Agent  # noqa: PLC0415

    wt, ball = _whole_table_ball(cfg)
    ball.p_s_m = np.array([0.4, 0.9, 0.3])  # type: ignore[attr-defined]  # the forehand's side: it is tried first
    assert wt.agent.whole_table_last_resort_margin_s == 0.055
    crp = _AllLate(0.33, back_s)
    agent = Agent(wt, SimpleNamespace(tracks=True), crp, SimpleNamespace(), lambda q, qd, qdd: np.zeros(6))  # type: ignore[arg-type]
    agent.begin(np.zeros(6), None)
    plan = agent._plan_with_aim(np.zeros(6), ball, 0.36)
    assert plan.kind == "too_late"
    assert Hand.BACKHAND in crp.calls  # the other hand was tried (late by the tracking margin: 0.30 > 0.285)
    if taken:
        assert plan.hand is Hand.BACKHAND and plan.duration_s == back_s
        assert agent.record()["late_fallback"] == "last resort: other hand"
        assert not agent._late(plan, 0.36, agent._last_resort_margin_s)
    else:  # the first hand's move, refused by the caller (too late by every margin)
        assert plan.hand is Hand.FOREHAND and "late_fallback" not in agent.record()
    # off (0), the first hand's move stands: too late
    off = dataclasses.replace(wt, agent=dataclasses.replace(wt.agent, whole_table_last_resort_margin_s=0.0))
    a2 = Agent(off, SimpleNamespace(tracks=True), _AllLate(0.33, back_s), SimpleNamespace(), lambda q, qd, qdd: np.zeros(6))  # type: ignore[arg-type]
    a2.begin(np.zeros(6), None)
    assert a2._plan_with_aim(np.zeros(6), ball, 0.36).hand is Hand.FOREHAND and a2._last_resort_margin_s == 0.0
    # under the narrow launcher it is never on
    narrow = dataclasses.replace(wt, launcher=dataclasses.replace(wt.launcher, mode="ranges"))
    assert Agent(narrow, SimpleNamespace(tracks=True), crp, SimpleNamespace(),  # type: ignore[arg-type]
                 lambda q, qd, qdd: np.zeros(6))._last_resort_margin_s == 0.0


def test_the_last_resorts_margin_is_never_less_than_the_strikes_deadline(cfg: Config) -> None:
    import dataclasses  # noqa: PLC0415
    from types import SimpleNamespace  # noqa: PLC0415

    from ttrobot.agent import Agent  # noqa: PLC0415

    wt, _ = _whole_table_ball(cfg)
    low = dataclasses.replace(wt, agent=dataclasses.replace(wt.agent, whole_table_last_resort_margin_s=0.01))
    agent = Agent(low, SimpleNamespace(tracks=True), _AllLate(0.3, 0.3), SimpleNamespace(), lambda q, qd, qdd: np.zeros(6))  # type: ignore[arg-type]
    deadline = low.control.strike_lead_s + low.agent.strike_budget_s + low.agent.aim_margin_s
    assert agent._last_resort_margin_s == pytest.approx(deadline) and deadline > 0.05
