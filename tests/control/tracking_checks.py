"""A check both tracker tests make: the compiled law's torques against its numpy reference, bit for bit."""

from __future__ import annotations

import numpy as np

from ttrobot.control.tracking import TimedTrajectory, TrajectoryTracker


def assert_law_is_numpys(trk: TrajectoryTracker, traj: TimedTrajectory, times: np.ndarray, rng: np.random.Generator,
                         qd_std: float, bad_joint: int, bad_value: float) -> None:
    """At each time of ``times`` (the tracker's clock), a reading near or far from ``traj`` (some saturating the
    motors; read-only arrays, as the arm hands them out): ``torque`` gives ``torque_numpy``'s floats bit for bit. Then a
    reading with ``bad_value`` at ``bad_joint`` gives zeros."""
    for t in times:
        q = traj.sample(t - trk.t0_s)[0] + rng.normal(0.0, 0.05, 6) * rng.integers(0, 3)
        qd = rng.normal(0.0, qd_std, 6)
        q.flags.writeable = qd.flags.writeable = False
        a, b = trk.torque(float(t), q, qd), trk.torque_numpy(float(t), q, qd)
        assert a.tobytes() == b.tobytes()
    bad = np.zeros(6)
    bad[bad_joint] = bad_value
    assert np.array_equal(trk.torque(0.1, bad, np.zeros(6)), np.zeros(6))
