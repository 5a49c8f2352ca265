"""Frozen dataclass configs for every component, loaded from TOML and validated with clear messages.

Every number of the world lives here (through ``configs/paper.toml``), never as a literal in code.
A field's allowed range is declared next to it with :func:`num`; loading refuses unknown keys,
wrong types and out-of-range values with a message naming the key, the value and what is allowed.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import tomllib
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ttrobot.errors import ConfigError

DEFAULT_CONFIG_PATH = Path(__file__).resolve().parent / "configs" / "paper.toml"


def short_hash(obj: Any, *, default: Any = None) -> str:
    """The first 16 hex digits of the sha256 of ``obj``'s JSON with sorted keys: the short hash of a config, its world,
    its conditions, a strike model's inputs and a flight's key (``default``: json.dumps's, for values JSON has no form for)."""
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=default).encode()).hexdigest()[:16]

def num(
    lo: float | None = None,
    hi: float | None = None,
    *,
    lo_open: bool = False,
    hi_open: bool = False,
    doc: str = "",
) -> Any:
    """A required field with an allowed range ``[lo, hi]`` (``lo_open``/``hi_open`` exclude the ends)."""
    return field(metadata={"lo": lo, "hi": hi, "lo_open": lo_open, "hi_open": hi_open, "doc": doc})


def _range_text(md: typing.Mapping[str, Any]) -> str:
    lo, hi = md.get("lo"), md.get("hi")
    left = "(" if md.get("lo_open") else "["
    right = ")" if md.get("hi_open") else "]"
    return f"{left}{'-inf' if lo is None else lo}, {'inf' if hi is None else hi}{right}"


def _check_range(key: str, value: float, md: typing.Mapping[str, Any]) -> None:
    lo, hi = md.get("lo"), md.get("hi")
    if not math.isfinite(value):
        allowed = "" if lo is None and hi is None else f"; allowed: {_range_text(md)}"
        raise ConfigError(f"{key} = {value!r} is not allowed: it must be a finite number{allowed}")
    bad = (
        (lo is not None and (value < lo or (md.get("lo_open") and value == lo)))
        or (hi is not None and (value > hi or (md.get("hi_open") and value == hi)))
    )
    if bad:
        raise ConfigError(f"{key} = {value!r} is out of range; allowed: {_range_text(md)}")


_HINTS: dict[type, dict[str, Any]] = {}


def _check_fields(obj: Any, section: str) -> None:
    """Type and range of every :func:`num` field of the section ``obj`` (the TOML path checks them too, with the exact key)."""
    cls = type(obj)
    hints = _HINTS.get(cls)
    if hints is None:
        hints = _HINTS[cls] = typing.get_type_hints(cls)
    name = getattr(obj, "name", None)
    where = f"{section} ({name})" if isinstance(name, str) else section
    for f in dataclasses.fields(obj):
        if "lo" not in f.metadata:
            continue
        key, value, tp = f"{where}.{f.name}", getattr(obj, f.name), hints[f.name]
        if isinstance(value, bool) or not isinstance(value, (int, float)) or (tp is int and not isinstance(value, int)):
            kind = "an integer" if tp is int else "a number"
            raise ConfigError(f"{key} = {value!r} must be {kind}; allowed: {_range_text(f.metadata)}")
        _check_range(key, float(value), f.metadata)


def _checked(section: str) -> Any:
    """Class decorator (put it under ``@dataclass``): the section checks its own fields when it is built.

    So a section made in code, or swapped in with :func:`replace`, is refused like a bad TOML value.
    A ``__post_init__`` of the class's own runs after the field checks.
    """

    def wrap(cls: Any) -> Any:
        own = cls.__dict__.get("__post_init__")

        def __post_init__(self: Any) -> None:
            _check_fields(self, section)
            if own is not None:
                own(self)

        cls.__post_init__ = __post_init__
        cls._section = section
        return cls

    return wrap


# --------------------------------------------------------------------------------------------
# The world (paper IV-A, DESIGN.md's table)
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
@_checked("sim")
class SimConfig:
    """Physics stepping."""

    gravity_m_s2: float = num(0.0, 100.0, doc="magnitude of gravity, acting along -z")
    physics_hz: float = num(240.0, 20000.0, doc="physics steps per simulated second")
    max_episode_s: float = num(0.1, 30.0, lo_open=True, doc="a throw ends after this long at the latest")
    solver_iterations: int = num(1, 1000)


@dataclass(frozen=True)
@_checked("table")
class TableConfig:
    length_m: float = num(0.5, 10.0)
    width_m: float = num(0.3, 5.0)
    height_m: float = num(0.1, 3.0, doc="playing surface above the floor")
    thickness_m: float = num(0.005, 0.2)
    restitution: float = num(0.0, 1.0)
    lateral_friction: float = num(0.0, 10.0)
    spinning_friction: float = num(0.0, 10.0)
    rolling_friction: float = num(0.0, 10.0)


@dataclass(frozen=True)
@_checked("net")
class NetConfig:
    enabled: bool
    height_m: float = num(0.0, 1.0, lo_open=True)
    overhang_m: float = num(0.0, 1.0, doc="how far the net reaches beyond each side line")
    thickness_m: float = num(0.001, 0.1)
    restitution: float = num(0.0, 1.0)


@dataclass(frozen=True)
@_checked("ball")
class BallConfig:
    radius_m: float = num(0.001, 0.2, lo_open=True)
    mass_kg: float = num(0.0, 1.0, lo_open=True)
    restitution: float = num(0.0, 1.0, doc="Bullet multiplies restitutions: 1.0 lets the surface decide")
    lateral_friction: float = num(0.0, 10.0, doc="Bullet multiplies frictions: 1.0 lets the surface decide")
    spinning_friction: float = num(0.0, 10.0)
    rolling_friction: float = num(0.0, 10.0)


@dataclass(frozen=True)
@_checked("air")
class AirConfig:
    """The ball's air forces: ``m dv/dt = m g - c_air v - ½ρ C_D A |v| v + ½ρ C_L A r (ω × v)``, ``dω/dt = -k_w ω``.

    A = π r². A term is off when its coefficient is zero (the paper's world: linear drag only).
    """

    c_air_n_s_m: float = num(0.0, 1.0, doc="linear drag coefficient, F = -c_air v")
    density_kg_m3: float = num(0.0, 10.0, doc="air density ρ")
    drag_coefficient: float = num(0.0, 5.0, doc="quadratic drag C_D")
    lift_coefficient: float = num(0.0, 5.0, doc="Magnus lift C_L, on r (ω × v)")
    spin_decay_1_s: float = num(0.0, 100.0, doc="in-flight spin decay k_w, dω/dt = -k_w ω")


@dataclass(frozen=True)
@_checked("camera")
class CameraConfig:
    rate_hz: float = num(0.0, 10000.0, lo_open=True)
    noise_std_m: float = num(0.0, 1.0, doc="std of Gaussian noise added to each coordinate")
    latency_s: float = num(0.0, 1.0, doc="delay between exposure and delivery of a sample")
    drop_probability: float = num(0.0, 1.0, hi_open=True, doc="chance that a frame is lost")
    outlier_probability: float = num(0.0, 1.0, hi_open=True, doc="chance that a frame reports a wrong detection far from the ball")
    outlier_distance_m: tuple[float, float]
    """A wrong detection lies this far (uniform in [low, high], m) from the ball, in a random direction."""
    clock_jitter_s: float = num(0.0, 0.01, doc="std of the error of a sample's time stamp (the exposure is on time)")


@dataclass(frozen=True)
@_checked("strike_window")
class StrikeWindowConfig:
    """The striking plane x = a and the rectangle of (y, z) on it where balls are met (paper III)."""

    plane_x_m: float = num(doc="x = a of the striking plane (must lie over the robot's half)")
    y_min_m: float = num()
    y_max_m: float = num()
    z_min_m: float = num(0.0, None, lo_open=True)
    z_max_m: float = num(0.0, None, lo_open=True)


@dataclass(frozen=True)
@_checked("arm.motors")
class MotorConfig:
    """One joint's motor (paper II-A): limits the URDF carries and the arm handle enforces."""

    name: str
    max_velocity_rad_s: float = num(0.0, 1000.0, lo_open=True)
    max_torque_n_m: float = num(0.0, 1000.0, lo_open=True)
    continuous: bool
    lower_rad: float = num(-2 * math.pi, 2 * math.pi, doc="ignored for continuous joints")
    upper_rad: float = num(-2 * math.pi, 2 * math.pi, doc="ignored for continuous joints")
    damping_n_m_s: float = num(0.0, 10.0, doc="viscous joint friction")


@dataclass(frozen=True)
@_checked("arm.links")
class LinkConfig:
    """Mass of one link: a tube (or box) plus the motor it carries; inertia follows from the shape."""

    name: str
    mass_kg: float = num(0.0, 20.0, lo_open=True)


@dataclass(frozen=True)
@_checked("arm")
class ArmConfig:
    """The 6-DOF arm of the paper's Fig. 1: J1 yaw, J2 shoulder, J3 elbow, J4-J6 paddle roll/pitch/yaw.

    Zero configuration: upper arm and forearm straight up, paddle handle along +x, face normal +z.
    The wrist is spherical (J4, J5, J6 axes meet at the wrist centre); the blade centre lies
    ``paddle_offset_m`` from it along the handle.
    """

    base_xyz_m: tuple[float, float, float]
    pedestal_size_m: float = num(0.01, 1.0, doc="side of the square pedestal the base stands on")
    base_height_m: float = num(0.0, 1.0, doc="from the pedestal top to the J2 axis")
    upper_arm_m: float = num(0.05, 2.0)
    forearm_m: float = num(0.05, 2.0)
    link_radius_m: float = num(0.005, 0.2)
    paddle_offset_m: float = num(0.0, 1.0, lo_open=True, doc="wrist centre to blade centre")
    blade_radius_m: float = num(0.02, 0.3)
    blade_thickness_m: float = num(0.002, 0.05)
    paddle_restitution: float = num(0.0, 1.0)
    paddle_lateral_friction: float = num(0.0, 10.0)
    links: tuple[LinkConfig, ...]
    motors: tuple[MotorConfig, ...]

    # The arm's limit vectors, derived here once (every module reads them from these, shape (6,) each,
    # in chain order J1..J6; fresh arrays, so a caller may scale them).
    @property
    def max_velocity_rad_s(self) -> np.ndarray:
        """Each motor's top speed (rad/s), as a numpy array (6,)."""
        return np.array([m.max_velocity_rad_s for m in self.motors])

    @property
    def max_torque_n_m(self) -> np.ndarray:
        """Each motor's peak torque (N m), as a numpy array (6,)."""
        return np.array([m.max_torque_n_m for m in self.motors])

    @property
    def lower_rad(self) -> np.ndarray:
        """Each joint's lower position limit (rad); -inf for a continuous joint."""
        return np.array([-np.inf if m.continuous else m.lower_rad for m in self.motors])

    @property
    def upper_rad(self) -> np.ndarray:
        """Each joint's upper position limit (rad); +inf for a continuous joint."""
        return np.array([np.inf if m.continuous else m.upper_rad for m in self.motors])

    @property
    def damping_n_m_s(self) -> np.ndarray:
        """Each joint's viscous friction (N m s/rad)."""
        return np.array([m.damping_n_m_s for m in self.motors])

    @property
    def continuous(self) -> np.ndarray:
        """Which joints turn without end (bool array (6,))."""
        return np.array([m.continuous for m in self.motors])


@dataclass(frozen=True)
@_checked("launcher")
class LauncherConfig:
    """How the launcher draws a throw: ``mode`` ``ranges`` (uniform p0, v0 and w0: the paper's narrow launcher)
    or ``whole_table`` (the throw is drawn by where it crosses the striking plane and bounces; see ``sim/launcher.py``).

    Spin is the ball's angular velocity about the world axes: for a ball flying toward the robot
    (-x), w_y > 0 is backspin (Magnus lifts it), w_y < 0 topspin, w_z sidespin. A spin range of
    zero width is not drawn (the generator's stream is then that of a spinless launcher).
    ``x_m`` and the spin ranges serve both modes; ``y_m``, ``z_m`` and the velocity ranges only ``ranges``.
    """

    mode: str
    """``whole_table`` or ``ranges``."""
    x_m: tuple[float, float]
    y_m: tuple[float, float]
    z_m: tuple[float, float]
    vx_m_s: tuple[float, float]
    vy_m_s: tuple[float, float]
    vz_m_s: tuple[float, float]
    spin_x_rad_s: tuple[float, float]
    spin_y_rad_s: tuple[float, float]
    spin_z_rad_s: tuple[float, float]
    whole_y_m: tuple[float, float]
    """``whole_table``: launch position's y (m), uniform."""
    whole_z_m: tuple[float, float]
    """``whole_table``: launch position's z (m), uniform."""
    whole_bounce_x_m: tuple[float, float]
    """``whole_table``: x of the bounce on the robot's half (m), uniform."""
    whole_speed_m_s: tuple[float, float]
    """``whole_table``: launch speeds kept (m/s); a draw outside is drawn again."""
    whole_window_margin_m: float = num(0.0, 0.2, doc="whole_table: crossings are drawn this far inside the strike window")
    whole_net_clearance_m: float = num(0.0, 0.5, doc="whole_table: the ball's bottom passes this far above the net")
    whole_max_draws: int = num(1, 100000, doc="whole_table: draws tried for one throw before giving up (an error)")

    def __post_init__(self) -> None:
        if self.mode not in LAUNCHER_MODES:
            raise ConfigError(f"launcher.mode = {self.mode!r} must be one of {', '.join(map(repr, LAUNCHER_MODES))}")


LAUNCHER_MODES: tuple[str, ...] = ("whole_table", "ranges")
"""``whole_table``: every ball playable over the whole strike window (the default); ``ranges``: the paper's narrow launcher."""


def with_launcher(cfg: Config, mode: str | None) -> Config:
    """``cfg`` with ``[launcher] mode`` set to ``mode`` (None: unchanged); ConfigError for an unknown mode."""
    if mode is None or mode == cfg.launcher.mode:
        return cfg
    return dataclasses.replace(cfg, launcher=dataclasses.replace(cfg.launcher, mode=mode))


# Sections used by the modules above the world.  Each module owns its section.


@dataclass(frozen=True)
@_checked("estimation")
class EstimationConfig:
    """Striking point estimation (paper III-A): the residual MLP, its training, its data, Table I."""

    # fields without a range first (a dataclass field without a default cannot follow one with)
    hidden_widths: tuple[int, ...]
    """Candidate hidden widths of the residual MLP; the one with the lowest validation MSE is kept."""
    target_scale_floor: tuple[float, float, float]
    """Smallest output scale of (delta_y m, delta_z m, delta_t s): a target constant up to rounding stays ~0."""
    train_on_net_hits: bool
    """Train on throws that touched the net before the plane too (the prior does not model them)."""
    lbfgs_iterations: int = num(1, 100000, doc="full-batch L-BFGS iterations per candidate width")
    lbfgs_history: int = num(1, 1000, doc="L-BFGS memory (pairs of past steps)")
    learning_rate: float = num(0.0, 10.0, lo_open=True, doc="L-BFGS step scale (1 with the strong-Wolfe line search)")
    output_margin: float = num(1.0, 10.0, doc="targets' half-range times this is tanh's +-1 (keeps targets off saturation)")
    train_threads: int = num(1, 256, doc="torch CPU threads while training (fixed: results do not depend on the machine)")
    val_fraction: float = num(0.0, 1.0, lo_open=True, hi_open=True, doc="share of the non-test throws for validation")
    test_throws: int = num(1, 10000000, doc="held-out throws for the test metrics and Table I")
    collect_throws: int = num(1, 10000000, doc="default size of the residual dataset (reproduce)")
    collect_batch_throws: int = num(1, 100000, doc="throws per fresh world in a collection (fixes the file's bits)")
    r2_min_std_m: float = num(0.0, 1.0, doc="Table I prints R2 as n/a when a target's std on the test set is below this")

    def __post_init__(self) -> None:
        if not self.hidden_widths or any(isinstance(w, bool) or not 1 <= w <= 4096 for w in self.hidden_widths):
            raise ConfigError(
                f"estimation.hidden_widths = {list(self.hidden_widths)} must be a non-empty list of integers in [1, 4096]"
            )
        if any(not (math.isfinite(f) and f > 0.0) for f in self.target_scale_floor):
            raise ConfigError(f"estimation.target_scale_floor = {list(self.target_scale_floor)} must be 3 positive numbers")


@dataclass(frozen=True)
@_checked("planning")
class PlanningConfig:
    planner: str
    pre_strike_normal: tuple[float, float, float]
    pre_strike_handle: tuple[float, float, float]
    acceleration_limit_rad_s2: tuple[float, ...]
    """Per-joint acceleration limit of the timed trajectory (rad/s^2), 6 values (measured: see paper.toml)."""
    whole_table_acceleration_cap_rad_s2: tuple[float, ...]
    """Under the whole-table launcher with torque-aware timing: per-joint acceleration never exceeded (rad/s^2), 6 values."""
    whole_table_hand_by_time: bool
    """Whole-table launcher: when the first hand's move would arrive too late, the other hand's faster move is taken."""
    same_turn_joints: tuple[int, ...]
    """0-based continuous joints whose goal stays in the current turn (J2, J3: through +-pi the arm
    would pass through its pedestal / the elbow through its fold)."""
    planning_time_s: float = num(0.0, 10.0, lo_open=True, doc="wall-time budget of one OMPL solve")
    max_states_checked: int = num(0, 10**7, doc="the agent's OMPL solve ends once it has checked this many configurations "
                                  "(counted work: the same answer on any machine), planning_time_s then a safety net "
                                  "only; 0: the time limit only")
    velocity_scale: float = num(0.0, 1.0, lo_open=True, doc="fraction of each joint's velocity limit")
    arrival_margin_s: float = num(0.0, 1.0, doc="the paddle must be at p_s this long before the ball")
    collision_margin_m: float = num(0.0, 0.2, doc="clearance every point of the arm keeps along a planned motion")
    collision_step_m: float = num(0.001, 0.2, doc="largest move of any point of the arm between two checked configurations")
    range_rad: float = num(0.0, 100.0, doc="tree planners' step (OMPL's range); 0 keeps OMPL's default")
    ompl_seed: int = num(1, 2**31 - 2, doc="OMPL's seed when the caller passes no generator")
    ik_tolerance_m: float = num(0.0, 0.1, lo_open=True, doc="an IK answer further than this from p_s is refused")
    ik_tolerance_rad: float = num(0.0, 1.0, lo_open=True, doc="an IK answer turned further than this from theta_d is refused")
    backhand_below_y_m: float = num(-10.0, 10.0, doc="a striking point left of this y gets the backhand first (planning/hands.py)")
    whole_table_backhand_below_y_m: float = num(-10.0, 10.0, doc="whole-table launcher: backhand_below_y_m's place (planning/"
                                                "hands.py); backhand_below_y_m's value: the same choice")
    whole_table_torque_share: float = num(0.0, 1.0, doc="whole-table launcher: moves are timed to ask at most this share of each "
                                          "motor's peak torque of the arm's model (0: the fixed acceleration limits)")


@dataclass(frozen=True)
@_checked("control")
class ControlConfig:
    kp: tuple[float, ...]
    """Trajectory tracking (control/tracking.py, computed torque): stiffness per joint (1/s^2)."""
    kd: tuple[float, ...]
    """Damping per joint (1/s)."""
    ki: tuple[float, ...]
    """Integral gain per joint (1/s^3)."""
    control_hz: float = num(1.0, 20000.0, doc="the controllers' rate: the robot reads its sensors and commands its drives at "
                            "these ticks, the drives hold each command to the next (a whole fraction of sim.physics_hz)")
    track_integral_limit_rad_s: float = num(0.0, 10.0, doc="the tracking integral of each joint's error is clamped to this")
    track_settle_m: float = num(0.0, 0.1, lo_open=True, doc="settled: the paddle stays within this of the trajectory's end pose")
    track_hold_s: float = num(0.0, 10.0, doc="how long the execution check holds the final pose after the trajectory")
    strike_kp: float = num(0.0, None, doc="hitting PID on J4-J6 velocity error: acceleration per rad/s of error (1/s)")
    strike_ki: float = num(0.0, None, doc="hitting PID integral gain (1/s^2)")
    strike_kd: float = num(0.0, None, doc="hitting PID derivative gain (dimensionless: rad/s^2 per rad/s^2)")
    strike_lead_s: float = num(0.0, 1.0, doc="the swing starts this long before the predicted t_s")
    strike_swing_s: float = num(0.0, 1.0, lo_open=True, doc="J4-J6 brake this long after the swing started")
    strike_hold_kp: float = num(0.0, None, doc="PD holding the pose (J1-J3 in the swing, all joints otherwise), 1/s^2")
    strike_hold_kd: float = num(0.0, None, doc="its damping gain, 1/s")
    strike_brake_margin_rad: float = num(0.0, 1.0, doc="a braking J5/J6 comes to rest at least this far inside its range")
    strike_brake_accel_fraction: float = num(0.0, 1.0, lo_open=True, doc="share of the model's peak deceleration the limit guard counts on")
    strike_velocity_margin: float = num(0.0, 0.5, hi_open=True, doc="commanded velocities stay within (1 - this) of top speed")
    strike_rest_speed_rad_s: float = num(0.0, 10.0, lo_open=True, doc="a braking joint below this speed holds where it is")
    strike_integral_band_rad_s: float = num(0.0, 100.0, doc="the PID integrates only within this much of the target speed")


@dataclass(frozen=True)
@_checked("strike")
class StrikeConfig:
    n_estimators: int = num(1, 100000)
    omega_fraction: float = num(0.0, 1.0, lo_open=True, doc="random strike velocities span this share of limits")
    target_margin_m: float = num(0.0, 1.0, doc="landing targets keep this far inside the table's edges")
    target_net_margin_m: float = num(0.0, 1.0, doc="landing targets keep this far beyond the net")
    collect_batch_throws: int = num(1, 100000, doc="strikes per fresh world in a collection (fixes the file's bits)")
    test_fraction: float = num(0.0, 1.0, lo_open=True, hi_open=True, doc="held-out share of strikes for metrics and Table II")
    min_samples_leaf: int = num(1, 1000, doc="the forest's smallest leaf (1 = scikit-learn's default, fully grown trees)")
    omega_sampling: str
    """Random strikes: ``uniform`` (+-omega_fraction of each top speed, the paper's) or ``family`` (the ranges below)."""
    omega_low_rad_s: tuple[float, float, float]
    """``family`` sampling: lower ends of the uniform J4-J6 velocity draws (rad/s)."""
    omega_high_rad_s: tuple[float, float, float]
    """``family`` sampling: upper ends (rad/s)."""
    aim_yaw_rad: tuple[float, float]
    """Random strikes: the range of the paddle's yaw offset (about the world's z) from the base pre-strike rotation."""
    aim_tilt_rad: tuple[float, float]
    """Random strikes: the range of the paddle's tilt offset (about its handle) from the base pre-strike rotation."""
    aim_base_share: float = num(0.0, 1.0, doc="share of random strikes at the base pre-strike rotation (the paper's fixed θ_d)")
    planner: str
    """What the robot aims with: ``aim`` (orientation and ω, :mod:`ttrobot.strike.aim`) or ``forest`` (the paper's RF over ω)."""
    aim_hidden: int = num(4, 1024, doc="the aim model's hidden width (two tanh layers)")
    aim_epochs: int = num(1, 100000, doc="the aim model's full-batch Adam steps")
    aim_ensemble: int = num(1, 16, doc="landing MLPs averaged (seeds of the same fit)")
    aim_net_clearance_m: float = num(0.0, 0.5, doc="the aim keeps the ball's centre this far above the net's top + r")
    aim_candidates: int = num(16, 100000, doc="actions the aim search scores per decision")
    aim_guide_rows: int = num(0, 100000, doc="the guided search scores the guide's this many best candidates (and its "
                              "inverse's action) instead of all aim_candidates; 0: the full search (strike.aim_guide)")
    aim_guide_contexts: int = num(0, 1000000, doc="balls x targets the guide learns the full search's answers on "
                                  "(`train aim`); 0: no guide")
    aim_guide_hidden: int = num(4, 1024, doc="the guide's MLPs' hidden width (two tanh layers)")
    aim_guide_epochs: int = num(1, 10000, doc="the guide's passes over its contexts (Adam, minibatches of 512)")
    aim_refine: str
    """How stage A's aim search (and stage C's at a base pose) refines its best candidate: ``sampled`` (two fixed
    perturbation sets around it, 2 x 64 actions) or ``gauss_newton`` (the cost's terms by forward differences,
    Levenberg-Marquardt steps: :meth:`ttrobot.strike.aim.AimPlanner._newton`). The guide's training labels are always
    the sampled full search's."""
    aim_refine_steps: int = num(1, 100, doc="Gauss-Newton iterations at stage A (and at stage C from a base pose)")
    aim_refine_held: str
    """How stage C chooses omega, the orientation held: ``gauss_newton`` (from stage A's action, ``aim_refine_steps_held``
    iterations; at a base pose, from the best of ``aim_held_candidates``) or ``sampled`` (the 65-action local set, and at
    a base pose 128 candidates and two perturbation sets, of before)."""
    aim_refine_steps_held: int = num(1, 100, doc="Gauss-Newton iterations at stage C from stage A's action (omega only)")
    aim_held_candidates: int = num(1, 100000, doc="stage C at a base pose by Gauss-Newton: omega candidates scored, the "
                                   "best refined (aim_refine_steps iterations)")
    whole_table_omega_low_rad_s: tuple[float, float, float]
    """``family`` sampling under the whole-table launcher (``[launcher] mode``): lower ends (rad/s, a forehand's)."""
    whole_table_omega_high_rad_s: tuple[float, float, float]
    """``family`` sampling under the whole-table launcher: upper ends (rad/s)."""
    whole_table_contact_advance_s: float = num(-1.0, 0.1, doc="under the whole-table launcher the blade waits where the ball "
                                               "meets its face this long before t_s (strike.aim_prior.blade_point); < 0: at p_s")
    whole_table_contact_drop_m: float = num(0.0, 0.1, doc="and this much lower (the swing lifts the blade about as much by "
                                            "the contact)")

    def __post_init__(self) -> None:
        if self.omega_sampling not in ("uniform", "family"):
            raise ConfigError(f"strike.omega_sampling = {self.omega_sampling!r} must be 'uniform' or 'family'")
        if self.planner not in ("aim", "forest"):
            raise ConfigError(f"strike.planner = {self.planner!r} must be 'aim' or 'forest'")
        for key in ("aim_refine", "aim_refine_held"):
            if getattr(self, key) not in ("gauss_newton", "sampled"):
                raise ConfigError(f"strike.{key} = {getattr(self, key)!r} must be 'gauss_newton' or 'sampled'")
        for key, (lo, hi) in (("aim_yaw_rad", self.aim_yaw_rad), ("aim_tilt_rad", self.aim_tilt_rad)):
            if not (math.isfinite(lo) and math.isfinite(hi) and -1.0 <= lo <= hi <= 1.0):
                raise ConfigError(f"strike.{key} = [{lo!r}, {hi!r}] must be finite, low <= high, within [-1, 1] rad")
        for pre in ("", "whole_table_"):
            for i, (lo, hi) in enumerate(zip(getattr(self, f"{pre}omega_low_rad_s"), getattr(self, f"{pre}omega_high_rad_s"))):
                if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
                    raise ConfigError(f"strike.{pre}omega_low_rad_s[{i}] = {lo!r} must be finite and <= "
                                      f"strike.{pre}omega_high_rad_s[{i}] = {hi!r}")


@dataclass(frozen=True)
@_checked("agent")
class AgentConfig:
    decision_budget_s: float = num(0.0, 1.0, doc="simulated time charged for stage A")
    strike_budget_s: float = num(0.0, 1.0, doc="simulated time charged for stage C")
    decision_aim_tries: int = num(1, 16, doc="stage A: the aim planner's orientations tried per hand (best first)")
    decision_max_plans: int = num(1, 32, doc="stage A: at most this many contact-ready plans (aimed faces and fallbacks)")
    decision_deadline_share: float = num(0.0, 1.0, lo_open=True, doc="stage A tries no further candidate once this "
                                         "share of decision_budget_s is spent by its counted work (the decision_*_cost_s "
                                         "charges; no clock): a safety net")
    decision_base_cost_s: float = num(0.0, 1.0, doc="stage A's guard charges the estimate and the decision's own work this "
                                      "much (a count, not a clock: agent._spent)")
    decision_plan_cost_s: float = num(0.0, 1.0, doc="... each contact-ready plan (IK, straight motion or OMPL, timing, the "
                                      "blade's point) this much")
    decision_aim_cost_s: float = num(0.0, 1.0, doc="... each aim search (its coarse pass and first face's refinement) and "
                                     "each further face drawn this much")
    ready_q_rad: tuple[float, ...]
    whole_table_ready_q_rad: tuple[float, ...]
    """The ready pose under the whole-table launcher (``ready_pose``); ``ready_q_rad`` stays the IK branch reference."""
    estimator: str
    """``tracking`` (every sample, flight fit; commit early, correct late) or ``paper`` (two samples, the paper's)."""
    tracking_residual: bool
    """The tracking estimator adds the paper's residual MLP to its pre-bounce prediction."""
    decide_std_m: float = num(0.0, 1.0, lo_open=True, doc="tracking: move once p_s's std (y and z) is below this")
    decide_latest_s: float = num(0.0, 2.0, lo_open=True, doc="tracking: move at the latest this long before the predicted t_s")
    correction_budget_s: float = num(0.0, 1.0, doc="simulated time charged for each correction of the moving target")
    correction_period_s: float = num(0.0, 1.0, doc="at most one correction per this long")
    correction_min_shift_m: float = num(0.0, 1.0, doc="a new estimate moves the target only when p_s moved this far")
    aim_margin_s: float = num(0.0, 1.0, doc="tracking: the strike velocity is fixed this long before the strike budget ends at the trigger")
    tracking_arrival_margin_s: float = num(0.0, 1.0, doc="tracking: the arm is in place this long before the ball")
    whole_table_last_resort_margin_s: float = num(0.0, 1.0, doc="tracking, whole-table launcher: when no move of stage A "
                                                  "arrives by tracking_arrival_margin_s, the fastest tried is taken if it "
                                                  "arrives this long before the ball (0: off; never less than "
                                                  "control.strike_lead_s + strike_budget_s + aim_margin_s, when the strike "
                                                  "velocity is fixed)")
    correction_torque_share: float = num(0.0, 1.0, doc="tracking: a correction's sum with the moving trajectory asks at "
                                         "most this share of every motor's peak torque of the arm's own model, within "
                                         "[planning] whole_table_acceleration_cap_rad_s2 (0: the fixed limits, 1.3 x "
                                         "acceleration_limit_rad_s2, and no torque check)")

    def __post_init__(self) -> None:
        if self.estimator not in ("tracking", "paper"):
            raise ConfigError(f"agent.estimator = {self.estimator!r} must be 'tracking' or 'paper'")


@dataclass(frozen=True)
class Config:
    sim: SimConfig
    table: TableConfig
    net: NetConfig
    ball: BallConfig
    air: AirConfig
    camera: CameraConfig
    strike_window: StrikeWindowConfig
    arm: ArmConfig
    launcher: LauncherConfig
    estimation: EstimationConfig
    planning: PlanningConfig
    control: ControlConfig
    strike: StrikeConfig
    agent: AgentConfig

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):  # sections another module adds without @_checked are checked here
            section = getattr(self, f.name)
            if dataclasses.is_dataclass(section) and not hasattr(type(section), "_section"):
                _check_fields(section, f.name)
        _check_cross(self)
        _check_semantics(self)

    def to_dict(self) -> dict[str, Any]:
        """Plain nested dict (tuples as lists), the same shape as the TOML."""
        return _to_plain(dataclasses.asdict(self))

    def hash(self) -> str:
        """A short hash of every value: models and datasets record it to detect another config.

        Computed once per instance (a frozen config of frozen sections; ~0.5 ms, and the evaluations ask per
        episode): :meth:`replace` makes a new instance, with its own."""
        got = self.__dict__.get("_hash")
        if got is None:
            got = short_hash(self.to_dict())
            object.__setattr__(self, "_hash", got)
        return got

    def world_hash(self) -> str:
        """Hash of the world's *physics* (sim, table, net, ball, air, strike window, arm), for models of the world.

        A model made under another physics is refused. Camera and launcher are *conditions*
        (:meth:`conditions`), not physics: a model may be used under others, and the caller says so.
        """
        d = self.to_dict()
        world = {k: d[k] for k in PHYSICS_SECTIONS}
        return short_hash(world)

    def conditions(self) -> dict[str, Any]:
        """The sensing and throwing conditions (``[camera]``, ``[launcher]``) as a plain dict."""
        d = self.to_dict()
        return {k: d[k] for k in CONDITION_SECTIONS}

    def conditions_hash(self) -> str:
        """Hash of :meth:`conditions`; a model's card records it beside its ``world_hash``."""
        return short_hash(self.conditions())


PHYSICS_SECTIONS: tuple[str, ...] = ("sim", "table", "net", "ball", "air", "strike_window", "arm")
"""Sections a model is made for: another value is another physics, and the model is refused."""
CONDITION_SECTIONS: tuple[str, ...] = ("camera", "launcher")
"""Sections a model may be used under other values of (a robustness study): noted, not refused."""


def conditions_difference(card_conditions: Any, cfg: Config) -> list[str]:
    """What differs between the conditions a model's card records and ``cfg``'s, as ``section.key: was -> now``.

    Empty when they agree or when the card records none (a model made before conditions were recorded).
    """
    if not isinstance(card_conditions, dict):
        return []
    now = cfg.conditions()
    out = []
    for sec in CONDITION_SECTIONS:
        was, cur = card_conditions.get(sec, {}), now[sec]
        if not isinstance(was, dict):
            continue
        for k in sorted(set(was) & set(cur)):  # a key the card lacks did not exist when the model was made
            if was[k] != cur[k]:
                out.append(f"{sec}.{k}: {was.get(k)} -> {cur.get(k)}")
    return out


def _to_plain(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _to_plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_to_plain(v) for v in obj]
    return obj


# --------------------------------------------------------------------------------------------
# Loading
# --------------------------------------------------------------------------------------------


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", str(tp))


def _convert(key: str, value: Any, tp: Any, md: typing.Mapping[str, Any]) -> Any:
    origin = typing.get_origin(tp)
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise ConfigError(f"{key} must be a table [{key}], got {value!r}")
        return _build(tp, value, key)
    if origin is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{key} = {value!r} must be a list")
        if len(args) == 2 and args[1] is Ellipsis:
            elem_types = [args[0]] * len(value)
        else:
            if len(value) != len(args):
                raise ConfigError(f"{key} = {value!r} must be a list of {len(args)} values")
            elem_types = list(args)
        return tuple(_convert(f"{key}[{i}]", v, t, {}) for i, (v, t) in enumerate(zip(value, elem_types)))
    if origin in (typing.Union, types.UnionType):
        raise ConfigError(f"internal: union type for {key}")
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{key} = {value!r} must be true or false")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{key} = {value!r} must be an integer; allowed: {_range_text(md)}")
        _check_range(key, value, md)
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{key} = {value!r} must be a number; allowed: {_range_text(md)}")
        _check_range(key, float(value), md)
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{key} = {value!r} must be a string")
        return value
    raise ConfigError(f"internal: unsupported type {_type_name(tp)} for {key}")


def _build(cls: Any, data: dict[str, Any], prefix: str) -> Any:
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        where = f"[{prefix}]" if prefix else "the top level"
        raise ConfigError(
            f"unknown key {prefix + '.' if prefix else ''}{unknown[0]} in {where}; "
            f"allowed keys: {', '.join(fields)}"
        )
    missing = [n for n in fields if n not in data]
    if missing:
        raise ConfigError(f"missing key {prefix + '.' if prefix else ''}{missing[0]}; add it to the config")
    kwargs = {}
    for name, f in fields.items():
        key = f"{prefix}.{name}" if prefix else name
        tp = hints[name]
        value = data[name]
        args = typing.get_args(tp)
        if typing.get_origin(tp) is tuple and args and dataclasses.is_dataclass(args[0]):
            if not isinstance(value, list):
                raise ConfigError(f"{key} must be an array of tables [[{key}]]")
            kwargs[name] = tuple(_build(args[0], v, f"{key}[{i}]") for i, v in enumerate(value))
        else:
            kwargs[name] = _convert(key, value, tp, f.metadata)
    return cls(**kwargs)


def _check_cross(c: Config) -> None:
    """Relations between sections that no single field's range can express."""
    sw, t = c.strike_window, c.table
    if not 0.0 < sw.plane_x_m < t.length_m / 2:
        raise ConfigError(
            f"strike_window.plane_x_m = {sw.plane_x_m!r} is outside the robot's half of the table; "
            f"allowed: (0, {t.length_m / 2})"
        )
    if not 0.0 <= sw.y_min_m < sw.y_max_m <= t.width_m:
        raise ConfigError(
            f"strike_window y range [{sw.y_min_m}, {sw.y_max_m}] must be increasing and within "
            f"the table's width [0, {t.width_m}]"
        )
    if not sw.z_min_m < sw.z_max_m:
        raise ConfigError(f"strike_window z range [{sw.z_min_m}, {sw.z_max_m}] must be increasing")
    if c.arm.base_xyz_m[0] >= 0.0:
        raise ConfigError(
            f"arm.base_xyz_m = {list(c.arm.base_xyz_m)} must stand behind the robot's end line (x < 0)"
        )
    if len(c.arm.motors) != 6 or len(c.arm.links) != 6:
        raise ConfigError(
            f"arm needs 6 [[arm.motors]] and 6 [[arm.links]], got {len(c.arm.motors)} and {len(c.arm.links)}"
        )
    for i, m in enumerate(c.arm.motors):
        if not m.continuous and not m.lower_rad < m.upper_rad:
            raise ConfigError(
                f"arm.motors[{i}] ({m.name}): lower_rad {m.lower_rad} must be below upper_rad {m.upper_rad}"
            )
    for name, val in dataclasses.asdict(c.launcher).items():
        if not isinstance(val, (list, tuple)):
            continue
        lo, hi = val
        if lo > hi:
            raise ConfigError(f"launcher.{name} = [{lo}, {hi}] must be [low, high] with low <= high")
    lw = c.launcher
    if not sw.plane_x_m < lw.whole_bounce_x_m[0] and lw.whole_bounce_x_m[1] < t.length_m / 2:
        raise ConfigError(f"launcher.whole_bounce_x_m = {list(lw.whole_bounce_x_m)} must lie on the robot's half, "
                          f"beyond the striking plane: within ({sw.plane_x_m}, {t.length_m / 2})")
    if not 0.0 < lw.whole_speed_m_s[0]:
        raise ConfigError(f"launcher.whole_speed_m_s = {list(lw.whole_speed_m_s)} must be positive speeds (m/s)")
    if not c.launcher.x_m[0] > t.length_m / 2:
        raise ConfigError(f"launcher.x_m = {list(c.launcher.x_m)} must lie over the opponent's half (x > {t.length_m / 2})")
    for name in ("kp", "kd", "ki"):
        gains = getattr(c.control, name)
        if len(gains) != 6 or any(g < 0 or not math.isfinite(g) for g in gains):
            raise ConfigError(f"control.{name} = {list(gains)} must be 6 finite non-negative gains")
    acc = c.planning.acceleration_limit_rad_s2
    if len(acc) != 6 or any(not (math.isfinite(x) and x > 0) for x in acc):
        raise ConfigError(f"planning.acceleration_limit_rad_s2 = {list(acc)} must be 6 finite positive limits (rad/s^2)")
    if any(not 0 <= j < 6 for j in c.planning.same_turn_joints):
        raise ConfigError(f"planning.same_turn_joints = {list(c.planning.same_turn_joints)} must be joint indices 0-5")
    if len(c.agent.ready_q_rad) != 6:
        raise ConfigError(f"agent.ready_q_rad = {list(c.agent.ready_q_rad)} must hold 6 joint angles")
    if len(c.agent.whole_table_ready_q_rad) != 6 or not all(math.isfinite(x) for x in c.agent.whole_table_ready_q_rad):
        raise ConfigError(f"agent.whole_table_ready_q_rad = {list(c.agent.whole_table_ready_q_rad)} must hold 6 finite joint angles")
    cap = c.planning.whole_table_acceleration_cap_rad_s2
    if len(cap) != 6 or not all(math.isfinite(x) and x > 0 for x in cap):
        raise ConfigError(f"planning.whole_table_acceleration_cap_rad_s2 = {list(cap)} must be 6 finite positive limits (rad/s^2)")
    lo, hi = c.camera.outlier_distance_m
    if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 <= lo <= hi <= 10.0):
        raise ConfigError(f"camera.outlier_distance_m = {list(c.camera.outlier_distance_m)} must be [low, high] "
                          "with 0 <= low <= high <= 10 (m)")
    ratio = c.sim.physics_hz / c.control.control_hz
    if c.control.control_hz > c.sim.physics_hz or abs(ratio - round(ratio)) > 1e-9 * ratio:
        raise ConfigError(
            f"control.control_hz = {c.control.control_hz} must divide sim.physics_hz = {c.sim.physics_hz} into a whole "
            "number of physics steps per control tick (e.g. 960, 480, 320 or 240 at 960 Hz)"
        )
    if c.camera.rate_hz > c.sim.physics_hz:
        raise ConfigError(
            f"camera.rate_hz = {c.camera.rate_hz} exceeds sim.physics_hz = {c.sim.physics_hz}; "
            "the camera cannot sample faster than the physics steps"
        )


def _check_semantics(c: Config) -> None:
    """Configs whose every value is in range but whose world cannot work: each refused with what to change."""
    _check_pre_strike(c.planning)
    _check_camera_in_time(c)
    _check_reach(c)
    _check_omega_family(c)


def _norm(v: tuple[float, ...]) -> float:
    return math.sqrt(sum(x * x for x in v))


def _check_pre_strike(p: PlanningConfig) -> None:
    n, h = p.pre_strike_normal, p.pre_strike_handle
    for key, v in (("pre_strike_normal", n), ("pre_strike_handle", h)):
        if not all(math.isfinite(x) for x in v) or _norm(v) < 1e-9:
            raise ConfigError(f"planning.{key} = {list(v)} has no direction (zero or not finite); give a non-zero "
                              "vector (the paddle's face normal / handle direction in the world frame)")
    cos = abs(sum(a * b for a, b in zip(n, h))) / (_norm(n) * _norm(h))
    if cos > 1.0 - 1e-9:
        raise ConfigError(f"planning.pre_strike_handle = {list(h)} is parallel to planning.pre_strike_normal = {list(n)}; "
                          "the handle must lie across the face: give a handle at right angles to the normal")


def fastest_arrival_s(c: Config) -> float | None:
    """A lower bound on the time from the launch to the striking plane over the launcher's ranges (s).

    The drag-free straight run from the nearest launch x at the fastest vx: drag only slows the
    ball, so no throw arrives earlier. None when no throw comes toward the robot (vx >= 0).
    """
    vx = -c.launcher.whole_speed_m_s[1] if c.launcher.mode == "whole_table" else c.launcher.vx_m_s[0]
    if vx >= 0.0:
        return None
    return (c.launcher.x_m[0] - c.strike_window.plane_x_m) / -vx


def _check_camera_in_time(c: Config) -> None:
    """The robot needs two camera samples delivered before the ball reaches the plane."""
    t_arrive = fastest_arrival_s(c)
    if t_arrive is None:
        return
    cam = c.camera
    t_second = 1.0 / cam.rate_hz + cam.latency_s
    if t_second < t_arrive:
        return
    if cam.latency_s >= t_arrive:
        todo = f"lower camera.latency_s below {t_arrive:.3g} s"
    else:
        todo = f"raise camera.rate_hz above {1.0 / (t_arrive - cam.latency_s):.3g} Hz (or lower camera.latency_s)"
    raise ConfigError(
        f"camera.rate_hz = {cam.rate_hz:g} with camera.latency_s = {cam.latency_s:g} delivers the second camera sample "
        f"{t_second:.3g} s after the launch, but the fastest throw of [launcher] reaches the striking plane "
        f"x = {c.strike_window.plane_x_m:g} m after {t_arrive:.3g} s: the robot could never estimate it; {todo}"
    )


def _check_reach(c: Config) -> None:
    """Every corner of the strike window must lie within the arm's reach of its shoulder (J2 axis)."""
    a, sw = c.arm, c.strike_window
    shoulder = (a.base_xyz_m[0], a.base_xyz_m[1], a.base_xyz_m[2] + a.base_height_m)
    reach = a.upper_arm_m + a.forearm_m + a.paddle_offset_m
    for y in (sw.y_min_m, sw.y_max_m):
        for z in (sw.z_min_m, sw.z_max_m):
            d = _norm((sw.plane_x_m - shoulder[0], y - shoulder[1], z - shoulder[2]))
            if d > reach:
                raise ConfigError(
                    f"the arm cannot reach the strike window: its corner (x {sw.plane_x_m:g}, y {y:g}, z {z:g}) m is "
                    f"{d:.3f} m from the shoulder, beyond the arm's reach arm.upper_arm_m + arm.forearm_m + "
                    f"arm.paddle_offset_m = {reach:.3f} m; lengthen the arm, move arm.base_xyz_m closer, "
                    "or shrink [strike_window]"
                )


def _check_omega_family(c: Config) -> None:
    """``family`` random strikes must stay within J4-J6's top speeds."""
    if c.strike.omega_sampling != "family":
        return
    for pre in ("", "whole_table_"):
        for i, m in enumerate(c.arm.motors[3:6]):
            lo, hi = getattr(c.strike, f"{pre}omega_low_rad_s")[i], getattr(c.strike, f"{pre}omega_high_rad_s")[i]
            if max(abs(lo), abs(hi)) > m.max_velocity_rad_s:
                raise ConfigError(
                    f"strike.{pre}omega_low_rad_s[{i}] = {lo:g} / strike.{pre}omega_high_rad_s[{i}] = {hi:g} rad/s exceed "
                    f"{m.name}'s top speed {m.max_velocity_rad_s:g} rad/s; keep both within it"
                )


def config_from_dict(data: dict[str, Any]) -> Config:
    """Build and validate a :class:`Config` from a nested dict (the parsed TOML)."""
    cfg: Config = _build(Config, data, "")
    return cfg


def load_config(path: str | Path | None = None) -> Config:
    """Load a TOML config (the packaged ``paper.toml`` when ``path`` is None)."""
    p = Path(path) if path is not None else DEFAULT_CONFIG_PATH
    if p.is_dir():
        raise ConfigError(f"config {p} is a directory; pass --config with a TOML file such as configs/paper.toml")
    if not p.is_file():
        raise ConfigError(f"config file {p} does not exist; pass --config with a TOML file such as configs/paper.toml")
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"config file {p} is not valid TOML: {exc}") from None
    try:
        return config_from_dict(data)
    except ConfigError as exc:
        raise ConfigError(f"{p}: {exc}") from None


def replace(cfg: Config, **sections: Any) -> Config:
    """A copy of ``cfg`` with whole sections replaced (validated again)."""
    return dataclasses.replace(cfg, **sections)
