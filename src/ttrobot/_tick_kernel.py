"""Our own: the episode loop's quiet ticks and quiet stretches compiled with numba (speed: at three of four of the
agent's ticks nothing happens but its tracker's law, and in Python a tick was four calls with their arrays, a physics
step its world's, runner's and camera's Python around Bullet).

:func:`quiet_tick` is :func:`ttrobot.control._tracking_kernel.track` on the compiled physics step's reading (the world's
``out``: each joint's angle and speed from index 16, as ``ArmHandle.state`` reads them) followed by
:func:`ttrobot.sim._bullet_kernel.drive_command` on its torques (zero torques where the law's are not finite, as
``TrajectoryTracker.torque`` answers then): the same floats and the same command as the Python tick.
:func:`quiet_steps` is a stretch of :func:`ttrobot.sim._bullet_kernel.paper_step` with those ticks and the paper
camera's frames, stopping where Python must see a step (``EpisodeRunner.quiet_steps``). numba's cache does not follow
the calls into those modules: after editing one, clear this package's ``__pycache__`` ``.nbi``/``.nbc``.
"""

from __future__ import annotations

import numba
import numpy as np

from ttrobot.control._tracking_kernel import track
from ttrobot.sim._bullet_kernel import drive_command, paper_step


@numba.njit(cache=True)
def quiet_tick(t: float, plan: np.ndarray, out: np.ndarray, consts: np.ndarray, ints: np.ndarray, model: np.ndarray,
               scratch: np.ndarray, reading: np.ndarray, tau: np.ndarray, fp: np.ndarray, h: int, body: int,
               dofs: np.ndarray, peak: np.ndarray, top_speed: np.ndarray,
               on: np.ndarray) -> tuple[bool, int]:  # pragma: no cover (compiled)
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


STOPS = ("plane_x", "x_net_front", "z_rest", "t_max", "flight_t0", "t_stop", "frame_slack", "t0_camera", "period",
         "latency", "clean_camera", "radius", "near_rest")
"""The order of :func:`quiet_steps`' ``stops`` array."""
RES = ("k", "error", "every", "t_ok", "next_k", "n_taken", "n_contacts", "t_deliver", "records")
"""The order of :func:`quiet_steps`' ``res`` array."""


@numba.njit(cache=True)
def quiet_steps(n_max: int, s0: int, every: int, dt: float, fp: np.ndarray, h: int, ball: int, arm: int,
                joints: np.ndarray, prm: np.ndarray, now: np.ndarray, out: np.ndarray, on: np.ndarray, peaks: np.ndarray,
                watch: np.ndarray, bars: np.ndarray, scratch: np.ndarray, before: np.ndarray, t0: float,
                plan: np.ndarray, consts: np.ndarray, ints: np.ndarray, model: np.ndarray, lscratch: np.ndarray,
                reading: np.ndarray, tau: np.ndarray, dofs: np.ndarray, peak: np.ndarray, top_speed: np.ndarray,
                until: float, listens: bool, next_frame: float, next_k: int, rows: np.ndarray, n_taken: int,
                t_deliver: float, stops: np.ndarray, res: np.ndarray) -> None:  # pragma: no cover (compiled)
    """Up to ``n_max`` physics steps from step ``s0`` (:func:`~ttrobot.sim._bullet_kernel.paper_step`'s, with its
    arguments), while nothing happens that Python must see; the last step made may be one (Python then does its
    records, as after any step).

    At a control tick (every ``every`` steps) a quiet agent's tick is :func:`quiet_tick` (the tracker's law from ``t0``
    on, the drives commanded); the loop stops before a tick that is not quiet (at or after ``until``, or, ``listens``,
    once a camera sample is delivered: the first undelivered one's delivery time ``t_deliver``). After a step it stops
    at a contact point, a joint past a threshold of the limit watch, the ball at the striking plane, below its radius
    or nearly at rest below ``z_rest``, crossing the net's front, at ``t_stop``, at the flight's time limit, and at a
    camera frame unless the camera is the paper's (``clean_camera``: the frame is the ball's centre, kept in ``rows`` (t, x, y, z)
    after the ``n_taken`` there, while there is room). ``before``: the reading of the step before the last.
    ``res`` (:data:`RES`): the steps made, a negative error (Bullet refused: -1..-4 the step, -10 the drives), the
    last tick's drives' answer (-2: no tick), the last tick with finite torques (-1.0: none), the camera's frame count
    and samples kept, the last step's contact points, the next delivery time, and 1.0 when the last step stopped the
    loop (its records are Python's; 0.0: the loop stopped before a tick or after ``n_max`` steps, none to make)."""
    plane_x, x_net, z_rest, t_max, flight_t0, t_stop, slack = stops[0], stops[1], stops[2], stops[3], stops[4], stops[5], stops[6]
    t0c, period, lat, clean, r, slow = stops[7], stops[8], stops[9], stops[10] != 0.0, stops[11], stops[12]
    res[1] = 0.0
    res[2] = -2.0
    res[3] = -1.0
    res[6] = 0.0
    res[8] = 1.0
    k = 0
    while k < n_max:
        s = s0 + k
        if s % every == 0:
            t = s * dt
            if not (t < until and not (listens and t_deliver <= t + 1e-12)):
                res[8] = 0.0
                break
            ok, e = quiet_tick(t - t0, plan, out, consts, ints, model, lscratch, reading, tau, fp, h, arm, dofs, peak,
                               top_speed, on)
            if e < 0:
                res[1] = -10.0
                break
            res[2] = e
            if ok:
                res[3] = t
        for i in range(out.shape[0]):
            before[i] = out[i]
        n = paper_step(fp, h, ball, arm, joints, prm, now, out, on, peaks, watch, bars, scratch)
        k += 1
        if n < 0:
            res[1] = n
            break
        res[6] = n
        t = (s + 1) * dt
        px, pz, bx = out[0], out[2], before[0]
        # the tests of the flight's end (FlightTracker.update) and the runner's, each a little wider than its own
        low = pz < r or (pz < z_rest and abs(out[13]) < slow and abs(out[14]) < slow and abs(out[15]) < slow)
        if n > 0 or out[34] != 0.0 or low or (bx >= plane_x > px) or (bx < x_net <= px) or t >= t_stop \
                or t - flight_t0 >= t_max:
            break
        if t + slack >= next_frame:  # a frame falls due (Camera.observe)
            if not clean or n_taken == rows.shape[0]:
                break
            next_k += 1
            next_frame = t0c + next_k * period
            rows[n_taken, 0] = t
            rows[n_taken, 1] = out[0]
            rows[n_taken, 2] = out[1]
            rows[n_taken, 3] = out[2]
            if t_deliver == np.inf:
                t_deliver = t + lat
            n_taken += 1
    else:
        res[8] = 0.0
    res[0] = k
    res[4] = next_k
    res[5] = n_taken
    res[7] = t_deliver


_WARM = [False]


def warm_up() -> None:
    """Load (or compile) :func:`quiet_tick` and :func:`quiet_steps` for the arrays play hands them (the packed trajectory
    and the model read-only), once per process, without calling them: a call steps a live client."""
    if _WARM[0]:
        return
    _WARM[0] = True
    f8, i8 = numba.types.float64, numba.types.int64

    def arr(dtype: numba.types.Type, ndim: int, readonly: bool = False) -> numba.types.Array:
        return numba.types.Array(dtype, ndim, "C", readonly=readonly)

    i4, b1 = numba.types.int32, numba.types.boolean
    law = (arr(f8, 1, True), arr(f8, 2), arr(i8, 2, True), arr(f8, 1, True), arr(f8, 1), arr(f8, 2), arr(f8, 1))
    quiet_tick.compile((f8, law[0], arr(f8, 1), *law[1:], arr(i8, 1), i8, i8, arr(i4, 1), arr(f8, 1), arr(f8, 1),
                        arr(f8, 1)))
    quiet_steps.compile((i8, i8, i8, f8, arr(i8, 1), i8, i8, i8, arr(i4, 1), arr(f8, 1), arr(f8, 1), arr(f8, 1),
                         arr(f8, 1), arr(f8, 2), arr(f8, 2), arr(f8, 2), arr(f8, 1), arr(f8, 1), f8, *law, arr(i4, 1),
                         arr(f8, 1), arr(f8, 1), f8, b1, f8, i8, arr(f8, 2), i8, f8, arr(f8, 1), arr(f8, 1)))
