"""Our own: the episode loop's quiet tick compiled with numba: the tracker's law on the encoders' reading and the drives'
command, one call (speed: at three of four of the agent's ticks nothing else happens, and in Python that tick was four
calls with their arrays: the reading made into arrays, the law, the command, the bookkeeping between).

:func:`quiet_tick` is :func:`ttrobot.control._tracking_kernel.track` on the compiled physics step's reading (the world's
``out``: each joint's angle and speed from index 16, as ``ArmHandle.state`` reads them) followed by
:func:`ttrobot.sim._bullet_kernel.drive_command` on its torques (zero torques where the law's are not finite, as
``TrajectoryTracker.torque`` answers then): the same floats and the same command as the Python tick. numba's cache does
not follow the calls into those modules: after editing either, clear this package's ``__pycache__`` ``.nbi``/``.nbc``.
"""

from __future__ import annotations

import numba
import numpy as np

from ttrobot.control._tracking_kernel import track
from ttrobot.sim._bullet_kernel import drive_command


@numba.njit(cache=True)
def quiet_tick(t: float, plan: np.ndarray, out: np.ndarray, consts: np.ndarray, ints: np.ndarray, model: np.ndarray,
               scratch: np.ndarray, reading: np.ndarray, tau: np.ndarray, fp: np.ndarray, h: int, body: int,
               dofs: np.ndarray, peak: np.ndarray, top_speed: np.ndarray, on: np.ndarray) -> tuple[bool, int]:  # pragma: no cover (compiled)
    """The tracker's torques ``tau`` (6,) at ``t`` (the trajectory's clock) for the reading in ``out``, then the drives'
    command of them. ``reading`` (2, 6): scratch for the angles and speeds. Returns (the law's torques were finite,
    :func:`drive_command`'s answer: 1 every drive on, 0 one idle, -1 Bullet refused)."""
    q, qd = reading[0], reading[1]
    for i in range(6):
        q[i] = out[16 + 3 * i]
        qd[i] = out[17 + 3 * i]
    ok = track(tau, t, plan, q, qd, consts, ints, model, scratch)
    if not ok:
        for i in range(6):
            tau[i] = 0.0
    return ok, drive_command(fp, h, body, dofs, tau, peak, top_speed, on)


_WARM = [False]


def warm_up() -> None:
    """Load (or compile) :func:`quiet_tick` for the arrays a step hands it (the packed trajectory and the model
    read-only), once per process, without calling it: a call commands a live client's drives."""
    if _WARM[0]:
        return
    _WARM[0] = True
    f8, i8 = numba.types.float64, numba.types.int64

    def arr(dtype: numba.types.Type, ndim: int, readonly: bool = False) -> numba.types.Array:
        return numba.types.Array(dtype, ndim, "C", readonly=readonly)

    quiet_tick.compile((f8, arr(f8, 1, True), arr(f8, 1), arr(f8, 2), arr(i8, 2, True), arr(f8, 1, True), arr(f8, 1),
                        arr(f8, 2), arr(f8, 1), arr(i8, 1), i8, i8, arr(numba.types.int32, 1), arr(f8, 1), arr(f8, 1),
                        arr(f8, 1)))
