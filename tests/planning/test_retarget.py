"""Online re-targeting: a quintic shift added to a moving trajectory keeps it continuous and within its limits."""

from __future__ import annotations

import numpy as np

from ttrobot.planning.retarget import Retargeted, retarget
from ttrobot.planning.timing import time_parameterize

V = np.full(6, 10.0)
A = np.full(6, 60.0)


def _base():
    return time_parameterize(np.array([np.zeros(6), np.full(6, 0.5)]), V * 0.9, A / 1.3)


def test_the_shift_is_continuous_and_reaches_the_new_goal() -> None:
    base = _base()
    dq = np.array([0.02, -0.01, 0.0, 0.03, 0.0, -0.02])
    t0 = 0.4 * base.duration_s
    r = retarget(base, t0, dq, V, A)
    assert r is not None
    for k in range(3):  # position, velocity, acceleration equal at the switch (to rounding)
        assert np.allclose(r.sample(t0)[k], base.sample(t0)[k], atol=1e-12)
    assert np.allclose(r.sample(r.duration_s + 1.0)[0], base.q_end + dq, atol=1e-12)
    assert np.allclose(r.q_end, base.q_end + dq)
    ts = np.linspace(0, r.duration_s, 400)
    qd = np.array([r.sample(float(t))[1] for t in ts])
    qdd = np.array([r.sample(float(t))[2] for t in ts])
    # within the limits (1% over allowed: the check samples 24 points and the peak may fall between them)
    assert np.all(np.abs(qd) <= V * 1.01) and np.all(np.abs(qdd) <= A * 1.01)


def test_corrections_compose_on_one_base() -> None:
    base = _base()
    r1 = retarget(base, 0.1, np.full(6, 0.01), V, A)
    assert r1 is not None
    r2 = retarget(r1, 0.15, np.full(6, -0.004), V, A)
    assert isinstance(r2, Retargeted) and r2.base is base and len(r2.T_s) == 2
    assert np.allclose(r2.q_end, base.q_end + 0.006)


def test_a_shift_beyond_the_limits_is_refused() -> None:
    assert retarget(_base(), 0.1, np.full(6, 100.0), V, A, t_max_s=0.3) is None


def test_sample_many_is_sample_at_each_time() -> None:
    """The vectorised tails the corrections check are the trajectory itself (multi-segment base, two shifts)."""
    rng = np.random.default_rng(0)
    for _ in range(10):
        base = time_parameterize(rng.uniform(-1, 1, (int(rng.integers(1, 4)), 6)), np.full(6, 20.0), np.full(6, 50.0))
        traj = Retargeted.of(Retargeted.of(base, 0.1, 0.2, rng.normal(0, 0.01, 6)), 0.15, 0.1, rng.normal(0, 0.01, 6))
        ts = np.r_[-0.1, 0.0, rng.uniform(-0.05, base.duration_s + 0.1, 40), base.duration_s]
        for tr in (base, traj):
            many = tr.sample_many(ts)
            one = [tr.sample(float(t)) for t in ts]
            for i in range(3):  # to rounding: the same arithmetic, vectorised
                assert np.allclose(many[i], np.array([o[i] for o in one]), atol=1e-12)


def test_the_slowest_allowed_shift_is_tried() -> None:
    """Durations grow by 1.3 from the shortest; t_max itself is tried too (the growth used to step over it)."""
    base = _base()
    dq = np.full(6, 0.4)
    t0 = base.duration_s  # at rest: only the shift's own limits
    T_need = float(np.sqrt(5.774 * 0.4 / A[0]))  # its peak acceleration at A
    t_max = T_need * 1.25  # between the first try (T_need) and the next (1.3 x)
    peak = 5.774 * 0.4 / (0.99 * t_max) ** 2  # a model that allows only shifts slower than 0.99 t_max

    def ok(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> bool:
        return bool(np.all(np.abs(qdd) <= peak))

    r = retarget(base, t0, dq, V, A, t_max_s=t_max, torque_ok=ok)
    assert r is not None and abs(float(r.T_s[-1]) - t_max) < 1e-12


def test_a_shift_the_torques_refuse_is_slowed_or_refused() -> None:
    base = _base()
    dq = np.full(6, 0.05)
    fast = retarget(base, base.duration_s, dq, V, A)
    assert fast is not None

    def gentle(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> bool:
        return bool(np.all(np.abs(qdd) <= 2.0))  # a stand-in model: torque in proportion to acceleration

    slow = retarget(base, base.duration_s, dq, V, A, torque_ok=gentle)
    assert slow is not None and slow.T_s[-1] > fast.T_s[-1]
    _, _, qdd = slow.sample_many(base.duration_s + np.linspace(0.0, float(slow.T_s[-1]), 24))
    assert np.all(np.abs(qdd) <= 2.0)
    assert retarget(base, base.duration_s, dq, V, A, t_max_s=0.2, torque_ok=gentle) is None
