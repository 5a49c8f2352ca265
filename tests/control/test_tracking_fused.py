"""The tracker's fused law (one compiled call a tick): the packed trajectories sample as their Python ``sample`` does,
and the law with the arm's compiled model gives the numpy reference's torques."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from tests.control.tracking_checks import assert_law_is_numpys
from ttrobot.config import Config, load_config
from ttrobot.control.tracking import TrajectoryTracker
from ttrobot.planning._timing_kernel import sample_packed
from ttrobot.planning.dynamics import ChainModel
from ttrobot.planning.retarget import Retargeted
from ttrobot.planning.timing import Trajectory, packed_trajectory, time_parameterize
from ttrobot.sim.world import World


@pytest.fixture(scope="module")
def armed() -> Iterator[tuple[Config, World]]:
    c = load_config()
    with World(c, with_arm=True) as w:
        yield c, w


def _trajectories() -> list[Trajectory | Retargeted]:
    rng = np.random.default_rng(11)
    q0 = rng.normal(0.0, 0.5, 6)
    path = np.array([q0, q0 + rng.normal(0.0, 0.3, 6), q0 + rng.normal(0.0, 0.3, 6), q0 + rng.normal(0.0, 0.3, 6)])
    long = time_parameterize(path, np.full(6, 3.0), np.full(6, 20.0))  # three segments
    one = time_parameterize(path[:2], np.full(6, 3.0), np.full(6, 20.0))
    shifted = Retargeted.of(long, 0.1, 0.15, rng.normal(0.0, 0.02, 6))
    return [long, one, time_parameterize(path[:1], np.full(6, 3.0), np.full(6, 20.0)), shifted,
            Retargeted.of(shifted, 0.2, 0.1, rng.normal(0.0, 0.02, 6))]


def _sampled(plan: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    out = np.zeros(6), np.zeros(6), np.zeros(6)
    sample_packed(plan, t, *out)
    return out


def test_a_packed_trajectory_samples_as_its_sample() -> None:
    """Before, inside each segment (coast or not) and after: the very floats of ``sample`` (one shift too; two
    shifts to rounding, numpy summing them in BLAS's order); a hold is its pose."""
    for traj in _trajectories():
        plan = traj.packed
        assert plan is not None and not plan.flags.writeable
        shifts = int(plan[1])
        for t in np.concatenate([[-0.1, 0.0, traj.duration_s, traj.duration_s + 1.0],
                                 np.linspace(0.0, traj.duration_s, 97)]):
            got, want = _sampled(plan, float(t)), traj.sample(float(t))
            for g, x in zip(got, want):
                if shifts < 2:
                    assert g.tobytes() == np.asarray(x, float).tobytes()
                else:
                    np.testing.assert_allclose(g, x, rtol=0.0, atol=1e-12)
    q = np.linspace(-1.0, 1.0, 6)
    hold = _sampled(packed_trajectory(q, q, 0.0), 0.3)
    assert hold[0].tobytes() == q.tobytes() and not hold[1].any() and not hold[2].any()


class _Plain:
    """A trajectory with no packed form (the law samples it in Python)."""

    def __init__(self, traj: Trajectory) -> None:
        self.traj, self.duration_s = traj, traj.duration_s

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.traj.sample(t)


def test_the_fused_law_gives_the_numpy_laws_torques(armed: tuple[Config, World]) -> None:
    """``from_config`` on an arm handle's ``inverse_dynamics`` takes the arm's compiled model; its one-call law gives
    ``torque_numpy``'s torques (on the same model) bit for bit, near and far (saturating), packed or not; a non-finite
    reading gives zeros."""
    cfg, w = armed
    arm = w.arm
    assert arm is not None
    rng = np.random.default_rng(3)
    trajs = _trajectories()
    for traj in [*trajs[:4], _Plain(trajs[0])]:  # (not two shifts: their sample is numpy's sum, to rounding)
        trk = TrajectoryTracker.from_config(cfg, traj, arm.inverse_dynamics, t0_s=0.05)
        assert isinstance(trk._model, ChainModel)
        assert_law_is_numpys(trk, traj, np.linspace(0.0, traj.duration_s + 0.2, 120), rng, 1.0, 4, np.inf)
    # and the compiled model is Bullet's to rounding: the law's torques are the Bullet model's law's
    plain = TrajectoryTracker.from_config(cfg, trajs[0], arm.inverse_dynamics)
    plain._model = None
    fused = TrajectoryTracker.from_config(cfg, trajs[0], arm.inverse_dynamics)
    for t in np.linspace(0.0, trajs[0].duration_s, 40):
        q, qd = trajs[0].sample(t)[0] + 0.01, np.full(6, 0.3)
        np.testing.assert_allclose(fused.torque(float(t), q, qd), plain.torque(float(t), q, qd), rtol=0, atol=1e-11)
