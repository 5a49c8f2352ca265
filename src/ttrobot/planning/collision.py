"""Geometric collision model of the arm for the planner: spheres on the links against boxes, in numpy.

The planner checks thousands of configurations per plan; PyBullet's ``getClosestPoints`` costs
25-55 microseconds per configuration and goes through a simulator client, while this model checks
a whole batch of configurations in one vectorised call and touches no simulator at all (the
planning scene of the design). ``tests/planning/test_collision.py`` validates it against the
PyBullet scene (``sim/planning_scene.py``) over random configurations.

The model mirrors the collision shapes of the URDF (``sim/urdf.py``): the upper arm and forearm
capsules, the paddle's handle box and blade disc, each covered by spheres whose radii are
inflated so that their union contains the shape. Obstacles are axis-aligned boxes: the table top
and the pedestal (the net and the floor too, where the arm can reach them; with the paper's
geometry it cannot). Self-collision pairs are the ones that can touch: the paddle against the
upper arm (spheres against the capsule), and the forearm against the upper arm, whose distance
depends on the elbow angle alone and is tabulated exactly (a folded elbow), and the handle
against the forearm, which depends on J5 alone and is tabulated the same way (J5 folds the
handle back toward the elbow for q5 > 0; the handle meets the forearm first, at q5 = 0.45 rad
with the default arm, long before the blade could). A broad phase first tests each link's bounding sphere,
from a cut-down forward kinematics, and computes the spheres only of links it cannot clear.

Motions are checked conservatively: a bound on how far any sphere can move per unit of joint
motion (each joint's lever arm) sets the spacing of the checked configurations so that no sphere
moves more than ``step_m`` between two of them, and every checked configuration (states and
samples of motions alike) must keep ``margin + step_m / 2`` of clearance; along a motion that
passes, every point of the arm therefore keeps at least ``margin``, not only at the samples.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ttrobot.config import ArmConfig, Config
from ttrobot.planning._collision_kernel import KernelData, first_invalid, motion_first_invalid, valid_rows
from ttrobot.planning.kinematics import ArmKinematics
from ttrobot.planning.timing import linspace

# Spacing of the spheres along a capsule, as a fraction of its radius: the union of spheres of
# radius sqrt(r^2 + (s/2)^2) spaced s apart along the axis contains the capsule.
_CAPSULE_SPACING_PER_RADIUS = 1.0
# The blade disc is covered by a centre sphere and rings of spheres; see _disc_spheres.
_DISC_RINGS = ((0.0, 1), (0.45, 8), (0.82, 14))
# A long motion is first checked at every this-many-th configuration: a collision shows up there
# at a fraction of the cost, and only a motion that passes is checked in full.
_COARSE_STRIDE = 6
# ...if it has more configurations than this (for fewer, the extra call costs more than it saves).
_COARSE_MIN_STATES = 48
# The handle's box begins 3 cm from the wrist, so with the handle square to the forearm it is only
# 1 cm from the forearm's end by design: this pair, exact in q5, keeps 3 mm (q5 <= 0.33 rad).
WRIST_MARGIN_M = 0.003
# Resolution of the elbow's fold table (see ArmCollisionModel._fold_clearance).
_FOLD_TABLE_POINTS = 2001


@dataclass(frozen=True)
class Box:
    """An axis-aligned box obstacle."""

    name: str
    center_m: np.ndarray
    half_m: np.ndarray


class _Link:
    """One rigid link's spheres in its own frame, with bounding spheres for the broad phase."""

    def __init__(self, name: str, origin: str, rotation: str, centres: np.ndarray, radii: np.ndarray,
                 self_mask: np.ndarray) -> None:
        self.name, self.origin, self.rotation = name, origin, rotation
        self.centres, self.radii, self.self_mask = centres, radii, self_mask
        self.bound_box_c, self.bound_box_r = _bound(centres, radii)


def _bound(c: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A sphere (centre (1, 3), radius (1,)) containing the spheres c (k, 3), r (k,)."""
    if len(c) == 0:
        return np.zeros((1, 3)), np.zeros(1)
    mid = 0.5 * (c.min(axis=0) + c.max(axis=0))
    return mid[None, :], np.array([float(np.max(np.linalg.norm(c - mid, axis=1) + r))])


def _place(f: dict[str, np.ndarray], lk: _Link, local: np.ndarray) -> np.ndarray:
    """World positions (N, 3, k) of points ``local`` (k, 3) of link ``lk``."""
    return f[lk.origin][:, :, None] + np.matmul(f[lk.rotation], local.T)


def _capsule_spheres(z0: float, z1: float, r: float) -> tuple[np.ndarray, np.ndarray]:
    """Spheres along the local z axis from z0 to z1 (capsule segment) covering a capsule of radius r."""
    spacing = _CAPSULE_SPACING_PER_RADIUS * r
    n = max(2, int(np.ceil((z1 - z0) / spacing)) + 1)
    z = np.linspace(z0, z1, n)
    s = (z1 - z0) / (n - 1)
    centres = np.column_stack([np.zeros(n), np.zeros(n), z])
    return centres, np.full(n, np.sqrt(r * r + (s / 2) ** 2))


def _disc_spheres(x_c: float, R: float, T: float) -> tuple[np.ndarray, np.ndarray]:
    """Spheres in the paddle frame covering a disc of radius R, thickness T, centred at (x_c, 0, 0), normal z.

    Rings at fractions of R; the sphere radius is the covering radius of the disc by the ring
    centres (measured on a fine grid of the disc) plus half the thickness.
    """
    pts = []
    for frac, n in _DISC_RINGS:
        for k in range(n):
            a = 2 * np.pi * k / n + (np.pi / n if frac > 0.5 else 0.0)
            pts.append((frac * R * np.cos(a), frac * R * np.sin(a)))
    c2 = np.array(pts)
    g = np.linspace(-R, R, 121)
    gx, gy = np.meshgrid(g, g)
    inside = gx**2 + gy**2 <= R * R
    grid = np.column_stack([gx[inside], gy[inside]])
    # the rim too: the grid alone can miss the outermost sliver
    rim = np.linspace(0, 2 * np.pi, 721)
    grid = np.vstack([grid, R * np.column_stack([np.cos(rim), np.sin(rim)])])
    d = np.min(np.linalg.norm(grid[:, None, :] - c2[None, :, :], axis=2), axis=1)
    # a cell of the grid is 2R/120 wide: add it so that points between grid nodes are covered too
    r_cover = float(d.max()) + 2 * R / 120
    r_s = float(np.hypot(r_cover, T / 2))
    centres = np.column_stack([x_c + c2[:, 0], c2[:, 1], np.zeros(len(c2))])
    return centres, np.full(len(c2), r_s)


class ArmCollisionModel:
    """Spheres of the arm's links against the world's boxes and against each other.

    Args:
        cfg: the config (arm geometry, table, net, pedestal, floor).
        margin_m: clearance every sphere must keep (``cfg.planning.collision_margin_m``).
        step_m: largest displacement of any point of the arm between two checked configurations
            of a motion (``cfg.planning.collision_step_m``).
    """

    def __init__(self, cfg: Config, margin_m: float, step_m: float) -> None:
        a = cfg.arm
        self.kin = ArmKinematics.from_config(a)
        self.margin_m = float(margin_m)
        self.step_m = float(step_m)
        r = a.link_radius_m
        # shapes as in sim/urdf.py: upper arm capsule over [0, L2], forearm over [0.04, L3]
        self._upper_c, self._upper_r = _capsule_spheres(r, a.upper_arm_m - r, r)
        fore = _forearm_capsule(a)
        self._fore_c, self._fore_r = _capsule_spheres(*fore)
        # The forearm against the upper arm depends on the elbow angle alone (J4 rolls the forearm
        # capsule about its own axis): their exact capsule-capsule distance is tabulated over
        # |q3| in [0, pi] instead of checking spheres.
        self._fold_phi = np.linspace(0.0, np.pi, _FOLD_TABLE_POINTS)
        self._fold_d = _capsule_fold_distance(self._fold_phi, (r, a.upper_arm_m - r, r),
                                              fore, a.upper_arm_m)
        Lp, R, T = a.paddle_offset_m, a.blade_radius_m, a.blade_thickness_m
        hx0, hx1, half_yz = _handle_capsule(a)
        # a capsule on the handle's axis with the box's half-diagonal as radius contains the box
        hc, hr = _capsule_spheres(hx0, max(hx1, hx0 + 1e-3), half_yz)
        # The handle against the forearm depends on q5 alone (at its worst over J6): tabulated over
        # the angle between the handle and the forearm's axis, once per arm (wrist_fold_table).
        self._wrist_phi, self._wrist_d = wrist_fold_table(a)
        hc = hc[:, [2, 1, 0]]  # along the paddle's x
        dc, dr = _disc_spheres(Lp, R, T)
        self._pad_c = np.vstack([hc, dc])
        self._pad_r = np.concatenate([hr, dr])
        # upper arm capsule as a segment, for the self-collision checks
        self._upper_seg = (r, a.upper_arm_m - r, r)
        # only obstacles the arm can reach at all are checked (the floor and the net lie beyond it)
        reach = a.upper_arm_m + a.forearm_m + Lp + R + 0.05
        self.boxes = [b for b in _world_boxes(cfg) if _box_distance(b, self.kin.shoulder_m) < reach]
        self._box_c = np.array([b.center_m for b in self.boxes])[:, None, :, None]  # (boxes, 1, 3, 1)
        self._box_h = np.array([b.half_m for b in self.boxes])[:, None, :, None]
        self._all_r = np.concatenate([self._upper_r, self._fore_r, self._pad_r])
        # per link: (origin key, rotation key, local centres, radii, mask of spheres checked
        # against the upper arm) and the bounding spheres of the broad phase
        self._links = [
            _Link("upper_arm", "shoulder", "R_upper", self._upper_c, self._upper_r, np.zeros(len(self._upper_r), bool)),
            _Link("forearm", "elbow", "R_fore", self._fore_c, self._fore_r, np.zeros(len(self._fore_r), bool)),
            # the paddle as two parts, so that the broad phase can pass the handle while the blade works near the table
            _Link("handle", "wrist", "R_paddle", hc, hr, np.ones(len(hr), bool)),
            _Link("blade", "wrist", "R_paddle", dc, dr, np.ones(len(dr), bool)),
        ]
        self._bound_box_c = np.concatenate([lk.bound_box_c for lk in self._links])  # (L, 3)
        # each bounding centre lies on its link's axis: z for the arm tubes, x (the handle) for the paddle
        axes = (2, 2, 0, 0)
        if [lk.name for lk in self._links] != ["upper_arm", "forearm", "handle", "blade"] or any(
            abs(c[k]) > 1e-9 for c, ax in zip(self._bound_box_c, axes) for k in range(3) if k != ax
        ):
            raise ValueError("the broad phase expects the bounding centres of upper arm, forearm, handle, blade on their axes")
        self._axis_offset = [float(c[ax]) for c, ax in zip(self._bound_box_c, axes)]
        self._shoulder = self.kin.shoulder_m
        self._L2, self._L3 = a.upper_arm_m, a.forearm_m
        self._bound_box_r = np.concatenate([lk.bound_box_r for lk in self._links])
        # links checked against the upper arm do so with all their spheres: one bounding sphere serves both
        self._self_links = np.array([i for i, lk in enumerate(self._links) if lk.self_mask.any()])
        if not all(self._links[i].self_mask.all() for i in self._self_links):
            raise ValueError("a link checked against the upper arm must be checked with all its spheres")
        frame_of = {("shoulder", "R_upper"): 0, ("elbow", "R_fore"): 1, ("wrist", "R_paddle"): 2}
        self._kernel = KernelData(
            shoulder=np.asarray(self.kin.shoulder_m, float), lengths=np.array([a.upper_arm_m, a.forearm_m]),
            centres=np.ascontiguousarray(np.vstack([lk.centres for lk in self._links]), dtype=float),
            radii=np.concatenate([lk.radii for lk in self._links]).astype(float),
            link=np.concatenate([np.full(len(lk.radii), frame_of[(lk.origin, lk.rotation)], np.int64) for lk in self._links]),
            self_mask=np.concatenate([lk.self_mask for lk in self._links]),
            box_c=np.array([b.center_m for b in self.boxes], float), box_h=np.array([b.half_m for b in self.boxes], float),
            upper_seg=np.array(self._upper_seg, float), fold_phi=self._fold_phi, fold_d=self._fold_d,
            wrist_phi=np.asarray(self._wrist_phi), wrist_d=np.asarray(self._wrist_d),
            shifts=np.array([self.step_m / 2, self.step_m / 2 + self.margin_m - WRIST_MARGIN_M]),
            parts=_parts_table([(frame_of[(lk.origin, lk.rotation)], len(lk.radii), bool(lk.self_mask.any()))
                                for lk in self._links]),
            part_c=np.vstack([lk.bound_box_c for lk in self._links]).astype(float),
            part_r=np.concatenate([lk.bound_box_r for lk in self._links]).astype(float),
        )
        # lever arms: the farthest any sphere surface lies from each joint's axis, over all
        # configurations (bounded by the distance to the axis point along the chain)
        reach_wrist_pad = Lp + R
        self.lever_m = np.array([
            a.upper_arm_m + a.forearm_m + reach_wrist_pad,  # J1: from the vertical axis through the base
            a.upper_arm_m + a.forearm_m + reach_wrist_pad,  # J2: from the shoulder
            a.forearm_m + reach_wrist_pad,  # J3: from the elbow
            reach_wrist_pad,  # J4: about the forearm axis, the paddle only
            reach_wrist_pad,
            reach_wrist_pad,
        ])
        self._lever = self.lever_m.tolist()
        # load (or compile) the compiled checks now, not inside the first plan's time
        self.valid(np.zeros((1, 6)))
        self.states_valid(np.zeros((2, 6)))
        self.motion_check(np.zeros(6), np.full(6, 0.1))

    def spheres(self, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World centres (N, k, 3) and radii (k,) of every sphere for configurations Q (N, 6)."""
        f = self.kin.frames(np.atleast_2d(np.asarray(Q, float)))
        P = np.concatenate([_place(f, lk, lk.centres) for lk in self._links], axis=2)
        return P.transpose(0, 2, 1), self._all_r

    def _box_clearance(self, P: np.ndarray, r: np.ndarray) -> np.ndarray:
        """Clearance (signed centre-to-box distance - radius) of each sphere P (N, 3, k) from the nearest box, (N, k)."""
        # All boxes at once on a leading axis, and the reductions over the three coordinates
        # written out: numpy's reduce over such short axes costs more than the arithmetic.
        d = np.abs(P[None] - self._box_c) - self._box_h  # (boxes, N, 3, k)
        dx, dy, dz = d[:, :, 0], d[:, :, 1], d[:, :, 2]
        ox, oy, oz = np.maximum(dx, 0.0), np.maximum(dy, 0.0), np.maximum(dz, 0.0)
        dist = np.sqrt(ox * ox + oy * oy + oz * oz) + np.minimum(np.maximum(np.maximum(dx, dy), dz), 0.0)
        best = dist[0] if len(dist) == 1 else np.minimum(dist[0], dist[1]) if len(dist) == 2 else dist.min(axis=0)
        return best - r

    def _self_clearance(self, f: dict[str, np.ndarray], P: np.ndarray, r: np.ndarray) -> np.ndarray:
        """Clearance of each sphere P (N, 3, k) from the upper arm's capsule, (N, k)."""
        return self._upper_clearance(f["R_upper"][:, :, 2], P, r)

    def _upper_clearance(self, u: np.ndarray, P: np.ndarray, r: np.ndarray) -> np.ndarray:
        """Clearance of spheres P (N, 3, k) from the upper arm's capsule along the unit vectors u (N, 3)."""
        s0 = self._shoulder + self._upper_seg[0] * u
        rx, ry, rz = P[:, 0] - s0[:, 0:1], P[:, 1] - s0[:, 1:2], P[:, 2] - s0[:, 2:3]
        ux, uy, uz = u[:, 0:1], u[:, 1:2], u[:, 2:3]
        t = np.clip(rx * ux + ry * uy + rz * uz, 0.0, self._upper_seg[1] - self._upper_seg[0])
        px, py, pz = rx - t * ux, ry - t * uy, rz - t * uz
        return np.sqrt(px * px + py * py + pz * pz) - r - self._upper_seg[2]

    def _fold_clearance(self, q3: np.ndarray) -> np.ndarray:
        """The elbow pair's clearance, on the same scale as the others' (N,).

        Their relative motion is one angle, so a motion is checked exactly by its samples and this
        pair needs only the margin, not the motion step's extra ``step_m / 2`` (at a right-angled
        elbow the two capsules are only 2 cm apart by design): the table's distance is shifted by
        that half step so that comparing with :attr:`threshold_m` asks for ``margin_m``.
        """
        phi = np.abs(np.pi - np.mod(np.pi - q3, 2 * np.pi))
        return np.interp(phi, self._fold_phi, self._fold_d) + self.step_m / 2

    def _wrist_clearance(self, q5: np.ndarray) -> np.ndarray:
        """The handle-forearm pair's clearance (N,), exact in q5 like :meth:`_fold_clearance`.

        Compared with :attr:`threshold_m` it asks for :data:`WRIST_MARGIN_M`, not ``margin_m``.
        """
        return np.interp(_handle_angle(q5), self._wrist_phi, self._wrist_d) + self.step_m / 2 + self.margin_m - WRIST_MARGIN_M

    def clearance(self, Q: np.ndarray, threshold_m: float | None = None) -> np.ndarray:
        """Smallest signed clearance (m) of any sphere pair that can touch, for each row of Q (N,).

        Negative means the covering spheres overlap (so a collision may exist). With
        ``threshold_m`` a broad phase (for batches) skips every link whose bounding sphere
        already clears it; the answer is then exact only where it is below the threshold,
        which is all a check needs.
        """
        Q = np.atleast_2d(np.asarray(Q, float))
        links = self._links
        worst = np.minimum(self._fold_clearance(Q[:, 2]), self._wrist_clearance(Q[:, 4]))
        if threshold_m is not None:
            coarse = self._broad_phase(Q)
            far = coarse.min(axis=0) >= threshold_m
            if far.any():
                worst = np.minimum(worst, coarse[:, far].min(axis=1))
            if far.all():
                return worst
            links = [lk for lk, skip in zip(links, far) if not skip]
        f = self.kin.frames(Q)
        P = np.concatenate([_place(f, lk, lk.centres) for lk in links], axis=2)
        r = np.concatenate([lk.radii for lk in links])
        mask = np.concatenate([lk.self_mask for lk in links])
        worst = np.minimum(worst, self._box_clearance(P, r).min(axis=1))
        if mask.any():
            worst = np.minimum(worst, self._self_clearance(f, P[:, :, mask], r[mask]).min(axis=1))
        return worst

    def _broad_phase(self, Q: np.ndarray) -> np.ndarray:
        """Clearance of each link's bounding sphere (N, links), from a cut-down forward kinematics.

        Every bounding sphere's centre lies on its link's axis (the upper arm's and forearm's z,
        the paddle's handle), so only those three directions are needed, not whole rotations.
        """
        c, s = np.cos(Q), np.sin(Q)
        c1, s1, c2, s2 = c[:, 0:1], s[:, 0:1], c[:, 1:2], s[:, 1:2]
        a = Q[:, 1:2] + Q[:, 2:3]
        ca, sa = np.cos(a), np.sin(a)
        z = np.zeros_like(c1)
        u = np.hstack([c1 * s2, s1 * s2, c2])  # upper arm axis (N, 3)
        fz = np.hstack([c1 * sa, s1 * sa, ca])  # forearm axis
        fx = np.hstack([c1 * ca, s1 * ca, -sa])
        fy = np.hstack([-s1, c1, z])
        # the handle: the paddle frame's x = R_fore (Rz(q4) Ry(q5) e_x)
        c5 = c[:, 4:5]
        h = fx * (c[:, 3:4] * c5) + fy * (s[:, 3:4] * c5) - fz * s[:, 4:5]
        elbow = self._shoulder + self._L2 * u
        wrist = elbow + self._L3 * fz
        o = self._axis_offset
        B = np.stack([self._shoulder + o[0] * u, elbow + o[1] * fz, wrist + o[2] * h, wrist + o[3] * h], axis=2)  # (N, 3, L)
        coarse = self._box_clearance(B, self._bound_box_r)
        sl = self._self_links
        coarse[:, sl] = np.minimum(coarse[:, sl], self._upper_clearance(u, B[:, :, sl], self._bound_box_r[sl]))
        return coarse

    @property
    def threshold_m(self) -> float:
        """The clearance a checked configuration needs: the margin plus half the motion step."""
        return self.margin_m + self.step_m / 2

    def valid(self, Q: np.ndarray) -> np.ndarray:
        """Boolean mask (N,): each configuration keeps :attr:`threshold_m` of clearance everywhere (compiled)."""
        return valid_rows(_rows(Q), self.threshold_m, *self._kernel)

    @property
    def scene_args(self) -> tuple[Any, ...]:
        """The compiled check's arguments (:attr:`threshold_m`, then the kernel's arrays), for a kernel that checks
        inside (:meth:`ttrobot.planning.kinematics.ArmKinematics.ik_in_scene`)."""
        return (self.threshold_m, *self._kernel)

    def valid_reference(self, Q: np.ndarray) -> np.ndarray:
        """:meth:`valid` through the numpy :meth:`clearance` (the readable reference the compiled test must equal)."""
        return self.clearance(Q, self.threshold_m) >= self.threshold_m

    def motion_states(self, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
        """The configurations checked along the straight joint-space motion q0 -> q1 (both ends included)."""
        a = np.asarray(q0, float)
        dq = np.asarray(q1, float) - a
        s = linspace(0.0, 1.0, self._motion_steps(dq) + 1)
        return a[None, :] + s[:, None] * dq[None, :]

    def _motion_steps(self, dq: np.ndarray) -> int:
        """How many steps the motion ``dq`` is checked in (its states: one more)."""
        travel = 0.0  # sum(lever_m * |dq|) in floats: numpy's six-term sum is this left-to-right one, bit for bit
        for lever, d in zip(self._lever, dq.tolist()):
            travel += lever * abs(d)
        return max(1, math.ceil(travel / self.step_m))

    def motion_check(self, q0: np.ndarray, q1: np.ndarray) -> tuple[int, bool]:
        """:meth:`motion_valid` with the count of :meth:`motion_states` (what it checks), each state made inside the
        compiled check (:func:`ttrobot.planning._collision_kernel.motion_first_invalid`: the same states, the same
        answer): ``(states, valid)``."""
        a = np.array(q0, dtype=np.float64)  # a fresh writeable copy (a read-only one would compile another kernel)
        dq = np.array(q1, dtype=np.float64) - a
        n = self._motion_steps(dq)
        stride = _COARSE_STRIDE if n + 1 > _COARSE_MIN_STATES else 1
        return n + 1, bool(motion_first_invalid(a, dq, n, stride, self.threshold_m, *self._kernel) < 0)

    def motion_valid(self, q0: np.ndarray, q1: np.ndarray) -> bool:
        """The straight joint-space motion q0 -> q1 is collision-free all along (see the module docstring)."""
        return self.states_valid(self.motion_states(q0, q1))

    def states_valid(self, Q: np.ndarray) -> bool:
        """All configurations Q (N, 6) are valid; a coarse pass over every few first finds most collisions cheaply."""
        Q = _rows(Q)
        stride = _COARSE_STRIDE if len(Q) > _COARSE_MIN_STATES else 1
        return bool(first_invalid(Q, stride, self.threshold_m, *self._kernel) < 0)

    def valid_fraction(self, Q: np.ndarray) -> float:
        """For the samples Q (N, 6) of one straight motion: 1.0 if all are valid, else the share of the
        motion before the last valid sample ahead of the first invalid one (0 if the first is invalid)."""
        Q = np.ascontiguousarray(np.atleast_2d(np.asarray(Q, float)))
        first_bad = int(first_invalid(Q, 1, self.threshold_m, *self._kernel))
        if first_bad < 0:
            return 1.0
        return max(first_bad - 1, 0) / max(len(Q) - 1, 1)

    def path_valid(self, path: np.ndarray) -> bool:
        """Every segment of a piecewise-linear path (M, 6) is collision-free."""
        P = np.asarray(path, float)
        states = [self.motion_states(P[i], P[i + 1]) for i in range(len(P) - 1)] or [P]
        return self.states_valid(np.vstack(states))


def _rows(Q: np.ndarray) -> np.ndarray:
    """``Q`` as the kernels take it: a C-contiguous float (N, 6) array (itself when it is one: the checks' usual case)."""
    if type(Q) is np.ndarray and Q.ndim == 2 and Q.dtype == np.float64 and Q.flags.c_contiguous:
        return Q
    return np.ascontiguousarray(np.atleast_2d(np.asarray(Q, float)))


def _parts_table(parts: list[tuple[int, int, bool]]) -> np.ndarray:
    """(frame, first sphere, end, checked against the upper arm) per part, from (frame, sphere count, self) in order."""
    rows, k = [], 0
    for frame, n, self_check in parts:
        rows.append((frame, k, k + n, int(self_check)))
        k += n
    return np.array(rows, dtype=np.int64)


def _segment_distance(p0: np.ndarray, p1: np.ndarray, q0: np.ndarray, q1: np.ndarray) -> float:
    """Closest distance between segments p0-p1 and q0-q1 (3-D), by dense sampling of one and projection on the other."""
    s = np.linspace(0.0, 1.0, 401)[:, None]
    pts = p0 + s * (p1 - p0)
    d = q1 - q0
    t = np.clip(((pts - q0) @ d) / float(d @ d), 0.0, 1.0)[:, None]
    return float(np.min(np.linalg.norm(pts - (q0 + t * d), axis=1)))


def _capsule_fold_distance(phi: np.ndarray, upper: tuple[float, float, float], fore: tuple[float, float, float],
                           upper_len: float) -> np.ndarray:
    """Surface distance between the upper arm and forearm capsules for each elbow angle |q3| in ``phi``.

    Capsules are (z0, z1, radius) along their link's z; the forearm's frame sits at the elbow,
    ``upper_len`` along the upper arm, rotated by q3 about y.
    """
    u0 = np.array([0.0, 0.0, upper[0]])
    u1 = np.array([0.0, 0.0, upper[1]])
    elbow = np.array([0.0, 0.0, upper_len])
    out = np.empty(len(phi))
    for i, a in enumerate(phi):
        axis = np.array([np.sin(a), 0.0, np.cos(a)])
        out[i] = _segment_distance(elbow + fore[0] * axis, elbow + fore[1] * axis, u0, u1) - upper[2] - fore[2]
    return out


def _handle_capsule(a: ArmConfig) -> tuple[float, float, float]:
    """The handle's collision box (``sim/urdf.py``) as a capsule (x0, x1, radius) along the paddle's x that contains it."""
    handle_len = max(a.paddle_offset_m - a.blade_radius_m, 0.01)
    return 0.03, handle_len, float(np.hypot(0.025 / 2, 0.02 / 2))


def _forearm_capsule(a: ArmConfig) -> tuple[float, float, float]:
    """The forearm's collision capsule (z0, z1, radius) along its z, past the elbow's housing."""
    rf, housing = 0.8 * a.link_radius_m, 0.08
    return housing / 2 + rf, a.forearm_m - rf, rf


def _handle_angle(q5: np.ndarray) -> np.ndarray:
    """Angle between the handle and the forearm's axis at J5 angle ``q5`` (the handle's z in the forearm's frame is -sin q5)."""
    return np.arccos(np.clip(-np.sin(q5), -1.0, 1.0))


@functools.lru_cache(maxsize=8)
def wrist_fold_table(a: ArmConfig) -> tuple[np.ndarray, np.ndarray]:
    """Distance (m) between the forearm's capsule and the handle's box, at its worst over J6, over
    angles between the handle and the forearm's axis: ``(phi, d)``, phi in [0, pi] (0: the handle
    continues the forearm; pi: folded back onto it). Computed once per arm (read-only arrays).

    J6 turns the box about the handle's axis, so the box is replaced by the cylinder it sweeps
    (radius: its half-diagonal; flat ends, not a capsule's round ones, which would touch the forearm's
    end already at q5 = 0), sampled every few millimetres on its surface.
    """
    fz0, fz1, fr = _forearm_capsule(a)
    hx0, hx1, hr = _handle_capsule(a)
    x = np.linspace(hx0, max(hx1, hx0 + 1e-3), 15)
    ang = np.linspace(0.0, 2 * np.pi, 32, endpoint=False)
    side = [(xi, hr * np.cos(t), hr * np.sin(t)) for xi in x for t in ang]
    ends = [(xe, f * hr * np.cos(t), f * hr * np.sin(t)) for xe in (x[0], x[-1]) for f in (0.25, 0.5, 0.75) for t in ang]
    pts = np.array(side + ends + [(x[0], 0.0, 0.0), (x[-1], 0.0, 0.0)])  # (k, 3) in the handle's frame: x along it
    phi = np.linspace(0.0, np.pi, _FOLD_TABLE_POINTS)
    out = np.empty(len(phi))
    for i, p in enumerate(phi):
        # the handle frame in the forearm's: x at angle p from the forearm's z, y shared (the J5 axis)
        c, s_ = np.cos(p), np.sin(p)
        P = np.column_stack([pts[:, 0] * s_ + pts[:, 2] * c, pts[:, 1], a.forearm_m + pts[:, 0] * c - pts[:, 2] * s_])
        t = np.clip(P[:, 2], fz0, fz1)
        out[i] = float(np.min(np.sqrt(P[:, 0] ** 2 + P[:, 1] ** 2 + (P[:, 2] - t) ** 2))) - fr
    phi.setflags(write=False)
    out.setflags(write=False)
    return phi, out


@functools.lru_cache(maxsize=8)
def wrist_fold_limit_rad(a: ArmConfig, margin_m: float) -> float:
    """The largest q5 (rad, to 1 mrad) at which the handle keeps ``margin_m`` from the forearm (J5 folds it back for q5 > 0).

    The hitting controller ends J5's swing range there (``control/hitting.py``); 0 if even q5 = 0 is too close.
    """
    q5 = np.linspace(0.0, np.pi / 2, 1571)
    ok = np.interp(_handle_angle(q5), *wrist_fold_table(a)) >= margin_m
    # the clearance falls as the handle folds: the first q5 that is too close ends the range
    first_bad = int(np.argmin(ok)) if not ok.all() else len(q5)
    return float(q5[first_bad - 1]) if first_bad > 0 else 0.0


def _box_distance(b: Box, p: np.ndarray) -> float:
    return float(np.linalg.norm(np.maximum(np.abs(p - b.center_m) - b.half_m, 0.0)))


def _world_boxes(cfg: Config) -> list[Box]:
    """The static obstacles of ``sim/world.py`` as axis-aligned boxes."""
    t, n, a = cfg.table, cfg.net, cfg.arm
    boxes = [
        Box("table", np.array([t.length_m / 2, t.width_m / 2, -t.thickness_m / 2]),
            np.array([t.length_m / 2, t.width_m / 2, t.thickness_m / 2])),
    ]
    if n.enabled:
        boxes.append(Box("net", np.array([t.length_m / 2, t.width_m / 2, n.height_m / 2]),
                         np.array([n.thickness_m / 2, t.width_m / 2 + n.overhang_m, n.height_m / 2])))
    ped_h = a.base_xyz_m[2] + t.height_m
    boxes.append(Box("pedestal", np.array([a.base_xyz_m[0], a.base_xyz_m[1], a.base_xyz_m[2] - ped_h / 2]),
                     np.array([a.pedestal_size_m / 2, a.pedestal_size_m / 2, ped_h / 2])))
    # the floor as a slab under everything the arm can reach
    big = 10.0
    boxes.append(Box("floor", np.array([0.0, 0.0, -t.height_m - big / 2]), np.array([big, big, big / 2])))
    return boxes
