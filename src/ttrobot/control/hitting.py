"""The hitting controller (paper III-C): a PID that swings J4-J6 at the planned velocities, then brakes.

Sim-free: it takes the joint state and the time and returns torques; the robot's own rigid-body
model comes in as a callable (``ArmHandle.inverse_dynamics`` on the robot, anything with the same
signature in a test). Every torque is computed through that model (computed torque):

    tau = ID(q, qd, a),    a_i = PID_i(omega_i - qd_i)                 for J4-J6 while swinging,
                           a_i = kp_h (q*_i - q_i) - kd_h qd_i          for every joint it holds,

so J1-J3 keep their pose (PD plus gravity and coupling feed-forward) while the wrist whips round.
Gains are accelerations per unit of error (``[control] strike_*``); torques are clipped to each
motor's peak, and the PID's integral grows only within ``strike_integral_band_rad_s`` of the
target while the motors deliver the whole demand (anti-windup).

The trigger rule (the same in data collection and in use), with ``t_s`` the predicted time the
ball crosses the striking plane, counted on the episode's clock:

* ``t < t_s - strike_lead_s``: wait, holding the contact-ready pose ``q_ready``;
* ``t_s - strike_lead_s <= t < t_s - strike_lead_s + strike_swing_s``: swing: J4-J6 driven to ``omega``;
* then brake: J4-J6 driven to zero velocity, and each holds where it came to rest.

The contact itself comes before t_s: the blade's face stands ``r + thickness / 2`` in front of the
ball's centre at p_s, and the swinging blade moves toward the ball. The lead is a constant, not a
function of omega, and longer than the wrist needs to reach speed (J4 is held back by what J1 can
resist, ~1500 rad/s^2, so 14 rad/s takes ~10 ms): every joint is at its commanded speed at contact,
and the paddle has turned by ``omega`` times the time since the trigger by then. That turn
matters: with the default pre-strike pose J4's roll swings the blade forward-up round the forearm
and turns the face as it goes, so where the ball goes is a smooth function of omega that the
striking velocity planner learns together with the speed (measured over 40 throws at J4 = 14
rad/s: lead 0.04-0.05 s -> every ball on the opponent's half, x_L ~2.25 m; 0.06 s -> 5% in the net).

J5 and J6 have a limited range (+-135 deg, and J5's ends at the wrist's fold, see
:meth:`JointLimits.for_strike`): :meth:`HittingController.schedule` shrinks a joint's
commanded speed until its whole swing, braking included, stays ``strike_brake_margin_rad`` inside
its range, and while swinging a guard brakes any joint whose stopping distance (at
``strike_brake_accel_fraction`` of the model's peak deceleration) would reach that margin.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np

from ttrobot.config import Config
from ttrobot.control._tracking_kernel import clip_into
from ttrobot.errors import Refusal
from ttrobot.planning._dynamics_kernel import packed_rnea

InverseDynamics = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]
"""``(q, qd, qdd) -> tau``: joint torques (N m) the arm's model needs, all shapes (6,)."""

N_JOINTS = 6
WRIST = slice(3, 6)
"""J4-J6, the joints the strike drives."""
_WRIST_JOINTS = tuple(range(N_JOINTS))[WRIST]

WAIT, SWING, BRAKE, REST = "wait", "swing", "brake", "rest"
_NO_ERROR: tuple[float, ...] = (0.0, 0.0, 0.0)
_ONES3 = np.ones(3)
_ONES3.flags.writeable = False  # the shares when the whole demand is met (only read: by ``D @ shares``)
_IDLE_WRIST = np.zeros((4, 3))
"""No wrist joint active (strike_law's hold; only read there, writeable as the ticks' own ``wrist``: one kernel)."""


@numba.njit(cache=True)
def _hold_acceleration(out: np.ndarray, q_hold: np.ndarray, q: np.ndarray, qd: np.ndarray,
                       gains: np.ndarray) -> None:  # pragma: no cover (compiled)
    """``out <- kp (q_hold - q) - kd qd`` (6,) with ``gains = [kp, kd]``: numpy's elementwise operations, in its order."""
    kp = gains[0]
    kd = gains[1]
    for i in range(6):
        out[i] = kp * (q_hold[i] - q[i]) - kd * qd[i]


@numba.njit(cache=True)
def _finite_finish(tau: np.ndarray, qd: np.ndarray, damping: np.ndarray) -> None:  # pragma: no cover (compiled)
    """In place, ``tau`` holding the rigid-body torques: plus the motors' friction ``b qd``; zeros where ``tau`` is not
    finite (its sum of squares: any NaN or inf, or |tau| ~1e154)."""
    ss = 0.0
    for i in range(6):
        ss += tau[i] * tau[i]
    if not math.isfinite(ss):
        for i in range(6):
            tau[i] = 0.0
        return
    for i in range(6):
        tau[i] = tau[i] + damping[i] * qd[i]


@numba.njit(cache=True)
def _model_finish(tau: np.ndarray, bias: np.ndarray, qd: np.ndarray, damping: np.ndarray) -> None:  # pragma: no cover
    """In place, ``tau`` holding ``M a``: the model's answer ``M a + bias + b qd`` (:meth:`HittingController._model_at`),
    zeros where ``M a + bias`` is not finite (its sum of squares: any NaN or inf, or |tau| ~1e154, as ``tau @ tau``)."""
    for i in range(6):
        tau[i] = tau[i] + bias[i]
    _finite_finish(tau, qd, damping)


@numba.njit(cache=True)
def _sum_clip(tau: np.ndarray, tau0: np.ndarray, tmax: np.ndarray) -> None:  # pragma: no cover (compiled)
    """In place, ``tau`` holding ``D @ shares``: ``tau0 + D @ shares`` clipped to the peaks (``clip_into``)."""
    for i in range(6):
        tau[i] = tau0[i] + tau[i]
    clip_into(tau, tmax)


@numba.njit(cache=True)
def _share_bound(tau0: np.ndarray, dtau: np.ndarray, tmax: np.ndarray) -> float:  # pragma: no cover (compiled)
    """:func:`_largest_feasible_share` on arrays (6,)."""
    s = 1.0
    for j in range(6):
        t0, d, m = tau0[j], dtau[j], tmax[j]
        if d == 0.0:
            continue
        if abs(t0) > m:
            if (d > 0.0) == (t0 > 0.0):
                return 0.0
            continue
        bound = (m - t0) / d if d > 0.0 else (-m - t0) / d
        s = min(s, bound)
    return max(s, 0.0)


@numba.njit(cache=True)
def strike_law(tau: np.ndarray, q: np.ndarray, qd: np.ndarray, q_hold: np.ndarray, wrist: np.ndarray,
               consts: np.ndarray, ints: np.ndarray, model: np.ndarray,
               scratch: np.ndarray) -> float:  # pragma: no cover (compiled)
    """The controller's torques at one tick into ``tau`` (6,) with the arm's compiled model (``ChainModel.packed``:
    :func:`ttrobot.planning._dynamics_kernel.packed_rnea`): the hold's PD on every joint, the PID's demand on each active
    wrist joint, the largest shares of the demands the motors deliver (:func:`_feasible_shares`), the clip. ``wrist``
    (4, 3): J4-J6's active flags, velocity errors, their rates and integrals; ``consts``: ``[hold kp, hold kd, kp, ki,
    kd, damping (6), tau_max (6)]``; ``scratch`` >= 78 + 24 nb floats. Returns the share met (1.0: all of it)."""
    damping, tmax = consts[5:11], consts[11:17]
    a, tau0, dsum, base = scratch[0:6], scratch[6:12], scratch[12:18], scratch[18:24]
    D = scratch[24:42].reshape((6, 3))
    a1, col, sh = scratch[42:48], scratch[48:54], scratch[54:57]
    work = scratch[60:]
    for i in range(6):
        a[i] = consts[0] * (q_hold[i] - q[i]) - consts[1] * qd[i]
    any_active = False
    for i in range(3):
        if wrist[0, i] != 0.0:
            a[3 + i] = 0.0
            any_active = True
    packed_rnea(q, qd, a, tau0, ints, model, work)
    _finite_finish(tau0, qd, damping)
    if not any_active:
        for i in range(6):
            tau[i] = tau0[i]
        clip_into(tau, tmax)
        return 1.0
    for i in range(3):
        for j in range(6):
            D[j, i] = 0.0
        if wrist[0, i] != 0.0:
            for j in range(6):
                a1[j] = a[j]
            a1[3 + i] = consts[2] * wrist[1, i] + consts[3] * wrist[3, i] + consts[4] * wrist[2, i]
            packed_rnea(q, qd, a1, col, ints, model, work)
            _finite_finish(col, qd, damping)
            for j in range(6):
                D[j, i] = col[j] - tau0[j]
    # the shares (as _feasible_shares): the largest common one, then J6, J5, J4 each raised as far as the others allow
    for j in range(6):
        dsum[j] = D[j, 0] + D[j, 1] + D[j, 2]
    s0 = _share_bound(tau0, dsum, tmax)
    if s0 >= 1.0:
        sh[0] = sh[1] = sh[2] = 1.0
        scale = 1.0
    else:
        sh[0] = sh[1] = sh[2] = s0
        for i in range(2, -1, -1):
            nonzero = False
            for j in range(6):
                if D[j, i] != 0.0:
                    nonzero = True
            if not nonzero:
                sh[i] = 1.0
                continue
            si = sh[i]
            for j in range(6):
                base[j] = (tau0[j] + (D[j, 0] * sh[0] + D[j, 1] * sh[1] + D[j, 2] * sh[2])) - D[j, i] * si
                col[j] = D[j, i]
            sh[i] = max(si, _share_bound(base, col, tmax))
        scale = math.inf
        for i in range(3):
            if wrist[0, i] != 0.0:
                scale = min(scale, sh[i])
    for j in range(6):
        tau[j] = tau0[j] + (D[j, 0] * sh[0] + D[j, 1] * sh[1] + D[j, 2] * sh[2])
    clip_into(tau, tmax)
    return scale


_WARM = [False, False]


def warm_up(compiled: bool = True) -> None:
    """Load (or compile) the kernels a controller's ticks call, once per process, for the encoders' read-only arrays
    and writable ones (numba makes a kernel for each mix), so that no episode's tick pays it: ``compiled``,
    :func:`strike_law` (a controller with the arm's compiled model); else the arithmetic around a model's calls."""
    if _WARM[int(compiled)]:
        return
    _WARM[int(compiled)] = True
    rw, ro = np.zeros(6), np.zeros(6)
    ro.flags.writeable = False
    if compiled:
        ints = np.array([[-1], [0]], dtype=np.int64)
        model = np.zeros(25)
        ints.flags.writeable = model.flags.writeable = False
        for x in (rw, ro):
            strike_law(np.zeros(6), x, x, rw, _IDLE_WRIST, np.ones(17), ints, model, np.zeros(120))
        return
    for x in (rw, ro):
        for y in (rw, ro):
            _hold_acceleration(np.zeros(6), rw, x, y, np.ones(2))
        _model_finish(np.zeros(6), rw, x, rw)
    _sum_clip(np.zeros(6), rw, np.ones(6))


@dataclass(frozen=True)
class JointLimits:
    """Per-joint motor limits, shape (6,) each; ``+-inf`` position limits for continuous joints."""

    max_velocity_rad_s: np.ndarray
    max_torque_n_m: np.ndarray
    lower_rad: np.ndarray
    upper_rad: np.ndarray

    @staticmethod
    def from_config(cfg: Config) -> JointLimits:
        a = cfg.arm
        return JointLimits(a.max_velocity_rad_s, a.max_torque_n_m, a.lower_rad, a.upper_rad)

    @staticmethod
    def for_strike(cfg: Config) -> JointLimits:
        """The motors' limits, with J5's range ending where the handle would fold onto the forearm.

        J5 folds the handle back toward the elbow for q5 > 0 and the two touch at q5 ~ 0.45 rad,
        well inside the motor's +135 deg: the swing keeps the collision model's wrist margin
        (``planning/collision.py``), so a strike can never drive the paddle into the arm.
        """
        from ttrobot.planning.collision import WRIST_MARGIN_M, wrist_fold_limit_rad  # noqa: PLC0415

        lim = JointLimits.from_config(cfg)
        upper = lim.upper_rad.copy()
        upper[4] = min(upper[4], wrist_fold_limit_rad(cfg.arm, WRIST_MARGIN_M))
        return JointLimits(lim.max_velocity_rad_s, lim.max_torque_n_m, lim.lower_rad, upper)


@dataclass(frozen=True)
class StrikeSchedule:
    """What the controller will do: the pose it holds, the wrist velocities and when."""

    q_ready_rad: np.ndarray
    """The contact-ready pose held until the trigger, shape (6,)."""
    omega_rad_s: np.ndarray
    """Commanded J4-J6 velocities after the limits (see ``limited``), shape (3,)."""
    omega_requested_rad_s: np.ndarray
    """What the caller asked for, shape (3,)."""
    limited: np.ndarray
    """Which of J4-J6 had their speed reduced (top speed or range), bool shape (3,)."""
    t_strike_s: float
    """The predicted plane crossing t_s the schedule was made for."""
    t_trigger_s: float
    """Swing start, ``t_s - strike_lead_s``."""
    t_brake_s: float
    """Brake start, ``t_trigger + strike_swing_s``."""
    brake_accel_rad_s2: np.ndarray
    """Deceleration of J4-J6 the range check and the guard count on, shape (3,)."""




def joint_inertia_diagonal(inverse_dynamics: InverseDynamics, q: np.ndarray,
                           joints: Sequence[int] = tuple(range(N_JOINTS))) -> np.ndarray:
    """Diagonal of the joint-space mass matrix at ``q`` (kg m^2) at ``joints`` (all six by default), from one
    inverse-dynamics call for the bias and one per joint (the schedule asks the wrist's three: 4 calls, not 7)."""
    z = np.zeros(N_JOINTS)
    bias = np.asarray(inverse_dynamics(q, z, z), float)
    out = np.empty(len(joints))
    for k, i in enumerate(joints):
        e = np.zeros(N_JOINTS)
        e[i] = 1.0
        out[k] = float(np.asarray(inverse_dynamics(q, z, e), float)[i] - bias[i])
    return out


def _largest_feasible_share(tau0: list[float], dtau: list[float], tmax: list[float]) -> float:
    """Largest s in [0, 1] with |tau0 + s dtau| <= tmax for every joint that tau0 itself respects (in floats, (6,)).

    A joint already beyond its limit at s = 0 only forbids making it worse.
    """
    s = 1.0
    for t0, d, m in zip(tau0, dtau, tmax):
        if d == 0.0:
            continue
        if abs(t0) > m:
            if (d > 0.0) == (t0 > 0.0):  # np.sign(d) == np.sign(t0): both are non-zero here (and t0 not NaN)
                return 0.0
            continue
        bound = (m - t0) / d if d > 0.0 else (-m - t0) / d
        s = min(s, bound)
    return max(s, 0.0)


def _feasible_shares(tau0: np.ndarray, D: np.ndarray, tmax: list[float]) -> np.ndarray:
    """Shares s (3,) in [0, 1] of the wrist joints' demands with every |tau0 + D s| <= tmax (in floats, (6,)).

    First the largest common share, then each joint in turn (J6, J5, J4) raised as far as the others allow:
    a joint whose demand cannot be met (e.g. far below its target speed) does not starve the others.
    """
    s0 = _largest_feasible_share(tau0.tolist(), D.sum(axis=1).tolist(), tmax)
    if s0 >= 1.0:  # the whole demand is met: no share can rise (each is at most 1; s0 is 1.0 then)
        return _ONES3
    s = np.array([s0] * D.shape[1])
    cols = D.T.tolist()
    # the light joints first (J6, J5, J4): their demands cost the holding joints least
    for i in reversed(range(D.shape[1])):
        col = cols[i]
        if not any(col):  # no demand (a joint at rest): nothing bounds its share, the search's answer is 1
            s[i] = 1.0
            continue
        si = float(s[i])
        # tau0 + D s - D[:, i] s_i, the last two operations in floats (numpy's elementwise ones, the same values)
        base = [x - d * si for x, d in zip((tau0 + D @ s).tolist(), col)]
        s[i] = max(si, _largest_feasible_share(base, col, tmax))
    return s


def max_speed_within_range(room_rad: float, cruise_s: float, decel_rad_s2: float) -> float:
    """Largest speed w with ``w * cruise_s + w^2 / (2 decel) <= room_rad`` (0 when there is no room).

    The travel of a joint that runs at ``w`` for ``cruise_s`` (an upper bound: it starts from rest)
    and then brakes at ``decel_rad_s2``.
    """
    if room_rad <= 0.0:
        return 0.0
    a, T = decel_rad_s2, cruise_s
    return a * (-T + math.sqrt(T * T + 2.0 * room_rad / a))


class HittingController:
    """PID hitting controller for J4-J6 with a pose-holding PD on the rest (see the module docstring).

    Args:
        cfg: the config (``[control] strike_*`` gains and times, ``[arm]`` motor limits).
        inverse_dynamics: the arm's model, ``(q, qd, qdd) -> tau``.
        model: the same model compiled (:class:`ttrobot.planning.dynamics.ChainModel`); by default an arm handle's
            ``inverse_dynamics`` gets its arm's (``ChainModel.of``), which then stands for it at every tick.

    Usage: :meth:`schedule` once per throw (stage C), then :meth:`torques` every control step.
    Before a schedule, and after a refusal, it holds the pose it was last given.
    """

    def __init__(self, cfg: Config, inverse_dynamics: InverseDynamics, model: Any = None) -> None:
        self.c = cfg.control
        self.limits = JointLimits.for_strike(cfg)
        m = self.c.strike_brake_margin_rad
        self._guard_range = [(float(lo) + m, float(hi) - m) for lo, hi in zip(self.limits.lower_rad, self.limits.upper_rad)]
        """Each joint's range less the brake margin, in floats (the range guard's)."""
        self._id = inverse_dynamics
        self._reading = getattr(getattr(inverse_dynamics, "__self__", None), "reading_dynamics", None)
        """The arm's ``(q, qd) -> (M, bias) | None`` beside its ``inverse_dynamics`` (``ArmHandle``'s), else None."""
        from ttrobot.planning.dynamics import ChainModel  # noqa: PLC0415 (planning's model of the arm; only here)

        if model is None:
            model = ChainModel.of(inverse_dynamics, cfg.sim.gravity_m_s2)
        self._chain = model.packed if isinstance(model, ChainModel) else None
        """An arm handle's compiled model (``ChainModel.packed``), which then stands for ``inverse_dynamics`` at every
        tick: the law is one compiled call (:func:`strike_law`); None: the model's calls (or ``M`` and bias)."""
        self._schedule_model = model if isinstance(model, ChainModel) else inverse_dynamics
        """What the schedule's inertias are read from: the compiled model when there is one (its 4 calls ~2 us each,
        Bullet's ~10 in play)."""
        c = self.c
        self._law_consts = np.concatenate([[c.strike_hold_kp, c.strike_hold_kd, c.strike_kp, c.strike_ki, c.strike_kd],
                                           cfg.arm.damping_n_m_s, self.limits.max_torque_n_m]).astype(float)
        self._law_scratch = np.empty(78 + 24 * (0 if self._chain is None else self._chain[0].shape[1]))
        self._tmax = self.limits.max_torque_n_m
        self._neg_tmax = -self._tmax
        self._tmax_l = self._tmax.tolist()
        self._damping = cfg.arm.damping_n_m_s
        self._hold_gains = self._law_consts[0:2]
        """``[kp, kd]`` of the pose-holding PD (the compiled laws' constants: a view of ``_law_consts``)."""
        self._sched_floats: tuple[StrikeSchedule | None, list[float], list[float]] = (None, [], [])
        """The schedule's omega and brake decelerations as floats, made once per schedule (``_floats``)."""
        warm_up(compiled=self._chain is not None)
        self.schedule_: StrikeSchedule | None = None
        self._q_hold = np.zeros(N_JOINTS)
        self._phase = [WAIT] * 3
        self._phase_name = WAIT
        self._integral = [0.0] * 3
        """J4-J6's PID integrals, in floats."""
        self._prev: tuple[float, tuple[float, ...]] | None = None
        self.guard_tripped = np.zeros(3, dtype=bool)
        """Which of J4-J6 the range guard braked early (should stay False with a good schedule)."""
        self.swing_started_s: float | None = None
        """When the swing really began: later than ``t_trigger_s`` if the controller was first asked after it
        (e.g. the arm reached the contact-ready pose late); then the paddle's turn at contact is smaller than in the data."""

    def warm_up(self, q_rad: np.ndarray) -> None:
        """Load the kernel a schedule at a pose like ``q_rad`` calls (the compiled model's), outside any episode.
        Changes nothing."""
        joint_inertia_diagonal(self._schedule_model, np.asarray(q_rad, float), _WRIST_JOINTS)

    # ------------------------------------------------------------------ planning (stage C)
    def schedule(self, q_ready_rad: np.ndarray, omega_rad_s: np.ndarray, t_strike_s: float) -> StrikeSchedule | Refusal:
        """Plan the strike at ``omega_rad_s`` (J4-J6, rad/s) from ``q_ready_rad`` for a crossing at ``t_strike_s``.

        Never raises: bad input gives a :class:`~ttrobot.errors.Refusal` (``bad_input``) and the controller keeps holding.
        """
        q = np.asarray(q_ready_rad, float)
        w = np.asarray(omega_rad_s, float)
        if q.shape != (6,) or w.shape != (3,) or not (np.all(np.isfinite(q)) and np.all(np.isfinite(w))
                                                        and math.isfinite(t_strike_s)):
            self.schedule_ = None
            return Refusal("bad_input", f"q_ready {q!r}, omega {w!r}, t_s {t_strike_s!r} must be finite of shapes (6,), (3,)")
        c, lim = self.c, self.limits
        t_trig = t_strike_s - c.strike_lead_s
        t_brake = t_trig + c.strike_swing_s
        vmax = lim.max_velocity_rad_s[WRIST] * (1.0 - c.strike_velocity_margin)
        w_cmd = np.clip(w, -vmax, vmax)
        inertia = joint_inertia_diagonal(self._schedule_model, q, _WRIST_JOINTS)
        decel = c.strike_brake_accel_fraction * lim.max_torque_n_m[WRIST] / np.maximum(inertia, 1e-9)
        cruise = t_brake - t_trig
        for i in range(3):
            j = 3 + i
            if w_cmd[i] > 0.0 and math.isfinite(lim.upper_rad[j]):
                room = lim.upper_rad[j] - c.strike_brake_margin_rad - q[j]
                w_cmd[i] = min(w_cmd[i], max_speed_within_range(room, cruise, decel[i]))
            elif w_cmd[i] < 0.0 and math.isfinite(lim.lower_rad[j]):
                room = q[j] - (lim.lower_rad[j] + c.strike_brake_margin_rad)
                w_cmd[i] = -min(-w_cmd[i], max_speed_within_range(room, cruise, decel[i]))
        limited = np.abs(w_cmd - w) > 1e-12
        s = StrikeSchedule(q.copy(), w_cmd, w.copy(), limited, float(t_strike_s), t_trig, t_brake, decel)
        self.schedule_ = s
        self.hold(q)
        return s

    def hold(self, q_rad: np.ndarray) -> None:
        """Hold ``q_rad`` with every joint (no strike pending until the next :meth:`schedule`)."""
        self._q_hold = np.asarray(q_rad, float).copy()
        self._phase = [WAIT] * 3
        self._phase_name = WAIT
        self._integral = [0.0] * 3
        self._prev = None
        self.guard_tripped[:] = False
        self.swing_started_s = None

    @property
    def phase(self) -> str:
        """The strike's stage: ``wait``, ``swing``, ``brake`` or ``rest`` (the most active wrist joint's)."""
        return self._phase_name

    def _update_phase_name(self) -> None:
        ph = self._phase
        self._phase_name = SWING if SWING in ph else BRAKE if BRAKE in ph else REST if REST in ph else WAIT

    def _floats(self, s: StrikeSchedule) -> tuple[list[float], list[float]]:
        """``s``'s omega and brake decelerations (J4-J6) as Python floats, converted once per schedule."""
        if self._sched_floats[0] is not s:
            self._sched_floats = (s, s.omega_rad_s.tolist(), s.brake_accel_rad_s2.tolist())
        return self._sched_floats[1], self._sched_floats[2]

    # ------------------------------------------------------------------ control step
    def torques(self, t_s: float, q_rad: np.ndarray, qd_rad_s: np.ndarray) -> np.ndarray:
        """Motor torques (N m, shape (6,)) for the joint state at time ``t_s`` (the episode's clock)."""
        q = np.asarray(q_rad, float)
        qd = np.asarray(qd_rad_s, float)
        c, s = self.c, self.schedule_
        if s is not None:
            self._advance(t_s, q, qd, s)
        if self._chain is not None and q.shape == (6,) and qd.shape == (6,):
            return self._torques_compiled(t_s, q, qd, s)
        md = None if self._reading is None else self._reading(q, qd)
        if md is not None:
            return self._torques_at(t_s, q, qd, s, md[0], md[1])
        a = c.strike_hold_kp * (self._q_hold - q) - c.strike_hold_kd * qd
        name = self._phase_name
        model = self._model_at(q, qd)
        e = _NO_ERROR
        scale = 1.0
        if s is None or name == WAIT or name == REST:  # no wrist joint is swinging or braking
            tau = model(a)
        else:
            tau, e, scale = self._drive(t_s, qd, a, s, model)
        tau = np.minimum(np.maximum(tau, self._neg_tmax), self._tmax)  # np.clip's result, for a third of its time on (6,)
        self._integrate(t_s, e, scale, name == SWING and s is not None)  # (no joint swinging: nothing integrates)
        return tau

    def _integrate(self, t_s: float, e: tuple[float, ...], scale: float, swinging: bool) -> None:
        """After a tick's torques: the PID's conditional integration (anti-windup) while ``swinging``: only near the
        target speed and while the motors deliver the whole demand (``scale`` 1); integrating the run-up would
        overshoot by ki/kp^2 * its error. Then this tick's errors kept (the next tick's rates)."""
        if swinging and self._prev is not None:
            dt = max(t_s - self._prev[0], 0.0)
            band, integral = self.c.strike_integral_band_rad_s, self._integral
            for i, (ph, ei) in enumerate(zip(self._phase, e)):
                if ph == SWING and scale >= 1.0 and abs(ei) <= band:
                    integral[i] = integral[i] + ei * dt
        self._prev = (t_s, e)

    def _torques_compiled(self, t_s: float, q: np.ndarray, qd: np.ndarray, s: StrikeSchedule | None) -> np.ndarray:
        """:meth:`torques` with the arm's compiled model: the law in one call (:func:`strike_law`), the phases and the
        integrals here. The model's torques are Bullet's to rounding, so the torques :meth:`_drive`'s to rounding."""
        tau = np.empty(6)
        ints, model = self._chain  # type: ignore[misc]
        name = self._phase_name
        if s is None or name == WAIT or name == REST:  # no wrist joint is swinging or braking: the hold alone
            strike_law(tau, q, qd, self._q_hold, _IDLE_WRIST, self._law_consts, ints, model, self._law_scratch)
            self._prev = (t_s, _NO_ERROR)
            return tau
        active, e, de = self._errors(t_s, qd, self._floats(s)[0])
        integral = self._integral
        wrist = np.array([active, e, de, integral], dtype=float)
        scale = strike_law(tau, q, qd, self._q_hold, wrist, self._law_consts, ints, model, self._law_scratch)
        self._integrate(t_s, e, scale, name == SWING)
        return tau

    def _torques_at(self, t_s: float, q: np.ndarray, qd: np.ndarray, s: StrikeSchedule | None, M: np.ndarray,
                    bias: np.ndarray) -> np.ndarray:
        """:meth:`torques` at an encoders' reading whose ``M`` and bias the arm hands out (``reading_dynamics``): the
        same floats as the model-call path (:meth:`_drive` with :meth:`_model_at`), the elementwise parts compiled and
        the products ``M a`` and ``D @ shares`` numpy's (BLAS's summation order) at the same inputs."""
        a = np.empty(6)
        _hold_acceleration(a, self._q_hold, q, qd, self._hold_gains)
        name = self._phase_name
        if s is None or name == WAIT or name == REST:  # no wrist joint is swinging or braking: the hold alone
            tau = M @ a
            _model_finish(tau, bias, qd, self._damping)
            clip_into(tau, self._tmax)
            self._prev = (t_s, _NO_ERROR)
            return tau
        c, integral = self.c, self._integral
        active, e, de = self._errors(t_s, qd, self._floats(s)[0])
        kp, ki, kd = c.strike_kp, c.strike_ki, c.strike_kd
        for i in range(3):
            if active[i]:
                a[3 + i] = 0.0
        tau0 = M @ a
        _model_finish(tau0, bias, qd, self._damping)
        # tau is affine in the wrist's accelerations: column i is what J(4+i)'s demand adds
        D = np.zeros((6, 3))
        for i in range(3):
            if active[i]:
                a1 = a.copy()
                a1[3 + i] = kp * e[i] + ki * integral[i] + kd * de[i]
                col = M @ a1
                _model_finish(col, bias, qd, self._damping)
                D[:, i] = col - tau0
        shares = _feasible_shares(tau0, D, self._tmax_l)
        scale = 1.0 if shares is _ONES3 else min(x for x, on in zip(shares.tolist(), active) if on)
        tau = D @ shares
        _sum_clip(tau, tau0, self._tmax)
        self._integrate(t_s, e, scale, name == SWING)
        return tau

    def _errors(self, t_s: float, qd: np.ndarray, omega: Sequence[float]
                ) -> tuple[list[bool], tuple[float, ...], tuple[float, ...]]:
        """The PID's inputs at this tick, in floats: which wrist joints swing or brake, their velocity errors (to
        ``omega`` while swinging, to rest while braking; 0 for the others) and the errors' rates since the last tick."""
        qdl, phase = qd.tolist(), self._phase
        active = [ph == SWING or ph == BRAKE for ph in phase]
        e = tuple((omega[i] if ph == SWING else 0.0) - qdl[3 + i] if on else 0.0
                  for i, (ph, on) in enumerate(zip(phase, active)))
        prev = self._prev
        if prev is not None and self.c.strike_kd > 0.0 and t_s > prev[0]:
            dt = t_s - prev[0]
            return active, e, tuple((ei - pi) / dt for ei, pi in zip(e, prev[1]))
        return active, e, _NO_ERROR

    def _drive(self, t_s: float, qd: np.ndarray, a: np.ndarray, s: StrikeSchedule,
               model: Callable[[np.ndarray], np.ndarray]) -> tuple[np.ndarray, tuple[float, ...], float]:
        """The torques while a wrist joint swings or brakes, the wrist's velocity errors and the share of the demand met.

        In Python floats on the 3 wrist joints (each the same IEEE operation numpy made elementwise on 3-vectors, so
        the same values); the model's products ``M a + bias`` stay numpy's, as before.
        """
        c, integral = self.c, self._integral
        active, e, de = self._errors(t_s, qd, s.omega_rad_s.tolist())
        kp, ki, kd = c.strike_kp, c.strike_ki, c.strike_kd
        pid = [kp * e[i] + ki * integral[i] + kd * de[i] for i in range(3)]
        a0 = a.copy()
        for i in range(3):
            if active[i]:
                a0[3 + i] = 0.0
        tau0 = model(a0)
        # tau is affine in the wrist's accelerations: column i is what J(4+i)'s demand adds
        D = np.zeros((6, 3))
        for i in range(3):
            if active[i]:
                a1 = a0.copy()
                a1[3 + i] = pid[i]
                D[:, i] = model(a1) - tau0
        shares = _feasible_shares(tau0, D, self._tmax_l)
        sl = shares.tolist()
        scale = min(sl[i] for i in range(3) if active[i])
        return tau0 + D @ shares, e, scale

    def _model_at(self, q: np.ndarray, qd: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
        """``a -> tau``: the rigid-body model at this reading plus the motors' viscous friction
        (``[arm.motors] damping_n_m_s``, ``b qd``, made once per reading); no torque where the model gives a non-finite
        or misshapen answer.

        At an encoders' reading of an arm that offers its ``M`` and bias (``reading_dynamics``) the model is
        ``M @ a + bias`` straight (what its ``inverse_dynamics`` computes there, without the call); else the
        ``inverse_dynamics`` given. PyBullet's inverse dynamics leaves joint damping out; on J6 (3.5e-4 kg m^2) the
        missing 0.06 N m at 6 rad/s would otherwise cost 0.6 rad/s of tracking error at kp = 300 1/s.
        """
        md = None if self._reading is None else self._reading(q, qd)
        if md is None:
            inverse_dynamics = self._id

            def rigid(a: np.ndarray) -> np.ndarray:
                return np.asarray(inverse_dynamics(q, qd, a), float)
        else:
            M, bias = md

            def rigid(a: np.ndarray) -> np.ndarray:
                return M @ a + bias
        friction = self._damping * qd

        def model(a: np.ndarray) -> np.ndarray:
            tau = rigid(a)
            if tau.shape != (6,) or not math.isfinite(float(tau @ tau)):
                return np.zeros(6)
            return tau + friction

        return model

    def _advance(self, t: float, q: np.ndarray, qd: np.ndarray, s: StrikeSchedule) -> None:
        phase = self._phase
        if phase[0] == phase[1] == phase[2] and (phase[0] == REST or (phase[0] == WAIT and t < s.t_trigger_s)):
            return  # every joint at rest, or all waiting for the trigger: nothing can change
        c = self.c
        ql, qdl = q.tolist(), qd.tolist()  # Python floats: the same values
        decel = self._floats(s)[1]
        for i in range(3):
            j = 3 + i
            ph = phase[i]
            if ph == WAIT and t >= s.t_trigger_s:
                ph = SWING
                self._integral[i] = 0.0
                if self.swing_started_s is None:
                    self.swing_started_s = float(t)
            if ph == SWING:
                if t >= s.t_brake_s:
                    ph = BRAKE
                elif self._would_overrun(j, ql[j], qdl[j], decel[i]):
                    ph = BRAKE
                    self.guard_tripped[i] = True
            if ph == BRAKE and abs(qdl[j]) <= c.strike_rest_speed_rad_s:
                ph = REST
                self._q_hold[j] = q[j]
            if ph == BRAKE and self._phase[i] != BRAKE:
                self._integral[i] = 0.0
            self._phase[i] = ph
        self._update_phase_name()

    def _would_overrun(self, j: int, q: float, qd: float, decel: float) -> bool:
        lo, hi = self._guard_range[j]
        stop = qd * abs(qd) / (2.0 * decel)
        return bool(q + stop > hi or q + stop < lo)
