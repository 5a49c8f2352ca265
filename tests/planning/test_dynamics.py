"""The compiled model of the arm (planning.dynamics): Bullet's torques to rounding, and the torque timing's answers."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from ttrobot.config import Config, load_config, with_launcher
from ttrobot.planning.contact_ready import ContactReadyPlanner
from ttrobot.planning.dynamics import ChainModel
from ttrobot.planning.timing import time_parameterize, time_parameterize_torque
from ttrobot.sim.world import World


@pytest.fixture(scope="module")
def whole() -> Iterator[tuple[Config, World]]:
    c = with_launcher(load_config(), "whole_table")
    with World(c, with_arm=True) as w:
        yield c, w


def _model(c: Config, w: World) -> ChainModel:
    arm = w.arm
    assert arm is not None
    m = ChainModel.from_arm(arm, c.sim.gravity_m_s2)
    assert m is not None
    return m


def test_the_compiled_model_gives_bullets_torques(whole: tuple[Config, World]) -> None:
    """At random states (gravity alone, the inertial and the velocity terms, all at once) the recursive Newton-Euler
    pass on the parameters Bullet loaded gives ``calculateInverseDynamics``' torques to rounding; the grid's three terms
    are its calls at each row."""
    c, w = whole
    arm = w.arm
    assert arm is not None
    m = _model(c, w)
    rng = np.random.default_rng(2)
    z = np.zeros(6)
    for _ in range(300):
        q, qd, qdd = rng.normal(0.0, 2.0, 6), rng.normal(0.0, 6.0, 6), rng.normal(0.0, 60.0, 6)
        for args in ((q, z, z), (q, z, qdd), (q, qd, z), (q, qd, qdd)):
            want = arm.inverse_dynamics(*args)
            assert np.max(np.abs(m(*args) - want)) <= 1e-13 * max(1.0, float(np.max(np.abs(want))))
    Q, dq = rng.normal(0.0, 1.0, (11, 6)), rng.normal(0.0, 1.0, 6)
    T = m.grid_terms(Q, dq)
    rows = [m(q, z, z) for q in Q] + [m(q, z, dq) for q in Q] + [m(q, dq, z) for q in Q]
    assert T.shape == (33, 6) and T.tobytes() == np.array(rows).tobytes()
    # a segment's three terms at once: the grid's at numpy's points, less the gravity, the very floats
    qa, s_grid = rng.normal(0.0, 1.0, 6), np.linspace(0.0, 1.0, 11)
    Tq = m.grid_terms(qa[None, :] + s_grid[:, None] * dq[None, :], dq)
    g, mm, cc = m.segment_terms(qa, dq, s_grid)
    assert g.tobytes() == Tq[:11].tobytes()
    assert mm.tobytes() == (Tq[11:22] - Tq[:11]).tobytes() and cc.tobytes() == (Tq[22:] - Tq[:11]).tobytes()


def test_a_body_that_is_not_the_chain_keeps_bullets_calls(whole: tuple[Config, World]) -> None:
    """A joint list that leaves a revolute joint out (or names a fixed one) is not this model's chain: None, and the
    contact-ready planner then times with the arm's own calls; the arm's bound model is compiled otherwise."""
    c, w = whole
    arm = w.arm
    assert arm is not None
    ids = tuple(arm.joint_ids)
    assert arm.chain_parameters(ids[:5]) is None
    assert arm.chain_parameters(ids[:5] + (ids[5] + 1,)) is None
    assert arm.chain_parameters() is not None
    assert isinstance(ContactReadyPlanner(c, dynamics=arm.inverse_dynamics).dynamics, ChainModel)
    plain = ContactReadyPlanner(c, dynamics=lambda q, qd, qdd: arm.inverse_dynamics(q, qd, qdd)).dynamics
    assert plain is not None and not isinstance(plain, ChainModel)


def test_the_torque_timing_with_the_compiled_model_times_as_bullets(whole: tuple[Config, World]) -> None:
    """The timing chooses each segment's acceleration among discrete candidates by the torques: with the compiled
    model the same ones as with Bullet's calls, through the arm's rows or one call at a time (the same trajectory bit
    for bit), on moves across the window where the torques, not the fixed limits, set them."""
    c, w = whole
    arm = w.arm
    assert arm is not None
    m = _model(c, w)
    rng = np.random.default_rng(4)
    lim = c.planning.whole_table_torque_share * np.asarray(c.arm.max_torque_n_m, float)
    cap = np.asarray(c.planning.whole_table_acceleration_cap_rad_s2, float)
    a_max = np.asarray(c.planning.acceleration_limit_rad_s2, float)
    v_max = c.arm.max_velocity_rad_s * c.planning.velocity_scale
    faster = 0
    for _ in range(12):
        P = np.array([0.0, 0.6, 1.6, 0.0, -0.5, 0.0]) + np.cumsum(rng.uniform(-0.6, 0.6, (int(rng.integers(2, 4)), 6)), axis=0)
        fast = time_parameterize_torque(P, v_max, a_max, m, lim, cap, c.arm.damping_n_m_s)
        for model in (arm.inverse_dynamics, lambda q, qd, qdd: arm.inverse_dynamics(q, qd, qdd)):
            ref = time_parameterize_torque(P, v_max, a_max, model, lim, cap, c.arm.damping_n_m_s)
            assert [g.s_ddot_max for g in fast._segs] == [g.s_ddot_max for g in ref._segs]
            assert fast.duration_s == ref.duration_s
        faster += fast.duration_s < time_parameterize(P, v_max, a_max).duration_s
    assert faster > 0
