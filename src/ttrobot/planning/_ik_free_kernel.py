"""Our own compiled IK in the planning scene: the analytic branches, the collision check and the nearest free branch in
one call (the contact-ready planner's IK: three compiled calls and a dozen numpy calls between them before).

The same steps and floats as :meth:`ttrobot.planning.kinematics.ArmKinematics.ik` with the collision model's check as
its ``accept``: :func:`ttrobot.planning._ik_kernel.ik_candidates`, each branch through
:func:`ttrobot.planning._collision_kernel._config_valid` (``ArmCollisionModel.valid``'s test), the free branch nearest
``q_ref`` by the squared joint distance summed left to right (numpy's six-term sum; the first of equals, as
``argmin``), then :func:`ttrobot.planning._ik_kernel.fk_errors` (``tests/planning/test_kinematics.py`` holds the two
alike).
"""

from __future__ import annotations

import numba
import numpy as np

from ttrobot.planning._collision_kernel import _config_valid
from ttrobot.planning._ik_kernel import fk_errors, ik_candidates

ALL_COLLIDE = -1
"""The code when branches exist but every one collides."""


@numba.njit(cache=True)
def ik_free(p: np.ndarray, R: np.ndarray, q_ref: np.ndarray, shoulder: np.ndarray, lp: float, L2: float, L3: float,
            wrist_singular_cos: float, lower: np.ndarray, upper: np.ndarray, continuous: np.ndarray,
            same_turn: np.ndarray, threshold: float, c_shoulder: np.ndarray, lengths: np.ndarray, centres: np.ndarray,
            radii: np.ndarray, link: np.ndarray, self_mask: np.ndarray, box_c: np.ndarray, box_h: np.ndarray,
            upper_seg: np.ndarray, fold_phi: np.ndarray, fold_d: np.ndarray, wrist_phi: np.ndarray, wrist_d: np.ndarray,
            shifts: np.ndarray, parts: np.ndarray, part_c: np.ndarray,
            part_r: np.ndarray) -> tuple[np.ndarray, int, int, float, float]:  # pragma: no cover (compiled)
    """``(q, branches within the limits, code, position error, orientation error)``: code 0 with the nearest free branch
    ``q``; ``ik_candidates``' reason code when no branch is within the limits, :data:`ALL_COLLIDE` when all collide."""
    Q, code = ik_candidates(p, R, q_ref, shoulder, lp, L2, L3, wrist_singular_cos, lower, upper, continuous, same_turn)
    n = len(Q)
    q = np.zeros(6)
    if n == 0:
        return q, 0, code, 0.0, 0.0
    best, best_c = -1, 0.0
    for i in range(n):
        if not _config_valid(Q[i], threshold, c_shoulder, lengths, centres, radii, link, self_mask, box_c, box_h,
                             upper_seg, fold_phi, fold_d, wrist_phi, wrist_d, shifts, parts, part_c, part_r):
            continue
        c = 0.0
        for j in range(6):
            d = Q[i, j] - q_ref[j]
            c += d * d
        if best < 0 or c < best_c:
            best, best_c = i, c
    if best < 0:
        return q, n, ALL_COLLIDE, 0.0, 0.0
    for j in range(6):
        q[j] = Q[best, j]
    e_p, e_r = fk_errors(q, p, R, shoulder, L2, L3, lp)
    return q, n, 0, e_p, e_r
