"""The numpy kinematic model against PyBullet, its Jacobian against finite differences, IK round trips."""

from __future__ import annotations

import numpy as np
import pytest

from tests.planning.reach import REACHED_Y_MIN_M
from ttrobot.config import Config
from ttrobot.planning.kinematics import ArmKinematics, IKSolution, IKUnreachable, pre_strike_rotation, rotation_angle


@pytest.fixture(scope="module")
def kin(cfg: Config) -> ArmKinematics:
    return ArmKinematics.from_config(cfg.arm)


def _random_q(rng: np.random.Generator, n: int) -> np.ndarray:
    # J1-J4 over more than a full turn (continuous), J5/J6 over their +-135 deg range
    lo = np.array([-4.0, -4.0, -4.0, -4.0, -2.35, -2.35])
    return rng.uniform(lo, -lo, size=(n, 6))


def test_fk_matches_pybullet(cfg: Config, kin: ArmKinematics) -> None:
    from ttrobot.sim.world import World

    rng = np.random.default_rng(1)
    Q = _random_q(rng, 50)
    P, R = kin.fk(Q)  # batched
    with World(cfg, with_arm=True) as w:
        assert w.arm is not None
        for q, p, r in zip(Q, P, R):
            w.arm.reset(q)
            p_pb, r_pb = w.arm.paddle_pose()
            # PyBullet stores link poses in float32-ish precision after its own FK: 1e-6 m / 1e-6 rad
            assert np.linalg.norm(p_pb - p) < 1e-6
            assert rotation_angle(r_pb, r) < 1e-6
            # the unbatched call gives the same answer as the batched one
            p1, r1 = kin.fk(q)
            np.testing.assert_allclose(p1, p, atol=1e-12)
            np.testing.assert_allclose(r1, r, atol=1e-12)


def test_jacobian_matches_finite_differences(kin: ArmKinematics) -> None:
    rng = np.random.default_rng(2)
    h = 1e-6
    for q in _random_q(rng, 30):
        J = kin.jacobian(q)
        p0, R0 = kin.fk(q)
        for i in range(6):
            dq = np.zeros(6)
            dq[i] = h
            pp, Rp = kin.fk(q + dq)
            pm, Rm = kin.fk(q - dq)
            v = (pp - pm) / (2 * h)
            # angular velocity from dR/dt R^T (skew-symmetric)
            W = ((Rp - Rm) / (2 * h)) @ R0.T
            w = np.array([W[2, 1], W[0, 2], W[1, 0]])
            # central differences with h = 1e-6 are accurate to ~1e-9; 1e-7 leaves room for rounding
            np.testing.assert_allclose(J[:3, i], v, atol=1e-7)
            np.testing.assert_allclose(J[3:, i], w, atol=1e-7)


def _window_targets(cfg: Config, rng: np.random.Generator, n: int) -> np.ndarray:
    sw = cfg.strike_window
    return np.column_stack([
        np.full(n, sw.plane_x_m), rng.uniform(REACHED_Y_MIN_M, sw.y_max_m, n), rng.uniform(sw.z_min_m, sw.z_max_m, n)
    ])


def test_ik_round_trip_through_fk(cfg: Config, kin: ArmKinematics) -> None:
    rng = np.random.default_rng(3)
    R_d = pre_strike_rotation(cfg.planning.pre_strike_normal, cfg.planning.pre_strike_handle)
    for p in _window_targets(cfg, rng, 200):
        q_ref = rng.uniform(-1.0, 1.0, 6)
        sol = kin.ik(p, R_d, q_ref)
        assert isinstance(sol, IKSolution), sol
        p_fk, R_fk = kin.fk(sol.q_rad)
        # the analytic solution is exact up to rounding: far inside the 1 mm / 1 deg requirement
        assert np.linalg.norm(p_fk - p) < 1e-9
        assert rotation_angle(R_fk, R_d) < 1e-7
        assert np.all(sol.q_rad >= kin.lower_rad) and np.all(sol.q_rad <= kin.upper_rad)


def test_ik_recovers_random_configurations_and_picks_the_nearest(kin: ArmKinematics) -> None:
    rng = np.random.default_rng(4)
    for q in _random_q(rng, 200):
        p, R = kin.fk(q)
        Q, _ = kin.ik_all(p, R)
        assert len(Q) >= 1
        # every branch reproduces the pose
        for qi in Q:
            pi, Ri = kin.fk(qi)
            assert np.linalg.norm(pi - p) < 1e-9  # exact up to rounding
            assert rotation_angle(Ri, R) < 1e-6  # arccos near 1 loses half the digits
        # asked from q itself, the nearest branch is q itself (its own copy of the continuous joints)
        sol = kin.ik(p, R, q)
        assert isinstance(sol, IKSolution)
        np.testing.assert_allclose(sol.q_rad, q, atol=1e-6)  # the same rounding as above


def test_ik_shifts_continuous_joints_to_the_nearest_turn(cfg: Config, kin: ArmKinematics) -> None:
    R_d = pre_strike_rotation(cfg.planning.pre_strike_normal, cfg.planning.pre_strike_handle)
    p = np.array([cfg.strike_window.plane_x_m, 0.765, 0.3])
    a = kin.ik(p, R_d, np.zeros(6))
    b = kin.ik(p, R_d, np.array([2 * np.pi, 0, 0, 0, 0, 0]))
    assert isinstance(a, IKSolution) and isinstance(b, IKSolution)
    # J1 wound up a full turn: the answer is the same pose one turn further, not a 2 pi swing back
    np.testing.assert_allclose(b.q_rad - a.q_rad, [2 * np.pi, 0, 0, 0, 0, 0], atol=1e-9)


@pytest.mark.parametrize(
    "p, reason",
    [
        pytest.param([2.0, 0.765, 0.3], "out_of_reach", id="beyond-reach"),
        pytest.param([np.nan, 0.7, 0.3], "bad_input", id="nan"),
    ],
)
def test_ik_unreachable_is_a_typed_result(cfg: Config, kin: ArmKinematics, p: list[float], reason: str) -> None:
    R_d = pre_strike_rotation(cfg.planning.pre_strike_normal, cfg.planning.pre_strike_handle)
    sol = kin.ik(np.array(p), R_d, np.zeros(6))
    assert isinstance(sol, IKUnreachable)
    assert sol.reason == reason
    assert sol.detail


def test_ik_reports_orientations_beyond_the_wrist_limits(cfg: Config) -> None:
    import dataclasses

    # a wrist with only +-10 deg of pitch cannot turn the paddle face toward the opponent
    motors = list(cfg.arm.motors)
    motors[4] = dataclasses.replace(motors[4], lower_rad=-0.17, upper_rad=0.17)
    motors[5] = dataclasses.replace(motors[5], lower_rad=-0.17, upper_rad=0.17)
    kin = ArmKinematics.from_config(dataclasses.replace(cfg.arm, motors=tuple(motors)))
    R_d = pre_strike_rotation(cfg.planning.pre_strike_normal, cfg.planning.pre_strike_handle)
    sol = kin.ik(np.array([0.4, 0.5, 0.3]), R_d, np.zeros(6))
    assert isinstance(sol, IKUnreachable) and sol.reason == "joint_limits"


def test_ik_reports_targets_inside_the_folded_arm(cfg: Config) -> None:
    import dataclasses

    # with equal links the folded arm reaches its own shoulder; a short forearm leaves a hole there
    kin = ArmKinematics.from_config(dataclasses.replace(cfg.arm, forearm_m=0.2))
    R_d = pre_strike_rotation(cfg.planning.pre_strike_normal, cfg.planning.pre_strike_handle)
    wrist_at_shoulder = kin.shoulder_m + kin.paddle_offset_m * R_d[:, 0]
    sol = kin.ik(wrist_at_shoulder, R_d, np.zeros(6))
    assert isinstance(sol, IKUnreachable) and sol.reason == "too_close"


def test_pre_strike_rotation_is_a_right_handed_frame(cfg: Config) -> None:
    R = pre_strike_rotation(cfg.planning.pre_strike_normal, cfg.planning.pre_strike_handle)
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(R[:, 2], cfg.planning.pre_strike_normal, atol=1e-12)
    np.testing.assert_allclose(R[:, 0], cfg.planning.pre_strike_handle, atol=1e-12)


def test_the_compiled_ik_equals_the_reference_bit_for_bit(cfg: Config, kin: ArmKinematics) -> None:
    from ttrobot.planning._ik_kernel import REASONS, ik_candidates
    from ttrobot.planning.kinematics import offset_rotation

    rng = np.random.default_rng(11)
    same_turn = cfg.planning.same_turn_joints
    R0 = pre_strike_rotation(cfg.planning.pre_strike_normal, cfg.planning.pre_strike_handle)
    reached = 0
    for _ in range(1500):
        p = np.array([rng.uniform(-0.3, 0.8), rng.uniform(-0.2, 1.7), rng.uniform(-0.3, 1.3)])
        R = offset_rotation(R0, rng.uniform(-1.5, 1.5), rng.uniform(-1.5, 1.5))
        q_ref = rng.uniform(-4.0, 4.0, 6)
        Q, reason = kin.ik_all(p, R)
        Qk, code = ik_candidates(p, R, q_ref, kin._shoulder_arr, kin.paddle_offset_m, kin.upper_arm_m, kin.forearm_m,
                                 1e-9, kin.lower_rad, kin.upper_rad, kin.continuous, kin._same_turn_mask(same_turn))
        if len(Q) == 0:
            assert len(Qk) == 0 and REASONS[code] == reason
            continue
        reached += 1
        # the same operations in the same order (CPython's hypot included): equal, not merely close
        np.testing.assert_array_equal(Qk, kin.nearest_copy(Q, q_ref, same_turn))
        sol = kin.ik(p, R, q_ref, same_turn=same_turn)
        assert isinstance(sol, IKSolution)
        p_fk, R_fk = kin.fk(sol.q_rad)
        # the FK check's errors (compiled) against numpy's FK: both ~1e-16 m / rad
        assert abs(sol.position_error_m - float(np.linalg.norm(p_fk - p))) < 1e-12
        assert abs(sol.orientation_error_rad - rotation_angle(R_fk, R)) < 1e-7  # arccos near 1: sqrt of rounding
    assert reached > 300  # the draw must reach often enough to mean something


def test_the_ik_in_the_scene_is_the_ik_with_the_collision_check(cfg: Config) -> None:
    """The contact-ready planner's one compiled IK in the planning scene answers as ``ik`` with the collision model's
    check as ``accept``: the same branch (the nearest free one, the first of equals), the same floats and errors, the
    same refusal and text, over targets near the window (often some branches collide), beyond reach and bad input."""
    from ttrobot.planning.collision import ArmCollisionModel
    from ttrobot.planning.kinematics import offset_rotation

    model = ArmCollisionModel(cfg, cfg.planning.collision_margin_m, cfg.planning.collision_step_m)
    kin = model.kin
    rng = np.random.default_rng(13)
    same_turn = cfg.planning.same_turn_joints
    R0 = pre_strike_rotation(cfg.planning.pre_strike_normal, cfg.planning.pre_strike_handle)
    kinds: dict[str, int] = {}
    for k in range(1500):
        p = np.array([rng.uniform(-0.1, 0.8), rng.uniform(-0.3, 1.8), rng.uniform(-0.35, 1.0)])
        R = offset_rotation(R0, rng.uniform(-1.5, 1.5), rng.uniform(-1.5, 1.5))
        q_ref = rng.uniform(-4.0, 4.0, 6)
        if k % 300 == 0:
            p[1] = np.nan
        want = kin.ik(p, R, q_ref, accept=model.valid, same_turn=same_turn)
        got = kin.ik_in_scene(p, R, q_ref, model.scene_args, same_turn=same_turn)
        assert type(got) is type(want)
        if isinstance(want, IKSolution):
            assert isinstance(got, IKSolution)
            assert got.q_rad.tobytes() == want.q_rad.tobytes() and got.n_candidates == want.n_candidates
            assert (got.position_error_m, got.orientation_error_rad) == (want.position_error_m, want.orientation_error_rad)
            kinds["ok"] = kinds.get("ok", 0) + 1
        else:
            assert isinstance(got, IKUnreachable) and (got.reason, got.detail) == (want.reason, want.detail)
            kinds[want.reason] = kinds.get(want.reason, 0) + 1
    assert kinds.get("ok", 0) > 200 and kinds.get("collision", 0) > 5 and kinds.get("bad_input", 0) == 5, kinds
