"""Numpy kinematic model of the arm from ``cfg.arm``: forward kinematics, Jacobian and analytic IK.

We wrote our own instead of using a library because the chain is tiny (six revolute joints, a
spherical wrist) and the planner's collision model needs batched forward kinematics of thousands of
configurations per second; a closed form in numpy is both the fastest and the easiest to check
against PyBullet (``tests/planning/test_kinematics.py`` does, over random configurations).

The chain (see ``sim/urdf.py``), with ``R = Rz(q1) Ry(q2) Ry(q3) Rz(q4) Ry(q5) Rx(q6)``:

* shoulder ``S = base + (0, 0, base_height)``; J1 yaws about world z at the base,
* wrist centre ``W = S + Rz(q1) Ry(q2) (0, 0, L2) + Rz(q1) Ry(q2 + q3) (0, 0, L3)``,
* blade centre ``P = W + paddle_offset * R[:, 0]``; the paddle frame's columns are
  (handle, across the blade, face normal).

Inverse kinematics splits at the wrist centre: J1-J3 place ``W = p - paddle_offset * handle``
(two shoulder and two elbow branches) and J4-J6 give ``Rz(q4) Ry(q5) Rx(q6) = (Rz(q1) Ry(q2 + q3))^T R_d``
(two wrist branches), eight solutions in all; continuous joints are then shifted by whole turns
to the copy nearest the current configuration.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ttrobot.config import ArmConfig
from ttrobot.planning._ik_free_kernel import ALL_COLLIDE, ik_free
from ttrobot.planning._ik_kernel import REASONS, all_finite, fk_errors, ik_candidates

N_JOINTS = 6
# Below this |cos q5| the wrist is at its singularity (J4 and J6 aligned); the split of the
# rotation between them is then arbitrary and we put it all on J6 (q4 = 0).
_WRIST_SINGULAR_COS = 1e-9


def _rz(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1), np.stack([z, z, o], -1)], -2)


def _ry(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([c, z, s], -1), np.stack([z, o, z], -1), np.stack([-s, z, c], -1)], -2)


def pre_strike_rotation(normal: tuple[float, float, float] | np.ndarray, handle: tuple[float, float, float] | np.ndarray) -> np.ndarray:
    """Rotation world<-paddle with the given face normal and handle direction (columns: handle, across, normal).

    The handle is made orthogonal to the normal (Gram-Schmidt); ``across = normal x handle`` keeps the
    frame right-handed. Raises ``ValueError`` if the two are (nearly) parallel.
    """
    n = np.asarray(normal, float)
    n = n / np.linalg.norm(n)
    h = np.asarray(handle, float)
    h = h - n * float(h @ n)
    norm_h = float(np.linalg.norm(h))
    if norm_h < 1e-6:
        raise ValueError(f"pre-strike handle {list(handle)} is parallel to the face normal {list(normal)}")
    h = h / norm_h
    return np.column_stack([h, np.cross(n, h), n])


def offset_rotation(R_base: np.ndarray, yaw_rad: float, tilt_rad: float) -> np.ndarray:
    """``R_base`` turned by an aim offset: ``Rz(yaw) @ R_base @ Rx(tilt)``.

    ``yaw`` turns the whole paddle about the world's vertical (the face looks further left for
    yaw > 0, toward +y); ``tilt`` turns it about its own handle (the paddle frame's first column),
    which tips the face up or down. Both are offsets from any base pre-strike rotation (the
    config's ``[planning] pre_strike_*``, or a forehand/backhand pose), so the aim composes with it.
    """
    cy, sy = math.cos(yaw_rad), math.sin(yaw_rad)
    ct, st = math.cos(tilt_rad), math.sin(tilt_rad)
    Rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    Rx = np.array([[1.0, 0.0, 0.0], [0.0, ct, -st], [0.0, st, ct]])
    return Rz @ np.asarray(R_base, float) @ Rx


@dataclass(frozen=True)
class IKSolution:
    """The IK branch chosen: joint angles and how well FK reproduces the target."""

    q_rad: np.ndarray
    """Joint angles, shape (6,)."""
    position_error_m: float
    orientation_error_rad: float
    n_candidates: int
    """How many branches lay within the joint limits (before the caller's own filter)."""


@dataclass(frozen=True)
class IKUnreachable:
    """No joint configuration puts the paddle at the target pose; ``reason`` says why."""

    reason: str
    """One of ``out_of_reach``, ``too_close``, ``joint_limits``, ``collision``, ``bad_input``."""
    detail: str = ""


@dataclass(frozen=True)
class ArmKinematics:
    """Forward kinematics, Jacobian and analytic inverse kinematics of the arm of ``cfg.arm``.

    All angles in radians, lengths in metres, positions in the world frame.
    """

    base_m: np.ndarray
    base_height_m: float
    upper_arm_m: float
    forearm_m: float
    paddle_offset_m: float
    lower_rad: np.ndarray
    """Joint lower limits, shape (6,), ``-inf`` for continuous joints."""
    upper_rad: np.ndarray
    continuous: np.ndarray = field(repr=False)
    """Boolean mask of continuous joints, shape (6,)."""
    _shoulder: tuple[float, float, float] = field(init=False, repr=False, compare=False)
    _shoulder_arr: np.ndarray = field(init=False, repr=False, compare=False)
    _turn_masks: dict[tuple[int, ...], np.ndarray] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        sh = self.base_m + np.array([0.0, 0.0, self.base_height_m])
        object.__setattr__(self, "_shoulder", (float(sh[0]), float(sh[1]), float(sh[2])))
        object.__setattr__(self, "_shoulder_arr", sh)
        object.__setattr__(self, "_turn_masks", {})
        for name in ("lower_rad", "upper_rad"):
            object.__setattr__(self, name, np.ascontiguousarray(getattr(self, name), dtype=float))
        object.__setattr__(self, "continuous", np.ascontiguousarray(self.continuous, dtype=np.bool_))

    @classmethod
    def from_config(cls, arm: ArmConfig) -> ArmKinematics:
        return cls(
            base_m=np.asarray(arm.base_xyz_m, float),
            base_height_m=arm.base_height_m,
            upper_arm_m=arm.upper_arm_m,
            forearm_m=arm.forearm_m,
            paddle_offset_m=arm.paddle_offset_m,
            lower_rad=arm.lower_rad,
            upper_rad=arm.upper_rad,
            continuous=arm.continuous,
        )

    @property
    def shoulder_m(self) -> np.ndarray:
        """The J2 axis point (fixed in the world), shape (3,)."""
        return self._shoulder_arr.copy()

    # ------------------------------------------------------------------ forward kinematics
    def frames(self, q: np.ndarray) -> dict[str, np.ndarray]:
        """Key points and rotations for configurations ``q`` of shape (..., 6).

        Returns ``shoulder``, ``elbow``, ``wrist``, ``paddle`` (blade centre) positions (..., 3),
        ``R_upper`` (upper arm and elbow link, ..., 3, 3) and ``R_paddle`` (..., 3, 3).
        """
        q = np.asarray(q, float)
        lead = q.shape[:-1]
        Q = q.reshape(-1, 6)
        n = len(Q)
        if n == 1:
            one = self._frames_one(Q[0].tolist())
            return {k: v.reshape(lead + v.shape[1:]) for k, v in one.items()}
        c = np.cos(Q)
        s = np.sin(Q)
        c1, s1, c2, s2 = c[:, 0], s[:, 0], c[:, 1], s[:, 1]
        c4, s4, c5, s5, c6, s6 = c[:, 3], s[:, 3], c[:, 4], s[:, 4], c[:, 5], s[:, 5]
        a = Q[:, 1] + Q[:, 2]
        ca, sa = np.cos(a), np.sin(a)
        # Rz(q1) Ry(q2) and Rz(q1) Ry(q2 + q3), written out (an explicit form is ~5x faster than products)
        R_upper = np.empty((n, 3, 3))
        R_upper[:, 0, 0], R_upper[:, 0, 1], R_upper[:, 0, 2] = c1 * c2, -s1, c1 * s2
        R_upper[:, 1, 0], R_upper[:, 1, 1], R_upper[:, 1, 2] = s1 * c2, c1, s1 * s2
        R_upper[:, 2, 0], R_upper[:, 2, 1], R_upper[:, 2, 2] = -s2, 0.0, c2
        R_fore = np.empty((n, 3, 3))
        R_fore[:, 0, 0], R_fore[:, 0, 1], R_fore[:, 0, 2] = c1 * ca, -s1, c1 * sa
        R_fore[:, 1, 0], R_fore[:, 1, 1], R_fore[:, 1, 2] = s1 * ca, c1, s1 * sa
        R_fore[:, 2, 0], R_fore[:, 2, 1], R_fore[:, 2, 2] = -sa, 0.0, ca
        # the wrist: Rz(q4) Ry(q5) Rx(q6)
        M = np.empty((n, 3, 3))
        s5s6, s5c6 = s5 * s6, s5 * c6
        M[:, 0, 0], M[:, 0, 1], M[:, 0, 2] = c4 * c5, c4 * s5s6 - s4 * c6, c4 * s5c6 + s4 * s6
        M[:, 1, 0], M[:, 1, 1], M[:, 1, 2] = s4 * c5, s4 * s5s6 + c4 * c6, s4 * s5c6 - c4 * s6
        M[:, 2, 0], M[:, 2, 1], M[:, 2, 2] = -s5, c5 * s6, c5 * c6
        R_paddle = R_fore @ M
        sh = np.broadcast_to(self._shoulder_arr, (n, 3))
        elbow = sh + self.upper_arm_m * R_upper[:, :, 2]
        wrist = elbow + self.forearm_m * R_fore[:, :, 2]
        paddle = wrist + self.paddle_offset_m * R_paddle[:, :, 0]
        out = {"shoulder": sh, "elbow": elbow, "wrist": wrist, "paddle": paddle, "R_upper": R_upper,
               "R_fore": R_fore, "R_paddle": R_paddle}
        return {k: v.reshape(lead + v.shape[1:]) for k, v in out.items()}

    def _frames_one(self, q: list[float]) -> dict[str, np.ndarray]:
        """:meth:`frames` of one configuration in plain floats (numpy's per-call cost dominates at n = 1)."""
        c1, s1 = math.cos(q[0]), math.sin(q[0])
        c2, s2 = math.cos(q[1]), math.sin(q[1])
        ca, sa = math.cos(q[1] + q[2]), math.sin(q[1] + q[2])
        c4, s4 = math.cos(q[3]), math.sin(q[3])
        c5, s5 = math.cos(q[4]), math.sin(q[4])
        c6, s6 = math.cos(q[5]), math.sin(q[5])
        Ru = ((c1 * c2, -s1, c1 * s2), (s1 * c2, c1, s1 * s2), (-s2, 0.0, c2))
        Rf = ((c1 * ca, -s1, c1 * sa), (s1 * ca, c1, s1 * sa), (-sa, 0.0, ca))
        s5s6, s5c6 = s5 * s6, s5 * c6
        M = ((c4 * c5, c4 * s5s6 - s4 * c6, c4 * s5c6 + s4 * s6),
             (s4 * c5, s4 * s5s6 + c4 * c6, s4 * s5c6 - c4 * s6),
             (-s5, c5 * s6, c5 * c6))
        Rp = tuple(tuple(Rf[i][0] * M[0][j] + Rf[i][1] * M[1][j] + Rf[i][2] * M[2][j] for j in range(3)) for i in range(3))
        sx, sy, sz = self._shoulder
        L2, L3, Lp = self.upper_arm_m, self.forearm_m, self.paddle_offset_m
        e = (sx + L2 * Ru[0][2], sy + L2 * Ru[1][2], sz + L2 * Ru[2][2])
        w = (e[0] + L3 * Rf[0][2], e[1] + L3 * Rf[1][2], e[2] + L3 * Rf[2][2])
        p = (w[0] + Lp * Rp[0][0], w[1] + Lp * Rp[1][0], w[2] + Lp * Rp[2][0])
        return {"shoulder": np.array([self._shoulder]), "elbow": np.array([e]), "wrist": np.array([w]),
                "paddle": np.array([p]), "R_upper": np.array([Ru]), "R_fore": np.array([Rf]), "R_paddle": np.array([Rp])}

    def fk(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Blade centre (..., 3) and rotation world<-paddle (..., 3, 3), like ``ArmHandle.paddle_pose()``."""
        f = self.frames(q)
        return f["paddle"], f["R_paddle"]

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """Geometric Jacobian of the blade centre, shape (6, 6): rows 0-2 linear (m/rad), 3-5 angular.

        ``[v; w] = J qd`` with ``v`` the blade centre's velocity and ``w`` the paddle's angular
        velocity, both in the world frame.
        """
        q = np.asarray(q, float)
        f = self.frames(q)
        R1 = _rz(q[0])
        R_fore = f["R_fore"]
        R4 = R_fore @ _rz(q[3])
        R5 = R4 @ _ry(q[4])
        axes = np.stack([
            np.array([0.0, 0.0, 1.0]), R1[:, 1], R1[:, 1], R_fore[:, 2], R4[:, 1], R5[:, 0],
        ])
        points = np.stack([self.base_m, f["shoulder"], f["elbow"], f["elbow"], f["wrist"], f["wrist"]])
        p = f["paddle"]
        J = np.zeros((6, 6))
        for i in range(6):
            J[:3, i] = np.cross(axes[i], p - points[i])
            J[3:, i] = axes[i]
        return J

    # ------------------------------------------------------------------ inverse kinematics
    def ik_all(self, p_target: np.ndarray, R_target: np.ndarray) -> tuple[np.ndarray, str]:
        """Every analytic solution for the blade centre at ``p_target`` with rotation ``R_target``.

        Returns ``(Q, reason)``: ``Q`` of shape (k, 6) holds the branches within the joint limits
        (continuous joints wrapped to (-pi, pi]); when ``k == 0``, ``reason`` says why
        (``out_of_reach``, ``too_close`` or ``joint_limits``).
        """
        p = np.asarray(p_target, float)
        R = np.asarray(R_target, float)
        # plain floats: eight branches of scalar trigonometry are several times faster than numpy here
        Rl = R.tolist()
        sh = self.shoulder_m
        lp = self.paddle_offset_m
        dx = float(p[0]) - lp * Rl[0][0] - float(sh[0])
        dy = float(p[1]) - lp * Rl[1][0] - float(sh[1])
        dz = float(p[2]) - lp * Rl[2][0] - float(sh[2])
        L2, L3 = self.upper_arm_m, self.forearm_m
        r_xy = math.hypot(dx, dy)
        c3 = (r_xy * r_xy + dz * dz - L2 * L2 - L3 * L3) / (2 * L2 * L3)
        # A hair of slack lets a target exactly at full stretch (or full fold) be solved.
        if c3 > 1.0 + 1e-12:
            return np.zeros((0, 6)), "out_of_reach"
        if c3 < -1.0 - 1e-12:
            return np.zeros((0, 6)), "too_close"
        c3 = min(1.0, max(-1.0, c3))
        q1_front = math.atan2(dy, dx) if r_xy > 1e-12 else 0.0
        cols = [(Rl[0][j], Rl[1][j], Rl[2][j]) for j in range(3)]
        sols = []
        for q1, r in ((q1_front, r_xy), (q1_front + math.pi, -r_xy)):
            c1, s1 = math.cos(q1), math.sin(q1)
            for q3 in (math.acos(c3), -math.acos(c3)):
                q2 = math.atan2(r, dz) - math.atan2(L3 * math.sin(q3), L2 + L3 * math.cos(q3))
                ca, sa = math.cos(q2 + q3), math.sin(q2 + q3)
                # rows of (Rz(q1) Ry(q2 + q3))^T; M = R03^T R = Rz(q4) Ry(q5) Rx(q6)
                r0 = (c1 * ca, s1 * ca, -sa)
                r1 = (-s1, c1, 0.0)
                r2 = (c1 * sa, s1 * sa, ca)

                def m(row: tuple[float, float, float], j: int) -> float:
                    col = cols[j]
                    return row[0] * col[0] + row[1] * col[1] + row[2] * col[2]

                m00, m10, m20 = m(r0, 0), m(r1, 0), m(r2, 0)
                cb = math.hypot(m00, m10)
                b = math.atan2(-m20, cb)
                if cb < _WRIST_SINGULAR_COS:
                    # J4 and J6 aligned: put the whole rotation on J6 with q4 = 0
                    wrist = [(0.0, b, math.atan2(-m(r1, 2), m(r1, 1)))]
                else:
                    a = math.atan2(m10, m00)
                    c = math.atan2(m(r2, 1), m(r2, 2))
                    wrist = [(a, b, c), (a + math.pi, math.pi - b, c + math.pi)]
                for q4, q5, q6 in wrist:
                    sols.append([q1, q2, q3, q4, q5, q6])
        Q = self._wrap(np.array(sols))
        ok = np.all((Q >= self.lower_rad - 1e-9) & (Q <= self.upper_rad + 1e-9), axis=1)
        if not np.any(ok):
            return np.zeros((0, 6)), "joint_limits"
        return Q[ok], ""

    def _wrap(self, Q: np.ndarray) -> np.ndarray:
        """Wrap every joint angle to (-pi, pi] (a limited joint's limits lie inside it)."""
        return np.pi - np.mod(np.pi - Q, 2 * np.pi)

    def nearest_copy(self, Q: np.ndarray, q_ref: np.ndarray, same_turn: tuple[int, ...] = ()) -> np.ndarray:
        """Shift continuous joints of each row of ``Q`` by whole turns to lie nearest ``q_ref``.

        Joints listed in ``same_turn`` (0-based) are instead put in the same turn as ``q_ref``
        (the same ``[-pi, pi) + 2 pi k``), so that reaching them never turns the joint through +-pi.
        """
        Q = np.array(Q, float, copy=True)
        qr = np.asarray(q_ref, float)
        diff = Q - qr
        shift = np.where(self.continuous, np.round(diff / (2 * np.pi)) * 2 * np.pi, 0.0)
        for j in same_turn:
            if self.continuous[j]:
                turn = np.floor((qr[j] + np.pi) / (2 * np.pi))
                shift[..., j] = (np.floor((Q[..., j] + np.pi) / (2 * np.pi)) - turn) * 2 * np.pi
        return Q - shift

    def ik(
        self,
        p_target: np.ndarray,
        R_target: np.ndarray,
        q_ref: np.ndarray,
        *,
        accept: Callable[[np.ndarray], np.ndarray] | None = None,
        weights: np.ndarray | None = None,
        same_turn: tuple[int, ...] = (),
    ) -> IKSolution | IKUnreachable:
        """The IK solution nearest ``q_ref`` (weighted joint distance), or why there is none.

        Args:
            p_target: blade centre (m), shape (3,).
            R_target: rotation world<-paddle, shape (3, 3).
            q_ref: the current configuration; continuous joints of the answer are the copies nearest it.
            accept: optional ``callable(Q (k, 6)) -> bool mask (k,)`` (e.g. a collision check);
                branches it refuses are skipped, and ``collision`` is the reason when none is left.
            weights: per-joint weights of the distance (default: all ones).
            same_turn: continuous joints (0-based) kept in ``q_ref``'s turn, see :meth:`nearest_copy`.
        Never raises on bad input: a non-finite target gives ``IKUnreachable("bad_input")``.
        """
        got = _ik_inputs(p_target, R_target, q_ref)
        if isinstance(got, IKUnreachable):
            return got
        p, R, qr = got
        # ik_all then nearest_copy, compiled (the same numbers: tests/planning/test_kinematics.py)
        Q, code = ik_candidates(p, R, qr, self._shoulder_arr, self.paddle_offset_m, self.upper_arm_m, self.forearm_m,
                                _WRIST_SINGULAR_COS, self.lower_rad, self.upper_rad, self.continuous,
                                self._same_turn_mask(same_turn))
        if len(Q) == 0:
            reason = REASONS[code]
            return IKUnreachable(reason, _reason_text(reason, p))
        n_cand = len(Q)
        if accept is not None:
            mask = np.asarray(accept(Q), dtype=bool)
            if not mask.any():
                return _all_collide(n_cand, p)
            if not mask.all():
                Q = Q[mask]
        if len(Q) == 1:
            q = Q[0]
        else:  # the weighted squared distance (weights 1: the squares themselves, the same floats)
            d = Q - qr
            cost = (d * d if weights is None else np.asarray(weights, float) * d ** 2).sum(axis=1)
            q = Q[int(cost.argmin())]
        e_p, e_r = fk_errors(q, p, R, self._shoulder_arr, self.upper_arm_m, self.forearm_m, self.paddle_offset_m)
        return IKSolution(q, float(e_p), float(e_r), n_cand)

    def ik_in_scene(self, p_target: np.ndarray, R_target: np.ndarray, q_ref: np.ndarray, scene: tuple[Any, ...], *,
                    same_turn: tuple[int, ...] = ()) -> IKSolution | IKUnreachable:
        """:meth:`ik` with a collision model's check as ``accept`` (``scene``: its ``scene_args``, the threshold and its
        kernel's arrays), in one compiled call (:func:`ttrobot.planning._ik_free_kernel.ik_free`): the same answer."""
        got = _ik_inputs(p_target, R_target, q_ref)
        if isinstance(got, IKUnreachable):
            return got
        p, R, qr = got
        q, n_cand, code, e_p, e_r = ik_free(p, R, qr, self._shoulder_arr, self.paddle_offset_m, self.upper_arm_m,
                                            self.forearm_m, _WRIST_SINGULAR_COS, self.lower_rad, self.upper_rad,
                                            self.continuous, self._same_turn_mask(same_turn), *scene)
        if code == ALL_COLLIDE:
            return _all_collide(n_cand, p)
        if code != 0:
            reason = REASONS[code]
            return IKUnreachable(reason, _reason_text(reason, p))
        return IKSolution(q, e_p, e_r, n_cand)

    def _same_turn_mask(self, same_turn: tuple[int, ...]) -> np.ndarray:
        mask = self._turn_masks.get(same_turn)
        if mask is None:
            mask = np.zeros(N_JOINTS, dtype=np.bool_)
            mask[list(same_turn)] = True
            self._turn_masks[same_turn] = mask
        return mask


def _ik_inputs(p_target: np.ndarray, R_target: np.ndarray,
               q_ref: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray] | IKUnreachable:
    """The IK's inputs as fresh C-contiguous, writeable float copies (the kernels are compiled for one array type: a
    read-only or strided input would make numba compile another, seconds inside the control loop), or why not."""
    p = np.array(p_target, dtype=float)
    R = np.array(R_target, dtype=float)
    qr = np.array(q_ref, dtype=float)
    if p.shape != (3,) or R.shape != (3, 3) or qr.shape != (6,) or not all_finite(p, R, qr):
        return IKUnreachable("bad_input", f"target {p!r} / rotation / q_ref must be finite of shapes (3,), (3,3), (6,)")
    return p, R, qr


def rotation_angle(Ra: np.ndarray, Rb: np.ndarray) -> float:
    """Angle (rad) of the rotation taking ``Rb`` to ``Ra``."""
    c = (np.trace(np.asarray(Ra).T @ np.asarray(Rb)) - 1.0) / 2.0
    return float(np.arccos(np.clip(c, -1.0, 1.0)))


def _all_collide(n_cand: int, p: np.ndarray) -> IKUnreachable:
    """The refusal when every IK branch collides (:meth:`ArmKinematics.ik`'s ``accept``, or the planning scene's)."""
    return IKUnreachable("collision", f"all {n_cand} IK branches for {np.round(p, 3).tolist()} collide")


def _reason_text(reason: str, p: np.ndarray) -> str:
    where = np.round(p, 3).tolist()
    return {
        "out_of_reach": f"blade centre {where} puts the wrist beyond the arm's full stretch",
        "too_close": f"blade centre {where} puts the wrist closer to the shoulder than the folded arm reaches",
        "joint_limits": f"every IK branch for {where} needs J5 or J6 beyond its range",
    }.get(reason, reason)
