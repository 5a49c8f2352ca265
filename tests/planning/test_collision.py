"""The planner's numpy collision model against the PyBullet planning scene, and motion checks through collisions."""

from __future__ import annotations

import numpy as np
import pytest

from ttrobot.config import Config
from ttrobot.planning.collision import WRIST_MARGIN_M, ArmCollisionModel


@pytest.fixture(scope="module")
def model(cfg: Config) -> ArmCollisionModel:
    return ArmCollisionModel(cfg, cfg.planning.collision_margin_m, cfg.planning.collision_step_m)


@pytest.fixture(scope="module")
def scene(cfg: Config):  # type: ignore[no-untyped-def]
    from ttrobot.sim.planning_scene import PlanningScene

    with PlanningScene(cfg) as s:
        yield s


def _random_q(rng: np.random.Generator, n: int) -> np.ndarray:
    lim = np.array([np.pi, np.pi, np.pi, np.pi, 2.35, 2.35])
    return rng.uniform(-lim, lim, size=(n, 6))


def test_model_never_passes_what_pybullet_finds_too_close(cfg: Config, model: ArmCollisionModel, scene) -> None:  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(11)
    Q = _random_q(rng, 1500)
    # plus configurations near the strike window, where the paddle works close to the table
    sw = cfg.strike_window
    from ttrobot.planning.kinematics import pre_strike_rotation

    R = pre_strike_rotation(cfg.planning.pre_strike_normal, cfg.planning.pre_strike_handle)
    near = []
    for _ in range(300):
        p = np.array([sw.plane_x_m, rng.uniform(sw.y_min_m, sw.y_max_m), rng.uniform(0.0, sw.z_max_m)])
        Qk, _ = model.kin.ik_all(p, R)
        near.extend(Qk)
    Q = np.vstack([Q, np.array(near)])
    dist = [scene.distances(q) for q in Q]
    fold = np.array([d.pop(("forearm", "upper_arm")) for d in dist])
    wrist = np.array([d.pop(("paddle", "forearm")) for d in dist])
    D = np.array([min(d.values()) for d in dist])
    ok = model.valid(Q)
    # Spheres cover every shape, so whatever the model passes keeps the model's full threshold
    # (margin + half a motion step) in PyBullet too, up to 0.1 mm for PyBullet's convex hull of the
    # blade cylinder, which it builds slightly outside the cylinder.
    assert np.all(D[ok] >= model.threshold_m - 1e-4), D[ok].min()
    # The elbow pair is tabulated exactly and needs only the margin (see _fold_clearance).
    assert np.all(fold[ok] >= cfg.planning.collision_margin_m - 1e-4), fold[ok].min()
    # So is the handle against the forearm, which keeps WRIST_MARGIN_M (see _wrist_clearance).
    assert np.all(wrist[ok] >= WRIST_MARGIN_M - 1e-4), wrist[ok].min()
    # ...and the model is not uselessly cautious: of the configurations PyBullet finds 2 cm clear
    # of the model's threshold, it refuses few (the covering spheres bulge by at most ~1 cm).
    clear = (D >= model.threshold_m + 0.02) & (fold >= cfg.planning.collision_margin_m + 1e-3) & (wrist >= WRIST_MARGIN_M + 0.002)
    assert clear.sum() > 300
    assert np.mean(~ok[clear]) < 0.02
    # both kinds of configuration are present in the sample
    assert (~ok).sum() > 300 and ok.sum() > 300


def test_ready_pose_is_collision_free(cfg: Config, model: ArmCollisionModel, scene) -> None:  # type: ignore[no-untyped-def]
    q = np.array(cfg.agent.ready_q_rad)
    assert model.valid(q)[0]
    d = scene.distances(q)
    # the elbow at a right angle leaves its two capsules 17 mm apart: more than the margin
    assert d.pop(("forearm", "upper_arm")) >= cfg.planning.collision_margin_m
    # the handle's box starts 3 cm from the wrist: 1.5 cm from the forearm here, more than its pair's margin
    assert d.pop(("paddle", "forearm")) >= WRIST_MARGIN_M
    assert min(d.values()) >= model.threshold_m  # everything else clear by more than the model asks


def test_ready_pose_puts_the_paddle_at_the_window_centre(cfg: Config, model: ArmCollisionModel) -> None:
    from ttrobot.planning.kinematics import pre_strike_rotation, rotation_angle

    sw = cfg.strike_window
    p, R = model.kin.fk(np.array(cfg.agent.ready_q_rad))
    centre = np.array([sw.plane_x_m, (sw.y_min_m + sw.y_max_m) / 2, (sw.z_min_m + sw.z_max_m) / 2])
    # the config stores the angles to 1e-9 rad: sub-micrometre at the paddle
    assert np.linalg.norm(p - centre) < 1e-6
    assert rotation_angle(R, pre_strike_rotation(cfg.planning.pre_strike_normal, cfg.planning.pre_strike_handle)) < 1e-6


def test_motion_through_a_colliding_configuration_is_rejected(model: ArmCollisionModel, scene) -> None:  # type: ignore[no-untyped-def]
    # Both ends clear; between them the elbow folds shut (q3 = pi), which PyBullet finds in collision.
    q_a = np.array([0.0, 0.3, 1.9, 0.0, 0.0, 0.0])
    q_b = q_a.copy()
    q_b[2] = 2 * np.pi - 1.9  # the same elbow angle the other way round
    q_mid = q_a.copy()
    q_mid[2] = np.pi
    assert model.valid(q_a)[0] and model.valid(q_b)[0]
    assert scene.min_distance(q_a) > 0 and scene.min_distance(q_b) > 0
    assert scene.in_collision(q_mid)
    assert not model.valid(q_mid)[0]
    assert not model.motion_valid(q_a, q_b)
    assert not model.path_valid(np.array([q_a, q_mid, q_b]))
    # and the paddle driven down through the table from above it
    q_up = np.array([0.0, 0.55, 1.68, 0.0, -0.66, 0.0])  # the ready pose's neighbourhood
    q_down = q_up + np.array([0.0, 0.9, 0.0, 0.0, 0.0, 0.0])
    assert scene.in_collision(q_down)
    assert not model.motion_valid(q_up, q_down)


def test_a_checked_motion_is_clear_everywhere_in_between(cfg: Config, model: ArmCollisionModel, scene) -> None:  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(12)
    q0 = np.array(cfg.agent.ready_q_rad)
    n_valid = 0
    for _ in range(40):
        q1 = q0 + rng.uniform(-0.8, 0.8, 6)
        if not model.motion_valid(q0, q1):
            continue
        n_valid += 1
        # ten times finer than the checker's own samples
        for s in np.linspace(0.0, 1.0, 10 * len(model.motion_states(q0, q1))):
            d = scene.distances(q0 + s * (q1 - q0))
            assert d.pop(("paddle", "forearm")) >= WRIST_MARGIN_M - 1e-4
            assert min(d.values()) >= cfg.planning.collision_margin_m - 1e-4
    assert n_valid >= 5


def test_unreachable_obstacles_are_not_checked(cfg: Config, model: ArmCollisionModel) -> None:
    # the floor (1 m down) and the net (1.45 m away) lie beyond the arm's reach
    assert {b.name for b in model.boxes} == {"table", "pedestal"}


def test_the_compiled_check_equals_the_numpy_reference(model: ArmCollisionModel) -> None:
    """valid() (compiled) and valid_reference() (numpy clearance) agree on random configurations and along motions."""
    rng = np.random.default_rng(12)
    lo = np.where(np.isfinite(model.kin.lower_rad), model.kin.lower_rad, -np.pi)
    hi = np.where(np.isfinite(model.kin.upper_rad), model.kin.upper_rad, np.pi)
    Q = rng.uniform(lo, hi, size=(4000, 6))
    ok = model.valid(Q)
    np.testing.assert_array_equal(ok, model.valid_reference(Q))
    assert 0.05 < ok.mean() < 0.95  # both kinds were drawn, so the comparison means something
    for q0, q1 in zip(Q[ok][:40], Q[ok][40:80]):
        S = model.motion_states(q0, q1)
        ref = model.valid_reference(S)
        assert model.states_valid(S) == bool(ref.all())
        first_bad = int(np.argmin(ref)) if not ref.all() else -1
        f = model.valid_fraction(S)
        assert f == 1.0 if first_bad < 0 else f == max(first_bad - 1, 0) / (len(S) - 1)


def test_the_motions_states_are_numpys_floats(model: ArmCollisionModel) -> None:
    """The straight motion's checked configurations (the travel summed in floats, the grid by the planning's own
    linspace) are the very ones of the numpy form: the same count and the same floats, for moves from a hair to turns."""
    rng = np.random.default_rng(9)
    for _ in range(300):
        q0 = _random_q(rng, 1)[0]
        q1 = q0 + rng.normal(0.0, rng.choice([1e-4, 0.05, 0.5, 3.0]), 6) * rng.integers(0, 2, 6)
        dq = q1 - q0
        n = max(1, int(np.ceil(float(np.sum(model.lever_m * np.abs(dq))) / model.step_m)))
        want = q0[None, :] + np.linspace(0.0, 1.0, n + 1)[:, None] * dq[None, :]
        got = model.motion_states(q0, q1)
        assert got.shape == want.shape and got.tobytes() == want.tobytes()
        # the checks take a C-contiguous float array as it is, and any other form as before
        assert model.valid(got).tolist() == model.valid(got.tolist()).tolist() == model.valid(np.asfortranarray(got)).tolist()


def test_the_motion_check_makes_the_motions_states_inside(model: ArmCollisionModel) -> None:
    """The straight motion checked with its states made inside the compiled check gives the index the check of the
    made states gives (the same states in the same order: the first invalid found, or none), over free and colliding
    motions, short (one pass) and long (the coarse pass first); and the count and the answer of motion_states."""
    from ttrobot.planning._collision_kernel import first_invalid, motion_first_invalid, motion_state

    rng = np.random.default_rng(10)
    hits = 0
    for _ in range(300):
        q0 = _random_q(rng, 1)[0]
        q1 = q0 + rng.normal(0.0, rng.choice([0.02, 0.4, 2.0]), 6)
        Q = model.motion_states(q0, q1)
        n, ok = model.motion_check(q0, q1)
        assert n == len(Q) and ok == model.states_valid(Q)
        for stride in (1, 6):
            want = int(first_invalid(Q, stride, model.threshold_m, *model._kernel))
            got = int(motion_first_invalid(q0, q1 - q0, len(Q) - 1, stride, model.threshold_m, *model._kernel))
            assert got == want
        made = np.empty_like(Q)
        for k in range(len(Q)):
            motion_state(q0, q1 - q0, len(Q) - 1, k, made[k])
        assert made.tobytes() == Q.tobytes()  # the very states, bit for bit
        hits += not ok
    assert 20 < hits < 280  # both kinds of motion were checked
