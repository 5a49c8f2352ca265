"""The collision model's validity test compiled with numba: one call checks a batch of configurations or a whole motion.

Same geometry and the same numbers as :meth:`ttrobot.planning.collision.ArmCollisionModel.clearance`
(which stays the readable reference; ``tests/planning/test_collision.py`` holds the two equal), but
without numpy's per-call cost: a configuration costs a few microseconds, and each one stops at its
first sphere that comes too close. The arrays it needs are packed once per model (:class:`KernelData`).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np


class KernelData(NamedTuple):
    """The model's geometry as flat arrays (built by ``ArmCollisionModel``)."""

    shoulder: np.ndarray
    """J2 axis point (3,)."""
    lengths: np.ndarray
    """Upper arm and forearm (m), (2,)."""
    centres: np.ndarray
    """Every sphere's centre in its link's frame, (K, 3)."""
    radii: np.ndarray
    """(K,)."""
    link: np.ndarray
    """Each sphere's frame: 0 upper arm (shoulder, R_upper), 1 forearm (elbow, R_fore), 2 paddle (wrist, R_paddle); int64 (K,)."""
    self_mask: np.ndarray
    """Spheres checked against the upper arm's capsule, bool (K,)."""
    box_c: np.ndarray
    """Obstacle boxes' centres (B, 3)."""
    box_h: np.ndarray
    """and half sizes (B, 3)."""
    upper_seg: np.ndarray
    """The upper arm's capsule (z0, z1, radius) along its z, (3,)."""
    fold_phi: np.ndarray
    fold_d: np.ndarray
    wrist_phi: np.ndarray
    wrist_d: np.ndarray
    shifts: np.ndarray
    """Added to the elbow and wrist tables' distances: (step / 2, step / 2 + margin - wrist margin)."""
    parts: np.ndarray
    """Per part of a link (its spheres lie in one frame): (frame, first sphere, end, checked against the upper arm), int64 (P, 4)."""
    part_c: np.ndarray
    """Each part's bounding sphere: centre in its frame (P, 3) ..."""
    part_r: np.ndarray
    """... and radius (P,): a part whose bounding sphere keeps the clearance needs no sphere checked."""


@numba.njit(cache=True, inline="always")
def _sphere_clear(org: np.ndarray, R: np.ndarray, lk: int, lx: float, ly: float, lz: float, r: float, threshold: float,
                  box_c: np.ndarray, box_h: np.ndarray, check_self: bool, s00: float, s01: float, s02: float, u0: float,
                  u1: float, u2: float, t_max: float, upper_r: float) -> bool:  # pragma: no cover (compiled)
    """A sphere (centre ``(lx, ly, lz)`` in frame ``lk``, radius r) keeps ``threshold`` from every box (and the upper arm)."""
    px = org[lk, 0] + (R[lk, 0, 0] * lx + R[lk, 0, 1] * ly + R[lk, 0, 2] * lz)
    py = org[lk, 1] + (R[lk, 1, 0] * lx + R[lk, 1, 1] * ly + R[lk, 1, 2] * lz)
    pz = org[lk, 2] + (R[lk, 2, 0] * lx + R[lk, 2, 1] * ly + R[lk, 2, 2] * lz)
    for b in range(len(box_c)):
        dx = abs(px - box_c[b, 0]) - box_h[b, 0]
        dy = abs(py - box_c[b, 1]) - box_h[b, 1]
        dz = abs(pz - box_c[b, 2]) - box_h[b, 2]
        ox, oy, oz = max(dx, 0.0), max(dy, 0.0), max(dz, 0.0)
        d = math.sqrt(ox * ox + oy * oy + oz * oz) + min(max(max(dx, dy), dz), 0.0)
        if d - r < threshold:
            return False
    if check_self:
        rx, ry, rz = px - s00, py - s01, pz - s02
        t = min(max(rx * u0 + ry * u1 + rz * u2, 0.0), t_max)
        ex, ey, ez = rx - t * u0, ry - t * u1, rz - t * u2
        if math.sqrt(ex * ex + ey * ey + ez * ez) - r - upper_r < threshold:
            return False
    return True


@numba.njit(cache=True)
def _config_valid(q: np.ndarray, threshold: float, shoulder: np.ndarray, lengths: np.ndarray, centres: np.ndarray,
                  radii: np.ndarray, link: np.ndarray, self_mask: np.ndarray, box_c: np.ndarray, box_h: np.ndarray,
                  upper_seg: np.ndarray, fold_phi: np.ndarray, fold_d: np.ndarray, wrist_phi: np.ndarray,
                  wrist_d: np.ndarray, shifts: np.ndarray, parts: np.ndarray, part_c: np.ndarray,
                  part_r: np.ndarray) -> bool:  # pragma: no cover (compiled)
    # the two pairs whose distance is one angle: tabulated
    phi = abs(math.pi - ((math.pi - q[2]) % (2.0 * math.pi)))
    if np.interp(phi, fold_phi, fold_d) + shifts[0] < threshold:
        return False
    h = math.acos(min(1.0, max(-1.0, -math.sin(q[4]))))
    if np.interp(h, wrist_phi, wrist_d) + shifts[1] < threshold:
        return False
    c1, s1 = math.cos(q[0]), math.sin(q[0])
    c2, s2 = math.cos(q[1]), math.sin(q[1])
    a = q[1] + q[2]
    ca, sa = math.cos(a), math.sin(a)
    c4, s4 = math.cos(q[3]), math.sin(q[3])
    c5, s5 = math.cos(q[4]), math.sin(q[4])
    c6, s6 = math.cos(q[5]), math.sin(q[5])
    R = np.empty((3, 3, 3))  # R_upper, R_fore, R_paddle
    R[0, 0, 0], R[0, 0, 1], R[0, 0, 2] = c1 * c2, -s1, c1 * s2
    R[0, 1, 0], R[0, 1, 1], R[0, 1, 2] = s1 * c2, c1, s1 * s2
    R[0, 2, 0], R[0, 2, 1], R[0, 2, 2] = -s2, 0.0, c2
    R[1, 0, 0], R[1, 0, 1], R[1, 0, 2] = c1 * ca, -s1, c1 * sa
    R[1, 1, 0], R[1, 1, 1], R[1, 1, 2] = s1 * ca, c1, s1 * sa
    R[1, 2, 0], R[1, 2, 1], R[1, 2, 2] = -sa, 0.0, ca
    s5s6, s5c6 = s5 * s6, s5 * c6
    M = np.empty((3, 3))
    M[0, 0], M[0, 1], M[0, 2] = c4 * c5, c4 * s5s6 - s4 * c6, c4 * s5c6 + s4 * s6
    M[1, 0], M[1, 1], M[1, 2] = s4 * c5, s4 * s5s6 + c4 * c6, s4 * s5c6 - c4 * s6
    M[2, 0], M[2, 1], M[2, 2] = -s5, c5 * s6, c5 * c6
    for i in range(3):
        for j in range(3):
            R[2, i, j] = R[1, i, 0] * M[0, j] + R[1, i, 1] * M[1, j] + R[1, i, 2] * M[2, j]
    org = np.empty((3, 3))  # origins: shoulder, elbow, wrist
    for i in range(3):
        org[0, i] = shoulder[i]
        org[1, i] = shoulder[i] + lengths[0] * R[0, i, 2]
        org[2, i] = org[1, i] + lengths[1] * R[1, i, 2]
    u0, u1, u2 = R[0, 0, 2], R[0, 1, 2], R[0, 2, 2]  # the upper arm's axis
    s00 = shoulder[0] + upper_seg[0] * u0
    s01 = shoulder[1] + upper_seg[0] * u1
    s02 = shoulder[2] + upper_seg[0] * u2
    t_max = upper_seg[1] - upper_seg[0]
    for part in range(len(parts)):
        lk, k0, k1, selfp = parts[part, 0], parts[part, 1], parts[part, 2], parts[part, 3]
        # broad phase: the part's bounding sphere; if it keeps the clearance, so does every sphere inside it
        if _sphere_clear(org, R, lk, part_c[part, 0], part_c[part, 1], part_c[part, 2], part_r[part], threshold, box_c,
                         box_h, selfp != 0, s00, s01, s02, u0, u1, u2, t_max, upper_seg[2]):
            continue
        for k in range(k0, k1):
            if not _sphere_clear(org, R, lk, centres[k, 0], centres[k, 1], centres[k, 2], radii[k], threshold, box_c,
                                 box_h, self_mask[k], s00, s01, s02, u0, u1, u2, t_max, upper_seg[2]):
                return False
    return True


@numba.njit(cache=True)
def valid_rows(Q: np.ndarray, threshold: float, shoulder: np.ndarray, lengths: np.ndarray, centres: np.ndarray,
               radii: np.ndarray, link: np.ndarray, self_mask: np.ndarray, box_c: np.ndarray, box_h: np.ndarray,
               upper_seg: np.ndarray, fold_phi: np.ndarray, fold_d: np.ndarray, wrist_phi: np.ndarray,
               wrist_d: np.ndarray, shifts: np.ndarray, parts: np.ndarray, part_c: np.ndarray,
               part_r: np.ndarray) -> np.ndarray:  # pragma: no cover (compiled)
    """Bool (N,): each row of Q (N, 6) keeps ``threshold`` of clearance everywhere."""
    out = np.empty(len(Q), dtype=np.bool_)
    for n in range(len(Q)):
        out[n] = _config_valid(Q[n], threshold, shoulder, lengths, centres, radii, link, self_mask, box_c, box_h,
                               upper_seg, fold_phi, fold_d, wrist_phi, wrist_d, shifts, parts, part_c, part_r)
    return out


@numba.njit(cache=True)
def first_invalid(Q: np.ndarray, stride: int, threshold: float, shoulder: np.ndarray, lengths: np.ndarray,
                  centres: np.ndarray, radii: np.ndarray, link: np.ndarray, self_mask: np.ndarray, box_c: np.ndarray,
                  box_h: np.ndarray, upper_seg: np.ndarray, fold_phi: np.ndarray, fold_d: np.ndarray,
                  wrist_phi: np.ndarray, wrist_d: np.ndarray, shifts: np.ndarray, parts: np.ndarray, part_c: np.ndarray,
                  part_r: np.ndarray) -> int:  # pragma: no cover (compiled)
    """-1 if every row of Q is valid, else the index of an invalid one.

    Every ``stride``-th row is checked first (a collision shows up there at a fraction of the cost),
    then the rest; the index returned is the first invalid one found in that order.
    """
    n = len(Q)
    for k in range(0, n, stride):
        if not _config_valid(Q[k], threshold, shoulder, lengths, centres, radii, link, self_mask, box_c, box_h,
                             upper_seg, fold_phi, fold_d, wrist_phi, wrist_d, shifts, parts, part_c, part_r):
            return k
    for k in range(n):
        if stride > 1 and k % stride == 0:
            continue
        if not _config_valid(Q[k], threshold, shoulder, lengths, centres, radii, link, self_mask, box_c, box_h,
                             upper_seg, fold_phi, fold_d, wrist_phi, wrist_d, shifts, parts, part_c, part_r):
            return k
    return -1


@numba.njit(cache=True)
def motion_state(q0: np.ndarray, dq: np.ndarray, n: int, k: int, out: np.ndarray) -> None:  # pragma: no cover (compiled)
    """The straight motion's ``k``-th of ``n + 1`` states into ``out``: ``q0 + s_k dq`` with ``s_k = k (1 / n)``, the last 1
    (numpy's ``linspace(0, 1, n + 1)``: its arange times its step, bit for bit)."""
    s = 1.0 if k == n else k * (1.0 / n)
    for j in range(len(q0)):
        out[j] = q0[j] + s * dq[j]


@numba.njit(cache=True)
def motion_first_invalid(q0: np.ndarray, dq: np.ndarray, n: int, stride: int, threshold: float, shoulder: np.ndarray,
                         lengths: np.ndarray, centres: np.ndarray, radii: np.ndarray, link: np.ndarray,
                         self_mask: np.ndarray, box_c: np.ndarray, box_h: np.ndarray, upper_seg: np.ndarray,
                         fold_phi: np.ndarray, fold_d: np.ndarray, wrist_phi: np.ndarray, wrist_d: np.ndarray,
                         shifts: np.ndarray, parts: np.ndarray, part_c: np.ndarray,
                         part_r: np.ndarray) -> int:  # pragma: no cover (compiled)
    """:func:`first_invalid` over the straight motion's ``n + 1`` states ``q0 + s_k dq``, each made as it is checked
    (no (n + 1, 6) array): ``s_k = k (1 / n)``, the last 1, as ``np.linspace(0, 1, n + 1)`` makes them (the same
    floats: ``ArmCollisionModel.motion_states``' rows), in the same order, so the same index."""
    q = np.empty(6)
    for sweep in range(2 if stride > 1 else 1):
        for k in range(n + 1):
            coarse = k % stride == 0
            if (sweep == 0) != coarse:
                continue
            motion_state(q0, dq, n, k, q)
            if not _config_valid(q, threshold, shoulder, lengths, centres, radii, link, self_mask, box_c, box_h,
                                 upper_seg, fold_phi, fold_d, wrist_phi, wrist_d, shifts, parts, part_c, part_r):
                return k
    return -1
