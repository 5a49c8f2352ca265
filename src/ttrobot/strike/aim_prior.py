"""The aim planner's physics prior: where a strike sends the ball, from the ball reflected off the moving paddle.

The aim planner's learned landing model (:mod:`ttrobot.strike.aim`) needs hundreds of strikes to
learn the map (ball, action) -> landing from scratch, and over the whole window (balls of 4-8 m/s
crossing anywhere in it, both hands) it had not learnt it from 400 (30 cm held out). This prior
computes the same map from what is known of the strike, for a batch of actions at once (numpy):

1. **the ball** meets the plane x = a at p_s with the incoming velocity ``v_in`` (the world's own flight
   model, :class:`ttrobot.physics.shooting.FlightModel`, flown from the first camera sample and v0);
   near the plane it moves as ``b(t) = p_s + v_in (t - t_s)`` (gravity added to its velocity);
2. **the paddle** waits at the contact-ready pose: IK of the blade centre at p_s with the action's rotation
   (``offset_rotation(R_base, yaw, tilt)``), the branch nearest ``[agent] ready_q_rad`` (the planner's own
   choice, collisions aside); the hitting controller starts J4-J6 at ``t_s - strike_lead_s`` and they
   reach their commanded speeds at a constant acceleration ``alpha`` (fitted, below);
3. **contact** is the time the ball's centre comes within ``r + thickness / 2`` of the moving face's plane
   (Newton's method from the time it would reach the face at rest); the paddle's velocity there is the
   joints' twist at the contact point;
4. **the reflection** keeps the tangential relative velocity (less a fitted share ``k_t``, friction) and
   reverses the normal one times the restitution ``e`` (fitted);
5. **the flight** to the table is the paper's law in closed form (gravity and linear drag; the lab's
   quadratic drag and Magnus are left to the learned residual): the landing (x, y) on z = r and the height
   at the net's front plane.

The four constants (``alpha`` of J4 and of J5-J6, ``e``, ``k_t``) are fitted by least squares to the
strike data's landings at training (:func:`fit_constants`) and kept on the model's card. The landing
model then learns only what this leaves out (the residual), which takes far fewer strikes and
extrapolates with the physics. We wrote our own instead of simulating (PyBullet) because a decision
scores ~800 actions in a few milliseconds.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np

from ttrobot.config import Config
from ttrobot.physics.shooting import FlightModel
from ttrobot.planning.kinematics import ArmKinematics
from ttrobot.strike._prior_kernel import _SCAN, held_pose, prior_batch

PRIOR_OUTPUTS: tuple[str, ...] = ("prior_pL_x_m", "prior_pL_y_m", "prior_z_net_m")
"""What the prior gives per action: the landing (x, y) and the height at the net's front plane."""
CONSTANTS: tuple[str, ...] = ("alpha4_rad_s2", "alpha56_rad_s2", "restitution", "friction")
DEFAULT_CONSTANTS: tuple[float, ...] = (1500.0, 800.0, 0.75, 0.8)
"""Starting values of the fit: J4's ~1500 rad/s^2 (control/hitting.py), the paddle's restitution and friction (config)."""
_NEWTON = 3
"""Newton steps on the contact time (measured on make run's 878 strikes: the prior's landing error the same as with a
search on a 24-point grid of times, 12.7 cm median, at a sixth of the cost)."""


_NO_Q = np.zeros((1, 6))
"""The compiled batch's placeholder when the contact-ready poses are to be found by IK."""


def _c(x: np.ndarray) -> np.ndarray:
    """A C-contiguous, writeable float64 array (so the compiled batch never compiles another signature in play)."""
    a = np.asarray(x, dtype=np.float64)
    return a if a.flags.c_contiguous and a.flags.writeable else np.array(a, dtype=np.float64, order="C")


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise a x b of (n, 3) arrays (numpy's ``cross`` costs several times more at these sizes)."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[:, 0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    out[:, 1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    out[:, 2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return out


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1] + a[:, 2] * b[:, 2]


@dataclass(frozen=True)
class StrikePrior:
    """The prior for one world (config) and a set of fitted constants."""

    kin: ArmKinematics
    R_base: np.ndarray
    """The forehand's base pre-strike rotation (a backhand is planned as the forehand it mirrors)."""
    q_ref: np.ndarray
    lead_s: float
    gap_m: float
    """Ball centre to the face's plane at contact: r + blade thickness / 2."""
    g: float
    k_lin: float
    r: float
    x_net_front: float
    kappa: float = 1.0
    """The slip is cut at most by this share's inverse: 1 (to zero) where Bullet brakes the spin, 2.5 where the ball can roll."""
    constants: tuple[float, ...] = DEFAULT_CONSTANTS
    blade_z_min_m: float = -np.inf
    blade_drop_m: float = 0.0
    """The rule's blade centre waits this much lower still (the swing lifts it about as much by the contact)."""
    """The rule's blade centre stays at least this high (the strike window's floor: below it the arm met the table)."""
    advance_s: float = -1.0
    """Where the blade waits (:func:`blade_point`): at p_s when < 0 (the paper's); else where the ball meets its face,
    this long before t_s (``[strike] whole_table_contact_advance_s`` under the whole-table launcher)."""

    @classmethod
    def from_config(cls, cfg: Config, constants: tuple[float, ...] | None = None) -> StrikePrior:
        from ttrobot.physics.forces import BallAero
        from ttrobot.planning.hands import Hand, hand_rotation

        aero = BallAero.from_config(cfg)
        return cls(ArmKinematics.from_config(cfg.arm), hand_rotation(cfg, Hand.FOREHAND), np.asarray(cfg.agent.ready_q_rad, float),
                   cfg.control.strike_lead_s, cfg.ball.radius_m + cfg.arm.blade_thickness_m / 2, aero.g_m_s2, aero.k_lin_1_s,
                   cfg.ball.radius_m, cfg.table.length_m / 2 - cfg.ball.radius_m - cfg.net.thickness_m / 2,
                   kappa=1.0 if cfg.ball.rolling_friction * cfg.arm.paddle_lateral_friction > 0.0 else 2.5,
                   constants=DEFAULT_CONSTANTS if constants is None else tuple(float(c) for c in constants),
                   blade_z_min_m=cfg.strike_window.z_min_m, blade_drop_m=cfg.strike.whole_table_contact_drop_m,
                   advance_s=contact_advance_s(cfg))

    # ------------------------------------------------------------------ the contact-ready pose, batched
    def rotations(self, yaw: np.ndarray, tilt: np.ndarray) -> np.ndarray:
        """``Rz(yaw) R_base Rx(tilt)`` for arrays of offsets, shape (n, 3, 3)."""
        cy, sy, ct, st = np.cos(yaw), np.sin(yaw), np.cos(tilt), np.sin(tilt)
        n = len(yaw)
        Rz = np.zeros((n, 3, 3))
        Rz[:, 0, 0], Rz[:, 0, 1], Rz[:, 1, 0], Rz[:, 1, 1], Rz[:, 2, 2] = cy, -sy, sy, cy, 1.0
        Rx = np.zeros((n, 3, 3))
        Rx[:, 0, 0], Rx[:, 1, 1], Rx[:, 1, 2], Rx[:, 2, 1], Rx[:, 2, 2] = 1.0, ct, -st, st, ct
        return Rz @ self.R_base @ Rx

    def _rotation(self, offset: np.ndarray) -> np.ndarray:
        """:meth:`rotations` of one offset (yaw, tilt) (3, 3), its floats in 6 numpy calls instead of ~20 (numpy's
        cos and sin of the pair, the same two 3x3 products; a test holds it to :meth:`rotations`)."""
        c, s = np.cos(offset), np.sin(offset)
        Rz = np.array([[c[0], -s[0], 0.0], [s[0], c[0], 0.0], [0.0, 0.0, 1.0]])
        Rx = np.array([[1.0, 0.0, 0.0], [0.0, c[1], -s[1]], [0.0, s[1], c[1]]])
        return Rz @ self.R_base @ Rx

    def ik(self, p: np.ndarray, R: np.ndarray) -> np.ndarray:
        """The IK branch nearest ``q_ref`` within the joint limits for the blade at ``p`` ((3,) or (n, 3)) with rotations R (n, 3, 3):
        (n, 6); NaN rows where there is none (the same closed form as :meth:`ArmKinematics.ik_all`, batched)."""
        k = self.kin
        n = len(R)
        W = np.atleast_2d(p) - k.paddle_offset_m * R[:, :, 0] - k.shoulder_m[None, :]
        dx, dy, dz = W[:, 0], W[:, 1], W[:, 2]
        L2, L3 = k.upper_arm_m, k.forearm_m
        r_xy = np.hypot(dx, dy)
        c3 = (r_xy ** 2 + dz ** 2 - L2 * L2 - L3 * L3) / (2 * L2 * L3)
        reach = np.abs(c3) <= 1.0 + 1e-12
        c3 = np.clip(c3, -1.0, 1.0)
        q1f = np.arctan2(dy, dx)
        Q = np.empty((n, 8, 6))
        R00, R10, R20, R01, R11, R21, R02, R12, R22 = (R[:, i, j] for j in range(3) for i in range(3))
        col = 0
        for q1, rr in ((q1f, r_xy), (q1f + np.pi, -r_xy)):
            c1, s1 = np.cos(q1), np.sin(q1)
            for q3 in (np.arccos(c3), -np.arccos(c3)):
                q2 = np.arctan2(rr, dz) - np.arctan2(L3 * np.sin(q3), L2 + L3 * np.cos(q3))
                ca, sa = np.cos(q2 + q3), np.sin(q2 + q3)
                # the entries of M = (Rz(q1) Ry(q2 + q3))^T R = Rz(q4) Ry(q5) Rx(q6) that the wrist needs
                m00 = c1 * ca * R00 + s1 * ca * R10 - sa * R20
                m10 = -s1 * R00 + c1 * R10
                c1sa, s1sa = c1 * sa, s1 * sa
                m20 = c1sa * R00 + s1sa * R10 + ca * R20
                m21 = c1sa * R01 + s1sa * R11 + ca * R21
                m22 = c1sa * R02 + s1sa * R12 + ca * R22
                a = np.arctan2(m10, m00)
                b = np.arctan2(-m20, np.hypot(m00, m10))
                c = np.arctan2(m21, m22)
                for q4, q5, q6 in ((a, b, c), (a + np.pi, np.pi - b, c + np.pi)):
                    Q[:, col, 0], Q[:, col, 1], Q[:, col, 2], Q[:, col, 3], Q[:, col, 4], Q[:, col, 5] = q1, q2, q3, q4, q5, q6
                    col += 1
        Q = np.pi - np.mod(np.pi - Q, 2 * np.pi)
        diff = Q - self.q_ref
        shift = np.where(k.continuous, np.round(diff / (2 * np.pi)) * 2 * np.pi, 0.0)
        Q = Q - shift
        ok = np.all((Q >= k.lower_rad - 1e-9) & (Q <= k.upper_rad + 1e-9), axis=2) & reach[:, None]
        cost = np.where(ok, np.sum((Q - self.q_ref) ** 2, axis=2), np.inf)
        i = np.argmin(cost, axis=1)
        out = Q[np.arange(n), i]
        out[~np.isfinite(cost[np.arange(n), i])] = np.nan
        return out

    def ik_one(self, p: np.ndarray, R: np.ndarray) -> np.ndarray:
        """:meth:`ik` for one pose (6,) through the arm's scalar closed form (several times faster for one)."""
        Q, _ = self.kin.ik_all(p, R)
        if len(Q) == 0:
            return np.full(6, np.nan)
        Q = self.kin.nearest_copy(Q, self.q_ref)
        return np.asarray(Q[int(np.argmin(np.sum((Q - self.q_ref) ** 2, axis=1)))], float)

    # ------------------------------------------------------------------ the strike
    def __call__(self, v_in: np.ndarray, p_s: np.ndarray, A: np.ndarray, q_cr: np.ndarray | None = None) -> np.ndarray:
        """The prior (n, 3: landing x, y, height at the net) for one ball (``v_in`` (3,) at ``p_s`` (3,)) and actions
        ``A`` (n, 5: yaw, tilt, omega4..6); ``q_cr`` (n, 6): the contact-ready poses if known (else IK)."""
        return self.batch(np.asarray(v_in, float).reshape(1, 3), np.asarray(p_s, float).reshape(1, 3), A, q_cr)

    def batch(self, v_in: np.ndarray, p_s: np.ndarray, A: np.ndarray, q_cr: np.ndarray | None = None,
              constants: tuple[float, ...] | np.ndarray | None = None, advance_s: np.ndarray | None = None) -> np.ndarray:
        """:meth:`__call__` with one ball per row (n, 3 each; or (1, 3): the same ball for every row): the training rows.
        ``advance_s`` (n,) or (1,): each row's blade rule (:func:`blade_point`; NaN or < 0: at p_s); None: this prior's.

        Compiled (:func:`ttrobot.strike._prior_kernel.prior_batch`); :meth:`batch_numpy` is the same in numpy."""
        a4, a56, e, kt = self._constants if constants is None else (float(c) for c in constants)
        A = _c(A)
        n = len(A)
        v, p = _c(np.atleast_2d(v_in)), _c(np.atleast_2d(p_s))
        adv = self._own_advance if advance_s is None else self._advance(advance_s)
        has_q = q_cr is not None or self._orientation_held(p, A)
        if q_cr is None and has_q:  # stage C: the orientation is held (one IK for all)
            q_cr = self._held(v[0], p[0], A, float(adv[0]))[None, :]
        Q = _c(np.atleast_2d(q_cr)) if q_cr is not None else _NO_Q
        if any(len(x) not in (1, n) for x in (v, p, Q, adv)) or A.shape[1:] != (5,):
            raise ValueError(f"the prior's rows: v_in {v.shape}, p_s {p.shape}, q_cr {Q.shape} must have 1 or {n} rows, A (n, 5)")
        kernel: Any = prior_batch  # (numba's dispatcher is typed for its own arguments, not a star of them)
        return kernel(v, p, A, Q, has_q, *self._kernel_tail((a4, a56, e, kt), adv))[:n]

    def one_ball(self, v_in: np.ndarray, p_s: np.ndarray, A: np.ndarray, q_cr: np.ndarray | None = None) -> np.ndarray:
        """:meth:`__call__` for the search's batches, the same kernel and floats without :meth:`batch`'s checks and
        conversions (~5 us of Python a batch, ~10 a decision's): ``v_in``, ``p_s`` (1, 3) and ``A`` (n, 5) C-contiguous
        writeable float64 (one ball, this prior's constants and blade rule), ``q_cr`` None or (1, 6)."""
        if q_cr is None and self._orientation_held(p_s, A):  # (batch's rule: rows that hold row 0's orientation)
            q_cr = self._held(v_in[0], p_s[0], A, float(self._own_advance[0]))[None, :]
        kernel: Any = prior_batch
        return kernel(v_in, p_s, A, _NO_Q if q_cr is None else q_cr, q_cr is not None, *self._search_args)[:len(A)]

    @cached_property
    def _search_args(self) -> tuple[Any, ...]:
        """The compiled batch's arguments after the poses for :meth:`one_ball` (this prior's constants and blade rule)."""
        return self._kernel_tail(self._constants, self._own_advance)

    def _kernel_tail(self, constants: tuple[float, ...], advance: np.ndarray) -> tuple[Any, ...]:
        """:func:`prior_batch`'s arguments after the poses (``has_q``): the arm's, the four ``constants``, Newton's
        steps, each row's blade rule ``advance`` (:meth:`_advance`'s) and the blade's floor and drop."""
        return (*self._arm_args, *constants, _NEWTON, advance, self.blade_z_min_m, self.blade_drop_m)

    def held_pose(self, v_in: np.ndarray, p_s: np.ndarray, A: np.ndarray, advance_s: float | None = None) -> np.ndarray:
        """The contact-ready pose (6,; NaN where there is none) every row of ``A`` (n, 5) shares when they hold row 0's
        orientation at one ball (``v_in``, ``p_s`` (3,)): what :meth:`batch` finds for such rows itself, for a caller
        that scores several batches at one held orientation (stage C's search) to make once. ``advance_s``: the blade
        rule (None: this prior's)."""
        adv = self._own_advance if advance_s is None else self._advance(np.array([advance_s]))
        return self._held(np.asarray(v_in, float).reshape(3), np.asarray(p_s, float).reshape(3), _c(A), float(adv[0]))

    def _held(self, v: np.ndarray, p: np.ndarray, A: np.ndarray, adv: float) -> np.ndarray:
        """:meth:`held_pose` of checked arguments (``A`` C-contiguous, ``adv`` the kernel's)."""
        R0 = self._rotation(A[0, :2])  # numpy's rotation (its floats: the kernel's own differs in the last bit)
        a = self._arm_args
        return held_pose(_c(p), _c(v), R0, self.gap_m, adv, self.blade_z_min_m, self.blade_drop_m, *a[1:9])

    @cached_property
    def _arm_args(self) -> tuple[Any, ...]:
        """The compiled batch's arguments that depend on the world alone (made once: a decision calls it thrice)."""
        k = self.kin
        return (_c(self.R_base), _c(self.q_ref), k._shoulder_arr, k.paddle_offset_m, k.upper_arm_m, k.forearm_m,
                k.lower_rad, k.upper_rad, k.continuous, self.lead_s, self.gap_m, self.g, self.k_lin, self.r,
                self.x_net_front, self.kappa)

    @cached_property
    def _constants(self) -> tuple[float, ...]:
        """This prior's constants as floats (made once)."""
        return tuple(float(c) for c in self.constants)

    @cached_property
    def _own_advance(self) -> np.ndarray:
        """This prior's blade rule as the kernel takes it (:meth:`_advance` of None)."""
        return self._advance(None)

    def _advance(self, advance_s: np.ndarray | None) -> np.ndarray:
        """Each row's blade rule as the kernel takes it: (m,), -1 where the blade waits at p_s."""
        a = np.array([self.advance_s]) if advance_s is None else np.atleast_1d(np.asarray(advance_s, dtype=np.float64))
        return _c(np.where(np.isfinite(a) & (a >= 0.0), a, -1.0))

    @staticmethod
    def _orientation_held(p_s: np.ndarray, A: np.ndarray) -> bool:
        """Every row the same orientation offset at the same p_s (stage C's omega search): one IK serves them all."""
        # (rows 0 and 1 first: the stage A searches' rows differ there, and the whole check costs ~5 us of numpy)
        return len(A) > 1 and bool(A[1, 0] == A[0, 0] and A[1, 1] == A[0, 1]) and bool((A[:, :2] == A[0, :2]).all()) \
            and bool((p_s == p_s[0]).all())

    def batch_numpy(self, v_in: np.ndarray, p_s: np.ndarray, A: np.ndarray, q_cr: np.ndarray | None = None,
                    constants: tuple[float, ...] | np.ndarray | None = None,
                    advance_s: np.ndarray | None = None) -> np.ndarray:
        """:meth:`batch` in numpy (the readable reference the compiled one is tested against); ``v_in``, ``p_s`` (n, 3)."""
        a4, a56, e, kt = self.constants if constants is None else constants
        n = len(A)
        adv = np.broadcast_to(self._advance(advance_s), (n,))
        Rs = self.rotations(A[:, 0], A[:, 1])
        C = blade_points(p_s, v_in, Rs[:, :, 2], self.gap_m, adv, self.blade_z_min_m, self.blade_drop_m)
        if q_cr is None:
            if self._orientation_held(p_s, A):  # stage C: the orientation is held
                q_cr = np.repeat(self.ik_one(C[0], Rs[0])[None, :], n, axis=0)
            else:
                q_cr = self.ik(C, Rs)
        w = A[:, 2:5]
        alpha = np.array([a4, a56, a56])
        T = np.abs(w) / alpha  # time to speed (n, 3)
        sgn = np.sign(w)

        def state(t: np.ndarray) -> tuple[np.ndarray, ...]:
            """The blade centre, face normal, wrist centre and angular velocity at times t (n,) relative to t_s."""
            tau = np.maximum(t + self.lead_s, 0.0)[:, None]  # time since the trigger
            qd = sgn * np.minimum(np.abs(w), alpha * tau)
            Qc = q_cr.copy()
            Qc[:, 3:6] += sgn * np.where(tau < T, 0.5 * alpha * tau ** 2, np.abs(w) * (tau - 0.5 * T))
            f = self.kin.frames(Qc)
            R_fore = f["R_fore"]
            # J4 about the forearm, J5 about R_fore Rz(q4)'s y, J6 about R_fore Rz(q4) Ry(q5)'s x, all through the wrist
            c4, s4, c5, s5 = (x[:, None] for x in (np.cos(Qc[:, 3]), np.sin(Qc[:, 3]), np.cos(Qc[:, 4]), np.sin(Qc[:, 4])))
            ax4 = R_fore[:, :, 2]
            ax5 = R_fore[:, :, 1] * c4 - R_fore[:, :, 0] * s4
            ax6 = (R_fore[:, :, 0] * c4 + R_fore[:, :, 1] * s4) * c5 - ax4 * s5
            om = ax4 * qd[:, 0:1] + ax5 * qd[:, 1:2] + ax6 * qd[:, 2:3]
            return f["paddle"], f["R_paddle"][:, :, 2], f["wrist"], om

        def ball(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            b = p_s + v_in * t[:, None]
            b[:, 2] -= 0.5 * self.g * t ** 2
            vb = v_in.copy()
            vb[:, 2] -= self.g * t
            return b, vb

        # the contact: the ball's centre reaches r + thickness / 2 from the moving face's plane. Newton on that gap
        # from the time it would reach the face at rest (the gap falls as the ball comes and the face swings to it)
        P, N, W, om = state(np.full(n, -self.lead_s))  # at rest until the trigger
        vn0 = _dot(v_in, N)
        # a blade not at p_s (blade_point): the ball's distance from its plane at t_s counts
        g0 = np.where(adv >= 0.0, self.gap_m - _dot(p_s - P, N), self.gap_m)
        t_c = np.clip(g0 / np.where(vn0 < -1e-3, vn0, -1e-3), -self.lead_s - 0.03, 0.03)
        if np.any(adv >= 0.0):  # the swing meets the ball before that: Newton from the scan's first touch (the kernel's)
            t_c = np.where(adv >= 0.0, self._first_touch(t_c, state, ball), t_c)
        for _ in range(_NEWTON):
            P, N, W, om = state(t_c)
            b, vb = ball(t_c)
            gap = _dot(b - P, N) - self.gap_m
            rate = _dot(vb - _cross(om, P - W), N) + _dot(b - P, _cross(om, N))
            t_c = np.clip(t_c - gap / np.where(rate < -1e-3, rate, -1e-3), -self.lead_s - 0.03, 0.03)
        _, n_c, wrist, omega = state(t_c)
        b_c, v_b = ball(t_c)
        c_pt = b_c - self.r * n_c
        v_p = _cross(omega, c_pt - wrist)
        rel = v_b - v_p
        vn = _dot(rel, n_c)[:, None]
        tang = rel - vn * n_c
        # Coulomb friction at the contact (the incoming spin left out): the slip shrinks by mu (1 + e) |v_n|, at most
        # to zero (Bullet brakes the paper ball's spin at a contact: it never leaves rolling; tangential_loss = mu)
        u = np.linalg.norm(tang, axis=1, keepdims=True)
        mag = np.minimum(kt * (1.0 + e) * np.abs(vn), u / self.kappa)
        out = v_p + tang * (1.0 - mag / np.maximum(u, 1e-9)) - e * vn * n_c
        return self._fly(b_c, out)

    def _first_touch(self, t_rest: np.ndarray, state: Any, ball: Any) -> np.ndarray:
        """The first time on a grid from the trigger to 30 ms after t_s at which the ball has reached the swinging face
        (linear between the grid's times); ``t_rest`` where it touched before the trigger or never does
        (:func:`ttrobot.strike._prior_kernel._first_touch`)."""
        n, lead = len(t_rest), self.lead_s
        dt = (0.03 + lead) / _SCAN
        out = t_rest.copy()
        done = np.zeros(n, bool)
        t_prev, g_prev = np.full(n, -lead), np.zeros(n)
        for k in range(_SCAN + 1):
            t = np.full(n, -lead + k * dt)
            P, N, _, _ = state(t)
            b, _ = ball(t)
            gap = _dot(b - P, N) - self.gap_m
            hit = ~done & (gap <= 0.0)
            if k > 0:
                out = np.where(hit, t_prev + (t - t_prev) * g_prev / np.where(hit, g_prev - gap, 1.0), out)
            done |= hit
            t_prev, g_prev = t, gap
        return out

    def _fly(self, p: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Landing (x, y) on z = r and height at the net's front plane of flights from ``p`` with ``v`` (n, 3 each)."""
        g, k, r = self.g, self.k_lin, self.r
        vt = -g / k if k else 0.0

        def z_at(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            if k == 0.0:
                return p[:, 2] + v[:, 2] * t - 0.5 * g * t * t, v[:, 2] - g * t
            ek = np.exp(-k * t)
            return p[:, 2] + vt * t + (v[:, 2] - vt) * (1.0 - ek) / k, vt + (v[:, 2] - vt) * ek

        disc = np.maximum(v[:, 2] ** 2 + 2.0 * g * np.maximum(p[:, 2] - r, 0.0), 0.0)
        t = (v[:, 2] + np.sqrt(disc)) / g
        for _ in range(6):  # Newton from the drag-free root (z is concave in t)
            z, vz = z_at(t)
            t = t - (z - r) / np.where(np.abs(vz) > 1e-6, vz, -1e-6)
        t = np.maximum(t, 0.0)
        fx = (1.0 - np.exp(-k * t)) / k if k else t
        land = p[:, :2] + v[:, :2] * fx[:, None]
        # the net's front plane: x(t) = p_x + v_x (1 - e^{-kt}) / k
        dx = self.x_net_front - p[:, 0]
        vx = np.where(v[:, 0] > 1e-3, v[:, 0], 1e-3)
        u = 1.0 - k * dx / vx if k else np.ones(len(p))
        t_n = np.where(u > 0.0, -np.log(np.maximum(u, 1e-12)) / k, 10.0) if k else dx / vx
        z_n, _ = z_at(np.minimum(t_n, 10.0))
        z_n = np.where(v[:, 0] > 1e-3, z_n, -1.0)  # never reaches the net: as low as can be
        return np.column_stack([land, np.maximum(z_n, -1.0)])


def contact_advance_s(cfg: Config) -> float:
    """The blade rule of this config (:func:`blade_point`): ``[strike] whole_table_contact_advance_s`` under the
    whole-table launcher, -1 (the blade at p_s, the paper's) under the narrow one or when the key is negative."""
    if cfg.launcher.mode != "whole_table":
        return -1.0
    return float(cfg.strike.whole_table_contact_advance_s)


def blade_points(p_s: np.ndarray, v_in: np.ndarray, normals: np.ndarray, gap_m: float, advance_s: np.ndarray,
                 z_min_m: float = -np.inf, drop_m: float = 0.0) -> np.ndarray:
    """:func:`blade_point` row by row ((n, 3) or (1, 3) each; ``advance_s`` (n,))."""
    p, v, nrm = (np.atleast_2d(np.asarray(x, float)) for x in (p_s, v_in, normals))
    vn = np.sum(v * nrm, axis=1, keepdims=True)
    a = np.asarray(advance_s, float)[:, None]
    c = p - gap_m * nrm - a * (v - vn * nrm)
    c[:, 2] = np.maximum(c[:, 2] - drop_m, z_min_m)
    return np.where(a >= 0.0, c, p + 0.0 * nrm)


def blade_point(p_s: np.ndarray, v_in: np.ndarray, normal: np.ndarray, gap_m: float, advance_s: float,
                z_min_m: float = -np.inf, drop_m: float = 0.0) -> np.ndarray:
    """Where the blade's centre waits for the ball (3,): at p_s for ``advance_s`` < 0 (the paper's contact-ready pose);
    else where the ball will touch the face ``advance_s`` before t_s: p_s moved back along the face's normal by
    ``gap_m`` (r + half the blade), so the resting face would meet the ball at p_s at t_s, and across the face by the
    ball's in-plane velocity times ``advance_s`` (the swing meets it that early), ``drop_m`` lower (the swing lifts the
    blade about as much before it meets the ball); no lower than ``z_min_m`` (the
    window's floor: a low ball rising at 3 m/s put the blade 3 cm below it, where no move reached it).

    Why (measured on make run's 400 whole-table strikes): with the blade at p_s the ball touches the face gap / |v_n|
    before t_s plus ~11 ms of swing, so a ball rising at 3 m/s met the blade 6-8 cm below its centre (radius 7.5 cm:
    the rim), and a slow lob (|v_n| < 1 m/s, gap / |v_n| > 26 ms) met the resting face before the swing began
    (75% of them touched the paddle two to nine times)."""
    # :func:`blade_points`' row in floats (the same operations in the same order, its floats bit for bit:
    # tests/strike/test_aim_prior.py; numpy's dozen calls on (1, 3) arrays cost ~15 us of a plan's blade point)
    p0, p1, p2 = np.asarray(p_s, float).reshape(3).tolist()
    v0, v1, v2 = np.asarray(v_in, float).reshape(3).tolist()
    n0, n1, n2 = np.asarray(normal, float).reshape(3).tolist()
    a = float(advance_s)
    if not a >= 0.0:  # (NaN too) at p_s
        return np.array([p0 + 0.0 * n0, p1 + 0.0 * n1, p2 + 0.0 * n2])
    vn = v0 * n0 + v1 * n1 + v2 * n2
    z = p2 - gap_m * n2 - a * (v2 - vn * n2) - drop_m
    return np.array([p0 - gap_m * n0 - a * (v0 - vn * n0), p1 - gap_m * n1 - a * (v1 - vn * n1),
                     z if z >= z_min_m or z != z else z_min_m])


def blade_target(cfg: Config, flight: FlightModel, v0: np.ndarray, p_s: np.ndarray, p0: np.ndarray | None,
                 normal: np.ndarray, v_s: np.ndarray | None = None, v_in: np.ndarray | None = None) -> np.ndarray:
    """Where the blade's centre waits for this ball with the face's ``normal`` (3,), by this config's rule
    (:func:`blade_point`, :func:`contact_advance_s`): the incoming velocity flown as the aim planner's prior flies it
    (:func:`incoming_velocity`, from the first camera sample ``p0`` with v0), so the strike data, the agent and the
    prior place it alike (``v_s``: as there, the estimator's own velocity at the plane when that flight never reaches
    it; ``v_in``: that velocity when the caller has flown it already). p_s itself under the narrow launcher, or when no
    incoming velocity is known."""
    p = np.asarray(p_s, float).reshape(3)
    adv = contact_advance_s(cfg)
    if adv < 0.0:
        return p
    v = v_in if v_in is not None else incoming_velocity(
        flight, np.asarray(v0, float).reshape(3), p, None if p0 is None else np.asarray(p0, float).reshape(3),
        float(np.mean(cfg.launcher.x_m)), v_s)
    if not np.all(np.isfinite(v)):
        return p
    return blade_point(p, v, np.asarray(normal, float).reshape(3), cfg.ball.radius_m + cfg.arm.blade_thickness_m / 2, adv,
                       cfg.strike_window.z_min_m, cfg.strike.whole_table_contact_drop_m)


def incoming_velocity(flight: FlightModel, v0: np.ndarray, p_s: np.ndarray, p0: np.ndarray | None, x0_m: float,
                      v_s: np.ndarray | None = None) -> np.ndarray:
    """The ball's velocity where it crosses the plane (3,), flown by the world's flight model from the first camera sample
    ``p0`` with ``v0`` (NaN if it never crosses). Without ``p0`` (a caller that has only v0 and p_s) the flight starts at
    x = ``x0_m`` at the height and side that bring it through p_s (a few secant steps).

    ``v_s``: the estimator's own velocity at the plane (a tracking estimate's ``v_s_m_s``), the answer when the flight from
    ``p0`` never crosses: a slow ball after the bounce (v_x ~ -0.1 m/s at the plane) that the samples after the bounce
    bring to the plane while the bounce model's rebound from the filtered pre-bounce flight stalls before it, or bounces
    twice (measured: 2 of 1000 whole-table throws refused ``bad_input`` at stage C, the arm in place)."""
    if p0 is not None:
        v = np.asarray(flight.fly(p0, v0).crossing_v_m_s, float)
        if v_s is not None and not np.all(np.isfinite(v)):
            vs = np.asarray(v_s, float).reshape(3)
            if np.all(np.isfinite(vs)):
                return vs.copy()
        return v
    y, z = float(p_s[1]), 0.6
    prev: tuple[float, float] | None = None
    fl = flight.fly(np.array([x0_m, y, z]), v0)
    for _ in range(8):
        if not np.all(np.isfinite(fl.crossing_m)):
            return np.full(3, np.nan)
        dz = float(p_s[2] - fl.crossing_m[2])
        y += float(p_s[1] - fl.crossing_m[1])
        if abs(dz) < 1e-4:
            break
        slope = 1.0 if prev is None or prev[1] == dz else (z - prev[0]) / (prev[1] - dz)
        prev = (z, dz)
        z = z + float(np.clip(slope * dz, -0.3, 0.3))
        fl = flight.fly(np.array([x0_m, y, z]), v0)
    return np.asarray(fl.crossing_v_m_s, float)


def fit_constants(prior: StrikePrior, v_in: np.ndarray, p_s: np.ndarray, A: np.ndarray, q_cr: np.ndarray | None,
                  pL: np.ndarray, advance_s: np.ndarray | None = None) -> tuple[tuple[float, ...], dict[str, float]]:
    """The four constants that bring the prior's landings nearest the strikes' (robust least squares, scipy), and
    the prior's landing error (median, p90, m) with them."""
    from scipy.optimize import least_squares

    x0 = np.array(DEFAULT_CONSTANTS)
    scale = np.array([1000.0, 500.0, 0.2, 0.2])

    def resid(u: np.ndarray) -> np.ndarray:
        d = prior.batch(v_in, p_s, A, q_cr, x0 + u * scale, advance_s)[:, :2] - pL
        return np.nan_to_num(d.ravel(), nan=3.0)

    lo = (np.array([200.0, 100.0, 0.3, 0.0]) - x0) / scale
    hi = (np.array([6000.0, 6000.0, 1.0, 2.0]) - x0) / scale
    sol = least_squares(resid, np.zeros(4), bounds=(lo, hi), loss="soft_l1", f_scale=0.1, max_nfev=60, diff_step=1e-3)
    c = tuple(float(x) for x in x0 + sol.x * scale)
    e = np.hypot(*(prior.batch(v_in, p_s, A, q_cr, c, advance_s)[:, :2] - pL).T)
    e = e[np.isfinite(e)]
    return c, {"median_m": float(np.median(e)), "p90_m": float(np.percentile(e, 90))}
