"""Aim anywhere: choose the paddle's pre-strike orientation and the wrist velocities per target, from a learned landing model.

The paper's planner maps (v0, p_s, p_L) straight to omega4..6 with the paddle's orientation fixed
(its θ_d), so it reaches only a band of the opponent's half and, asked for the inverse, averages
strikes that land alike. This planner learns the *forward* map instead, which is a function (one
action lands in one place), and inverts it by search when it decides:

* the **action** is the paddle's orientation offset from the base pre-strike rotation (yaw about the
  world's z, tilt about the handle: :func:`ttrobot.planning.kinematics.offset_rotation`) and the
  wrist velocities omega4..6;
* a **physics prior** (:mod:`ttrobot.strike.aim_prior`) computes the landing and the height at the net of
  every action from the ball reflected off the moving paddle (the incoming velocity flown by the world's
  flight model from the first camera sample and v0; the contact-ready pose by IK; the hitting controller's
  swing; restitution and friction fitted to the strike data);
* the **landing model** is a small ensemble of MLPs (``[strike] aim_ensemble`` seeds, averaged),
  (v0, p_s[, the ball at the plane], action, the prior's landing and net height) -> the landing's residual from the
  prior (x, y), trained
  in PyTorch on the strike data (which vary both; :mod:`ttrobot.strike.aim_train`) and run in
  numpy here (the search in float32, the precision it was trained in: :meth:`LandingMLP.fast`); its weights are
  safetensors beside a JSON card (no code runs on load);
* a **net clearance model** (the same MLP, over every strike that reached the net, those that
  touched it too) predicts how high the ball's centre passes the net's front plane, which the
  landing model, trained on balls that came down clear, cannot say;
* the **search** (:meth:`AimPlanner.aims`) scores a fixed Latin-hypercube set of actions inside the
  data's action box for the target (squared landing error plus a cost on passing lower than the net's top + r + a margin), keeps
  the best, and refines it twice around itself (fixed perturbation sets: a decision is a pure
  function of its inputs). A small cost on the distance
  from the box's centre breaks ties toward actions the data cover densely;
* the search's **guide** (:mod:`ttrobot.strike.aim_guide`, learnt from that search's own answers) picks which
  candidates to score and proposes one action of its own (:meth:`AimPlanner.guided`, ``[strike] aim_guide_rows``);
* the cost is a sum of squares (the landing's miss, the net's shortfall, the ensemble's spread, the tie-break), so
  **Gauss-Newton** (:meth:`AimPlanner._newton`: a forward-difference Jacobian of its terms, four Levenberg-Marquardt
  steps an iteration) can refine an action too. Stage C re-aims stage A's action for the latest estimate by one
  iteration in omega (7 actions, not a local set of 65: ``[strike] aim_refine_held``); stage A keeps the sampled
  refinement (``aim_refine``), because Gauss-Newton there, though it finds a lower predicted cost, returned fewer
  balls in play (README "Stage C by Gauss-Newton").

**Feature sets** (:data:`FEATURE_SETS`, the world's by :func:`feature_set_for`): ``base`` is what the paper's
planner sees (v0, p_s); ``spin`` adds what the tracking estimator knows of the ball at the plane, its incoming
velocity v_s and spin w_s (:data:`BALL_FEATURES`), for a world whose air has lift: there the ball reaches the paddle
spinning and the spin changes how it leaves it, which v0 and p_s cannot say. The card names the features; a
planner serves the set it was trained on.

Stage A (the agent's decision) takes the best action whose orientation the arm reaches (IK and
the planning scene, tried in the order :meth:`AimPlanner.aims` yields them); stage C re-chooses
only omega for the latest estimate, the orientation held (:meth:`AimPlanner.try_plan` with ``offset``).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from ttrobot.config import Config
from ttrobot.errors import InputError, ModelError, Refusal
from ttrobot.files import check_card_files, read_model_card
from ttrobot.planning.hands import OMEGA_MIRROR, Hand, mirror_offset, mirror_y_m
from ttrobot.strike._aim_kernel import damped_steps, difference_rows, held_newton, search_cost
from ttrobot.strike.aim_guide import SearchGuide
from ttrobot.strike.aim_prior import CONSTANTS, PRIOR_OUTPUTS, StrikePrior, incoming_velocity
from ttrobot.strike.features import strike_hash
from ttrobot.strike.targets import check_target, opponent_half

WEIGHTS_FILE = "aim.safetensors"
CARD_FILE = "card.json"
FORMAT = "ttrobot-strike-aim-2"
"""2: the physics prior's outputs are inputs, and both models learn the residual from the prior."""
AIM_FEATURES: tuple[str, ...] = ("v0_x_m_s", "v0_y_m_s", "v0_z_m_s", "ps_y_m", "ps_z_m")
"""What the robot knows of the ball when it decides: its v0 (eq. 1) and the striking point (y, z; x is the plane).
More may be appended (a spin estimate): the models' inputs are these, then :data:`ACTIONS`, then :data:`PRIOR_OUTPUTS`."""
ACTIONS: tuple[str, ...] = ("aim_yaw_rad", "aim_tilt_rad", "omega4_rad_s", "omega5_rad_s", "omega6_rad_s")
"""The action: the orientation offset (yaw, tilt) and the commanded wrist velocities."""
BALL_FEATURES: tuple[str, ...] = ("vs_x_m_s", "vs_y_m_s", "vs_z_m_s", "ws_x_rad_s", "ws_y_rad_s", "ws_z_rad_s")
"""The ``spin`` extension: the estimator's incoming velocity and spin at the plane (its estimates, never the simulator's)."""
FEATURE_SETS: dict[str, tuple[str, ...]] = {"base": AIM_FEATURES, "spin": AIM_FEATURES + BALL_FEATURES}
"""The landing model's ball features by name: ``base`` (the paper world's) and ``spin`` (a world with lift)."""
_MIRROR_SIGN = {"v0_y_m_s": -1.0, "vs_y_m_s": -1.0, "ws_x_rad_s": -1.0, "ws_z_rad_s": -1.0}
"""A feature's sign under the mirror in y = the base's y (velocities' y turn; spin, a pseudovector, turns in x and z)."""
AIM_OUTPUTS: tuple[str, ...] = ("pL_x_m", "pL_y_m")
_MLP_TENSORS = ("W1", "b1", "W2", "b2", "W3", "b3", "x_mean", "x_scale", "y_mean", "y_scale")
_TENSORS: tuple[str, ...] = tuple(f"m0_{k}" for k in _MLP_TENSORS) + tuple(f"net_{k}" for k in _MLP_TENSORS)
"""The landing models' tensors (member i under ``m{i}_``; at least one), and the net clearance model's under ``net_``."""
_NET_COST = 400.0
"""Cost (m^2 per m^2) of the predicted height's shortfall below the net's top + r + ``[strike] aim_net_clearance_m``:
3 cm too low weighs like 60 cm of aim."""
_SPREAD_COST = 1.0
"""Cost per m^2 of the landing ensemble's variance: an action its members disagree on by 20 cm weighs like 20 cm of aim
(measured over 200 whole-table throws: the balls that went into the net or short had a spread of 25-40 cm, those returned 16)."""
_TIE_COST_M2 = 1e-4
"""Cost (m^2) per unit of squared normalised distance from the action box's centre: 1 cm at the box's edge."""
_DAMPING = (1e-4, 1e-2, 0.3, 3.0)
"""Gauss-Newton's candidate steps per iteration: Levenberg-Marquardt with these dampings (of each dimension's own
curvature), all scored in one batch. Measured offline on 200 decisions of play: the search's cost as a distance is within
1 mm at the median for dampings from (1e-5, 1e-3, 0.1) to (1e-3, 0.1, 10); four of them lower its mean by ~3 mm."""
_FD_STEP = 1e-3
"""The forward differences' step, as a share of each dimension's box width (1e-4 and 1e-2 give the same costs)."""


@dataclass(frozen=True)
class Aim:
    """One chosen action and the landing the model predicts for it."""

    yaw_rad: float
    tilt_rad: float
    omega_rad_s: np.ndarray
    """J4-J6 velocities (3,)."""
    predicted_pL_m: np.ndarray
    """The model's landing for this action (x, y)."""

    @property
    def offset(self) -> tuple[float, float]:
        return self.yaw_rad, self.tilt_rad


class Ensemble:
    """The mean of several landing MLPs (seeds of the same fit): their disagreement is most of one net's error tail."""

    def __init__(self, members: list[LandingMLP]) -> None:
        self.members = members

    def __call__(self, X: np.ndarray) -> np.ndarray:
        return self.spread(X)[0]

    def spread(self, X: np.ndarray, *, fast: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """The mean (n, k) and the members' variance about it summed over the outputs (n,): where they disagree the data
        say little (the search keeps away from there). ``fast``: ``X`` float32 through :meth:`LandingMLP.fast` (the search's)."""
        outs = [m.fast(X) if fast else m(X) for m in self.members]
        mean = sum(outs[1:], outs[0]) / len(outs)
        var = sum(np.sum((o - mean) ** 2, axis=1) for o in outs) / len(outs)
        return mean, var


def members(tensors: dict[str, np.ndarray]) -> Ensemble:
    """The landing ensemble of a tensor file (members ``m0_``, ``m1_``, ...)."""
    out, i = [], 0
    while f"m{i}_W1" in tensors:
        pre = f"m{i}_"
        out.append(LandingMLP({k[len(pre):]: v for k, v in tensors.items() if k.startswith(pre)}))
        i += 1
    return Ensemble(out)


class LandingMLP:
    """The landing model in numpy: normalised inputs -> tanh -> tanh -> linear -> landing (x, y)."""

    def __init__(self, t: dict[str, np.ndarray]) -> None:
        self.t = {k: np.asarray(v, dtype=np.float64) for k, v in t.items()}
        t = self.t
        # the search's form (:meth:`fast`): the input normalisation folded into the first layer, the output's scale into
        # the last, in float32
        self._fold = tuple(np.ascontiguousarray(a, dtype=np.float32) for a in (
            t["W1"] / t["x_scale"][:, None], t["b1"] - (t["x_mean"] / t["x_scale"]) @ t["W1"], t["W2"], t["b2"],
            t["W3"] * t["y_scale"], t["b3"] * t["y_scale"] + t["y_mean"]))

    def __call__(self, X: np.ndarray) -> np.ndarray:
        t = self.t
        h = np.tanh(((X - t["x_mean"]) / t["x_scale"]) @ t["W1"] + t["b1"])
        h = np.tanh(h @ t["W2"] + t["b2"])
        return (h @ t["W3"] + t["b3"]) * t["y_scale"] + t["y_mean"]

    def fast(self, X: np.ndarray) -> np.ndarray:
        """:meth:`__call__` for float32 rows ``X``, in float32 (the precision the network was trained in, its weights'
        as stored) with the normalisation and the output's scale folded into the weights: the search's form, about twice
        as fast at its 64-256 rows (numpy's element-wise work halves), within a few micrometres of :meth:`__call__` on a
        landing (a test)."""
        W1, b1, W2, b2, W3, b3 = self._fold
        return np.tanh(np.tanh(X @ W1 + b1) @ W2 + b2) @ W3 + b3


class StackedNets:
    """The landing ensemble's members and the net clearance model run together in :meth:`LandingMLP.fast`'s float32
    form: each layer one ``np.matmul`` over the stacked weights (the same BLAS kernel on each member's slice, of the
    same shapes: the same floats, a test) and one ``tanh`` over all of them, into buffers kept per row count. Four
    separate networks were 4 x 8 numpy calls per batch of the search; this is 9 (~35% less at 64 rows)."""

    def __init__(self, members: list[LandingMLP], net: LandingMLP) -> None:
        folds = [m._fold for m in members] + [net._fold]
        self.k = len(members)
        self.stacked = len({(f[0].shape, f[2].shape) for f in folds}) == 1 and all(f[4].shape[1] == 2 for f in folds[:-1])
        """Every network of the same hidden sizes (else :meth:`__call__` runs them one by one)."""
        self.members, self.net = members, net
        if self.stacked:
            self._W1 = np.stack([f[0] for f in folds])
            self._b1 = np.stack([f[1] for f in folds])[:, None, :]
            self._W2 = np.stack([f[2] for f in folds])
            self._b2 = np.stack([f[3] for f in folds])[:, None, :]
            self._W3 = np.stack([f[4] for f in folds[:-1]])
            self._b3 = np.stack([f[5] for f in folds[:-1]])[:, None, :]
            self._W3n, self._b3n = folds[-1][4], folds[-1][5]
        self._bufs: dict[int, tuple[np.ndarray, ...]] = {}

    @cached_property
    def loop_weights(self) -> tuple[np.ndarray, ...]:
        """The stacked weights as :func:`ttrobot.strike._aim_kernel.mlp_stack` takes them (the biases (K, H) and (k, 2),
        not repeated over rows): W1, b1, W2, b2, W3, b3 of the members, W3 and b3 of the net model. Needs :attr:`stacked`."""
        return (self._W1, np.ascontiguousarray(self._b1[:, 0, :]), self._W2, np.ascontiguousarray(self._b2[:, 0, :]),
                self._W3, np.ascontiguousarray(self._b3[:, 0, :]), self._W3n, self._b3n)

    def __call__(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The members' outputs (k, n, 2) and the net model's (n, 1) of float32 rows ``X`` (n, d): each
        :meth:`LandingMLP.fast`'s floats. The arrays are this object's buffers, overwritten by the next call of n rows."""
        n = len(X)
        if not self.stacked:
            each = np.empty((self.k, n, 2), dtype=np.float32)
            for i, m in enumerate(self.members):
                each[i] = m.fast(X)
            return each, self.net.fast(X)
        b = self._bufs.get(n)
        if b is None:  # the buffers, and the biases repeated over the rows (a flat add: a third of a broadcast one's time)
            b = self._bufs[n] = tuple(np.empty(x.shape[:-2] + (n, x.shape[-1]), np.float32)
                                      for x in (self._b1, self._b2, self._b3, self._b3n[None, :])) + tuple(
                np.ascontiguousarray(np.broadcast_to(x, x.shape[:-2] + (n, x.shape[-1])))
                for x in (self._b1, self._b2, self._b3, self._b3n[None, :]))
        h1, h2, outs, net, b1, b2, b3, b3n = b
        np.matmul(X, self._W1, out=h1)
        h1 += b1
        np.tanh(h1, out=h1)
        np.matmul(h1, self._W2, out=h2)
        h2 += b2
        np.tanh(h2, out=h2)
        np.matmul(h2[:self.k], self._W3, out=outs)
        outs += b3
        np.matmul(h2[self.k], self._W3n, out=net)
        net += b3n
        return outs, net


def feature_set_for(cfg: Config) -> str:
    """The world's feature set: ``spin`` where the air has lift (the spin is seen in flight and changes the rebound),
    ``base`` otherwise (the paper's world: its planner unchanged)."""
    return "spin" if cfg.air.lift_coefficient != 0.0 else "base"


def mirror_features(X: np.ndarray, features: tuple[str, ...], mirror_y: float) -> None:
    """Rows ``X`` (columns ``features`` first) as the forehand strikes the backhand ones mirror (in place)."""
    for i, f in enumerate(features):
        if f == "ps_y_m":
            X[:, i] = 2.0 * mirror_y - X[:, i]
        elif f in _MIRROR_SIGN:
            X[:, i] = _MIRROR_SIGN[f] * X[:, i]


def read_card(model_dir: Path) -> dict[str, Any]:
    """The JSON card of an aim planner directory; ModelError if it is missing or not an aim card."""
    return read_model_card(model_dir, fmt=FORMAT, what="aim planner", kind="an aim planner",
                           train="ttrobot train aim --data STRIKES.parquet")


def _check_blade_rule(card: dict[str, Any], d: Path, cfg: Config) -> None:
    """Under the whole-table launcher the agent places the blade where the ball meets its face
    (:func:`ttrobot.strike.aim_prior.blade_point`, ``[strike] whole_table_contact_*``): the model's strikes must have
    been placed by the same rule, or it learnt landings of another contact (measured: make run's models from before
    the rule play the whole table at ~70% returns against ~98%). Under the narrow launcher the blade is at p_s in
    play and in every model's strikes alike."""
    from ttrobot.strike.aim_prior import contact_advance_s  # noqa: PLC0415

    adv = contact_advance_s(cfg)
    if adv < 0.0:
        return
    rule = card.get("blade_rule")
    drop = float(cfg.strike.whole_table_contact_drop_m)
    if not isinstance(rule, dict) or not any(abs(float(a) - adv) <= 1e-12 for a in rule.get("advance_s", [])) \
            or abs(float(rule.get("drop_m", float("nan"))) - drop) > 1e-12:
        raise ModelError(f"the aim planner in {d} learnt from strikes whose blade was placed otherwise than this config's "
                         f"whole-table rule (advance {adv} s, drop {drop} m; the model's: "
                         f"{rule or 'none recorded: made before the rule'}); "
                         "collect whole-table strike data and train it again (`make run` does both), or play the narrow "
                         "launcher (`--launcher ranges`)")


def load_weights(model_dir: Path, cfg: Config) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """The landing model's tensors and card, after checking the card's config hashes and every file's SHA-256."""
    from safetensors.numpy import load_file

    d = Path(model_dir)
    card = read_card(d)
    if card.get("world_hash") != cfg.world_hash() or card.get("strike_hash") != strike_hash(cfg):
        raise ModelError(f"the aim planner in {d} was trained for another world or other hitting-controller / pre-strike "
                         f"settings (world {card.get('world_hash')}, strike {card.get('strike_hash')}; this config's: "
                         f"{cfg.world_hash()}, {strike_hash(cfg)}); collect strike data and train it again with this config")
    _check_blade_rule(card, d, cfg)
    prior = card.get("prior", {})
    if not any(list(card.get("features", [])) == list(model_inputs(f)) for f in FEATURE_SETS.values()) \
            or list(card.get("outputs", [])) != list(AIM_OUTPUTS) \
            or list(prior.get("names", [])) != list(CONSTANTS) or len(prior.get("constants", [])) != len(CONSTANTS):
        raise ModelError(f"the aim planner in {d} has inputs {card.get('features')} / outputs {card.get('outputs')}; "
                         "train it again with this version")
    check_card_files(card, d, [WEIGHTS_FILE], retrain=f"`ttrobot train aim --data ... --out {d}`")
    try:
        t = load_file(str(d / WEIGHTS_FILE))
    except Exception as exc:  # safetensors raises its own error types for a bad file
        raise ModelError(f"{d / WEIGHTS_FILE} is not a readable safetensors file ({exc}); train the aim planner again") from None
    missing = [k for k in _TENSORS if k not in t]
    if missing:
        raise ModelError(f"{d / WEIGHTS_FILE} lacks tensors {missing}; train the aim planner again")
    return t, card


def model_inputs(features: tuple[str, ...] = AIM_FEATURES) -> tuple[str, ...]:
    """The landing and net models' inputs, in order: what is known of the ball (a feature set of :data:`FEATURE_SETS`),
    the action, the physics prior's outputs."""
    return features + ACTIONS + PRIOR_OUTPUTS


def _finite3(x: Any) -> np.ndarray | None:
    """``x`` as 3 floats (an array), or None where it is not 3 finite numbers."""
    try:
        a = np.asarray(x, float).reshape(3)
    except (TypeError, ValueError):
        return None
    return a if math.isfinite(a[0]) and math.isfinite(a[1]) and math.isfinite(a[2]) else None


def _unit_sobol(n: int, d: int, seed: int) -> np.ndarray:
    """``n`` Latin-hypercube points in [0, 1)^d (fixed by ``seed``): every dimension's n strata hit once.

    (scipy's ``qmc`` would do it too, but importing it costs seconds on a loaded machine, paid by every worker.)
    """
    rng = np.random.default_rng(seed)
    strata = np.stack([rng.permutation(n) for _ in range(d)], axis=1)
    return (strata + rng.random((n, d))) / n


class AimPlanner:
    """(v0, p_s, p_L) -> the paddle's orientation offset and omega4..6 (see the module docstring).

    Make one with :meth:`load`; :meth:`aims` (stage A) and :meth:`try_plan` (stage C) never raise
    inside the control loop: bad input gives a :class:`~ttrobot.errors.Refusal`.
    """

    aims_orientation = True
    """The agent chooses the pre-strike orientation with this planner at stage A."""

    @property
    def uses_ball_at_plane(self) -> bool:
        """The landing model takes the estimator's v_s and spin at the plane (the ``spin`` feature set)."""
        return len(self.features) > len(AIM_FEATURES)

    def __init__(self, cfg: Config, tensors: dict[str, np.ndarray], card: dict[str, Any], model_dir: Path | None = None) -> None:
        self.cfg, self.card, self.model_dir = cfg, card, model_dir
        self.features: tuple[str, ...] = tuple(card["features"][:-(len(ACTIONS) + len(PRIOR_OUTPUTS))])
        """The ball features the landing model was trained on (one of :data:`FEATURE_SETS`)."""
        self.model = members(tensors)
        # a feature the estimator does not give (the paper's estimator has no v_s, no spin) is its training mean
        self._fill = np.asarray(self.model.members[0].t["x_mean"][:len(self.features)], float)
        self.net = LandingMLP({k[4:]: v for k, v in tensors.items() if k.startswith("net_")})
        self._stack: StackedNets | None = None
        box = card["action_box"]
        self.lo = np.array(box["low"], float)
        self.hi = np.array(box["high"], float)
        self.center = 0.5 * (self.lo + self.hi)
        self.half = np.where(self.hi > self.lo, 0.5 * (self.hi - self.lo), 1.0)
        n = cfg.strike.aim_candidates
        u = _unit_sobol(n, len(ACTIONS), seed=0)
        self.coarse = self.lo + u * (self.hi - self.lo)
        # the refinements: perturbations in [-1, 1]^d of the box's half-widths, at two shrinking scales
        self.steps = [(2.0 * _unit_sobol(max(16, n // 4), len(ACTIONS), seed=s) - 1.0) * self.half * f
                      for s, f in ((1, 0.25), (2, 0.08))]
        # stage C's: omega near stage A's choice, for an estimate that has moved a little since
        self.local_steps = np.concatenate([np.zeros((1, len(ACTIONS)))] + [
            (2.0 * _unit_sobol(32, len(ACTIONS), seed=s) - 1.0) * self.half * f for s, f in ((3, 0.08), (4, 0.03))])
        self._local_omega = self.local_steps * np.array([0.0, 0.0, 1.0, 1.0, 1.0])
        """:attr:`local_steps` with the orientation held (stage C's), made once."""
        # stage C at an orientation stage A's search did not choose (a base pose: the late fallbacks, ~4% of the whole
        # table's decisions): omega over half the candidates, refined with half the rows (the orientation held, three
        # free dimensions, not five). Measured over 600 balls at the base pose: the same cost on average as the full
        # 256 + 2 x 64 (19% of them better by 1 cm or more, 20% worse).
        self.held_coarse = self.lo + _unit_sobol(max(16, n // 2), len(ACTIONS), seed=0) * (self.hi - self.lo)
        self.held_steps = [(2.0 * _unit_sobol(max(8, n // 8), len(ACTIONS), seed=s) - 1.0) * self.half * f
                           for s, f in ((1, 0.25), (2, 0.08))]
        self.held_newton_coarse = self.held_coarse[:min(len(self.held_coarse), cfg.strike.aim_held_candidates)]
        """Stage C at a base pose by Gauss-Newton (``aim_refine_held``): the first ``[strike] aim_held_candidates`` of
        :attr:`held_coarse` (a Latin hypercube's first rows: not stratified, spread), the best refined."""
        self._chosen: dict[tuple[float, ...], tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        """The actions stage A's search yielded (forehand frame), by target and offset: where stage C starts."""
        self._half_x = opponent_half(cfg).x_min_m
        self._z_net_min = cfg.net.height_m + cfg.ball.radius_m + cfg.strike.aim_net_clearance_m
        self._vmax = cfg.arm.max_velocity_rad_s[3:6]
        self._neg_vmax = -self._vmax
        self._mirror_y = mirror_y_m(cfg)
        self.prior = StrikePrior.from_config(cfg, tuple(card["prior"]["constants"]))
        self._flight: Any = None
        self._x0 = float(np.mean(cfg.launcher.x_m))
        """The launcher's x, where a flight without a first camera sample starts (made once: ~13 us of numpy a call)."""
        self._v_in_key: tuple[float, ...] | None = None
        self._v_in = np.zeros(3)
        self._free = np.ones(len(ACTIONS))
        self._free_omega = np.array([0.0, 0.0, 1.0, 1.0, 1.0])
        self.guide: SearchGuide | None = None
        """The search's learnt guide (None: the full search; a planner trained before the guide, or ``[strike]
        aim_guide_rows = 0``)."""
        self._guide_rows = min(cfg.strike.aim_guide_rows, len(self.coarse))
        st = cfg.strike
        self._by_newton = st.aim_refine == "gauss_newton"
        self._held_by_newton = st.aim_refine_held == "gauss_newton"
        self._newton_steps, self._newton_steps_held = int(st.aim_refine_steps), int(st.aim_refine_steps_held)
        self._n_res = 3 + 2 * len(self.model.members) + len(ACTIONS)
        """The cost's terms per action (:func:`ttrobot.strike._aim_kernel.search_cost`'s ``res``)."""
        self._no_res = np.empty((0, self._n_res))
        movable = self.hi > self.lo
        self._fd_h = _FD_STEP * np.where(movable, self.hi - self.lo, 1.0)
        self._dims = np.flatnonzero(movable)
        """The dimensions Gauss-Newton moves at stage A (a dimension the data never varied stays)."""
        self._dims_omega = np.flatnonzero(movable & (np.arange(len(ACTIONS)) >= 2))
        """And with the orientation held (stage C)."""
        self._lams = np.array(_DAMPING)
        if self._guide_rows > 0 and SearchGuide.present(tensors):
            self.guide = SearchGuide(tensors, len(self.features) + 2, len(self.coarse), len(ACTIONS))

    @classmethod
    def load(cls, model_dir: Path | str, cfg: Config) -> AimPlanner:
        """The aim planner in ``model_dir`` (e.g. ``models/aim``) for ``cfg``; ModelError if missing, damaged or foreign."""
        t, card = load_weights(Path(model_dir), cfg)
        return cls(cfg, t, card, Path(model_dir))

    # ------------------------------------------------------------------ the search
    def predict(self, ctx: np.ndarray, A: np.ndarray) -> np.ndarray:
        """Landing (x, y), height at the net and the landing ensemble's variance (m^2) (n, 4) of actions ``A`` (n, 5) for one
        ball ``ctx`` (its features, then the incoming velocity (3,) and p_s (3,)): the physics prior plus the learned residuals."""
        nf, na = len(self.features), len(ACTIONS)
        pri = self.prior(ctx[nf:nf + 3], ctx[nf + 3:nf + 6], A)
        X = np.empty((len(A), nf + na + len(PRIOR_OUTPUTS)), dtype=np.float32)  # the networks' fast form (float32)
        X[:, :nf] = ctx[:nf]
        X[:, nf:nf + na] = A
        X[:, nf + na:] = pri
        out = np.empty((len(A), 4))
        mean, var = self.model.spread(X, fast=True)
        out[:, :2] = pri[:, :2] + mean
        out[:, 2] = pri[:, 2] + self.net.fast(X)[:, 0]
        out[:, 3] = var
        return out

    def _cost(self, ctx: np.ndarray, A: np.ndarray, target: np.ndarray,
              held: dict[bytes, np.ndarray] | None = None, res: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The search's cost of actions ``A`` and their predicted landing (n, 2): :meth:`_cost_numpy`'s floats, its
        arithmetic after the networks compiled (:func:`ttrobot.strike._aim_kernel.search_cost`). ``held``: for rows
        that all hold row 0's orientation (stage C's), their contact-ready poses by that orientation's bits
        (:meth:`StrikePrior.held_pose`, the one the prior would find), kept by a caller that scores several batches
        at it: made once, not once a batch. ``res`` (n, :attr:`_n_res`): the cost's terms are written there."""
        nf, na = len(self.features), len(ACTIONS)
        A = np.ascontiguousarray(A, dtype=np.float64)
        if not A.flags.writeable:
            A = A.copy()
        q_cr = None
        if held is not None and len(A) > 1:  # (the prior's own rule: one row is its own IK)
            key = A[0, :2].tobytes()
            q_cr = held.get(key)
            if q_cr is None:
                q_cr = held[key] = self.prior.held_pose(ctx[nf:nf + 3], ctx[nf + 3:nf + 6], A)[None, :]
        ball = self._prior_ball(ctx)
        pri = self.prior.one_ball(ball[:1], ball[1:], A, q_cr)
        X = np.empty((len(A), nf + na + len(PRIOR_OUTPUTS)), dtype=np.float32)  # the networks' fast form (float32)
        X[:, :nf] = ctx[:nf]
        X[:, nf:nf + na] = A
        X[:, nf + na:] = pri
        outs, net = self._nets()(X)
        kernel: Any = search_cost
        return kernel(pri, outs, net, A, float(target[0]), float(target[1]), self.center, self.half,
                      self._z_net_min, _NET_COST, _SPREAD_COST, _TIE_COST_M2, self._no_res if res is None else res)

    def _prior_ball(self, ctx: np.ndarray) -> np.ndarray:
        """The prior's ball of ``ctx`` (:meth:`_check`'s): its incoming velocity and p_s as two (1, 3) rows of a fresh
        C-contiguous array (the prior kernel's arguments)."""
        nf = len(self.features)
        return np.array(ctx[nf:nf + 6]).reshape(2, 3)

    def _nets(self) -> StackedNets:
        """The landing members and the net model stacked (:class:`StackedNets`), made again if either was replaced."""
        s = self._stack
        if s is None or s.members is not self.model.members or s.net is not self.net:
            s = self._stack = StackedNets(self.model.members, self.net)
        return s

    def _cost_numpy(self, ctx: np.ndarray, A: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`_cost` in numpy (the readable reference the compiled one is tested against)."""
        pred = self.predict(ctx, A)
        d = pred[:, :2] - target
        low = np.maximum(self._z_net_min - pred[:, 2], 0.0)
        reg = np.sum(((A - self.center) / self.half) ** 2, axis=1)
        c = np.sum(d * d, axis=1) + _NET_COST * low * low + _SPREAD_COST * pred[:, 3] + _TIE_COST_M2 * reg
        # an action the prior finds no landing for (NaN: the reflected ball never comes down) is the worst, never the
        # argmin: np.argmin returns a NaN's index, and a refinement step holding one kept none of its finite actions
        return np.where(np.isfinite(c), c, np.inf), pred[:, :2]

    def _refine(self, ctx: np.ndarray, a: np.ndarray, target: np.ndarray, free: np.ndarray, cost: float,
                pred: np.ndarray, steps: list[np.ndarray] | None = None,
                held: dict[bytes, np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray]:
        best, best_c, best_p = a, cost, pred
        for step in self.steps if steps is None else steps:
            A = self._clip(best + step * free)
            c, p = self._cost(ctx, A, target, held)
            i = int(np.argmin(c))
            if c[i] < best_c:
                best, best_c, best_p = A[i], float(c[i]), p[i]
        return best, best_p

    def _newton(self, ctx: np.ndarray, a: np.ndarray, target: np.ndarray, dims: np.ndarray, steps: int,
                held: dict[bytes, np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray, float]:
        """Action ``a`` refined by ``steps`` Gauss-Newton iterations over its dimensions ``dims``: each scores ``a``
        and a forward difference along each dimension (one batch: the cost's terms and their Jacobian), then the
        Levenberg-Marquardt steps of :data:`_DAMPING` (one batch: :func:`~ttrobot.strike._aim_kernel.damped_steps`),
        and keeps the best if it costs less; it stops when none does. Returns the action, its predicted landing and
        its cost (inf: ``a`` itself has no landing, and nothing was tried). A pure function of its inputs."""
        nd = len(dims)
        best, best_c, best_p = np.ascontiguousarray(a, dtype=np.float64), math.inf, np.full(2, np.nan)
        for it in range(steps):
            A, h = difference_rows(best, dims, self._fd_h, self.hi)  # (at the box's top: the difference inward)
            R = np.empty((nd + 1, self._n_res))
            c, p = self._cost(ctx, A, target, held, R)
            if it == 0:
                best_c, best_p = float(c[0]), p[0]
                if not math.isfinite(best_c):
                    break
            C = damped_steps(R[0], R[1:], best, dims, h, self._lams, self.lo, self.hi)
            if len(C) == 0:
                break
            c, p = self._cost(ctx, C, target, held)
            i = int(np.argmin(c))
            if not c[i] < best_c:
                break
            best, best_c, best_p = C[i], float(c[i]), p[i]
        return best, best_p, best_c

    def _held_newton(self, ctx: np.ndarray, a: np.ndarray, target: np.ndarray,
                     candidates: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, float]:
        """Stage C's :meth:`_newton` in omega from stage A's action ``a`` (``aim_refine_steps_held`` iterations), as one
        compiled call (:func:`~ttrobot.strike._aim_kernel.held_newton`: the prior, the networks in float32 loops and the
        cost); :meth:`_newton` itself where the networks are not of one size (no stack). With ``candidates`` (rows that
        hold ``a``'s orientation: a base pose's), the best of them refined instead (``aim_refine_steps`` iterations,
        the same kernel)."""
        nets = self._nets()
        if not nets.stacked:
            if candidates is None:
                return self._newton(ctx, a, target, self._dims_omega, self._newton_steps_held, {})
            held: dict[bytes, np.ndarray] = {}
            c, _ = self._cost(ctx, candidates, target, held)
            i = int(np.argmin(c))
            if not math.isfinite(float(c[i])):
                return candidates[i], np.full(2, np.nan), math.inf
            return self._newton(ctx, candidates[i], target, self._dims_omega, self._newton_steps, held)
        nf = len(self.features)
        ball = self._prior_ball(ctx)
        a = np.array(a, dtype=np.float64)
        q = self.prior.held_pose(ball[0], ball[1], a[None, :])[None, :]
        cost_args = (float(target[0]), float(target[1]), self.center, self.half, self._z_net_min, _NET_COST, _SPREAD_COST,
                     _TIE_COST_M2)
        common = (ball[:1], ball[1:], ctx[:nf].astype(np.float32), q, self.prior._search_args, nets.loop_weights, cost_args,
                  self._dims_omega, self._fd_h, self.lo, self.hi, self._lams)
        kernel: Any = held_newton
        best, p, c = kernel(a[None, :] if candidates is None else candidates, *common,
                            self._newton_steps_held if candidates is None else self._newton_steps, self._n_res)
        return best, p, float(c)

    def _polish(self, ctx: np.ndarray, a: np.ndarray, target: np.ndarray, cost: float, pred: np.ndarray,
                held: dict[bytes, np.ndarray] | None = None, *, orientation: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """A search's best candidate ``a`` (its ``cost``, ``pred``) refined by ``[strike] aim_refine``: Gauss-Newton
        (:meth:`_newton`, ``aim_refine_steps``) or the two sampled refinements (:meth:`_refine`; with the orientation
        held, ``orientation`` False, the held search's smaller sets)."""
        if self._by_newton:
            best, p, _ = self._newton(ctx, a, target, self._dims if orientation else self._dims_omega,
                                      self._newton_steps, held)
            return best, p
        if orientation:
            return self._refine(ctx, a, target, self._free, cost, pred, held=held)
        return self._refine(ctx, a, target, self._free_omega, cost, pred, self.held_steps, held=held)

    def _clip(self, A: np.ndarray) -> np.ndarray:
        """``np.clip(A, lo, hi)`` (in place) as its two ufuncs: the same floats without its Python wrapper."""
        return np.minimum(np.maximum(A, self.lo, out=A), self.hi, out=A)

    def _aim(self, a: np.ndarray, pred: np.ndarray) -> Aim:
        w = np.minimum(np.maximum(a[2:5], self._neg_vmax), self._vmax)
        return Aim(float(a[0]), float(a[1]), w, np.asarray(pred, float).copy())

    def incoming(self, v0: np.ndarray, p_s: np.ndarray, p0: Any, v_s: Any = None) -> np.ndarray:
        """The ball's velocity at the plane (3,): the world's flight model from the first camera sample ``p0`` with v0
        (kept for the next call with the same ball: stage C asks again); without ``p0``, from the launcher's x; the
        estimator's ``v_s`` where that flight never crosses (see :func:`ttrobot.strike.aim_prior.incoming_velocity`)."""
        key = tuple(np.asarray(v0, float).ravel().tolist()) + tuple(np.asarray(p_s, float).ravel().tolist()) + \
            (() if p0 is None else tuple(np.asarray(p0, float).reshape(3).tolist())) + \
            (() if v_s is None else tuple(np.asarray(v_s, float).ravel().tolist()))
        if key != self._v_in_key:
            if self._flight is None:
                from ttrobot.physics.shooting import FlightModel

                self._flight = FlightModel.from_config(self.cfg)
            self._v_in = incoming_velocity(self._flight, v0, p_s, None if p0 is None else np.asarray(p0, float).reshape(3),
                                           self._x0, None if v_s is None else np.asarray(v_s, float))
            self._v_in_key = key
        return self._v_in

    def _ball(self, v_s: Any, w_s: Any) -> np.ndarray | Refusal:
        """The extension features' values (:data:`BALL_FEATURES`, in the model's order); the training mean where not given."""
        ext = self.features[len(AIM_FEATURES):]
        if not ext:
            return np.zeros(0)
        given: dict[str, float] = {}
        for name, vec, unit in (("vs", v_s, "m/s"), ("ws", w_s, "rad/s")):
            if vec is None:
                continue
            try:
                a = np.asarray(vec, float).reshape(3)
            except (TypeError, ValueError):
                a = np.full(3, np.nan)
            if not np.all(np.isfinite(a)):
                return Refusal("bad_input", f"the ball's {name} at the plane {vec!r} must be a finite vector of 3 ({unit})")
            given.update({f"{name}_{ax}_{'m_s' if name == 'vs' else 'rad_s'}": float(x) for ax, x in zip("xyz", a)})
        n0 = len(AIM_FEATURES)
        return np.array([given.get(f, float(self._fill[n0 + i])) for i, f in enumerate(ext)])

    def _check(self, v0: Any, p_s: Any, p_L: Any, hand: Hand = Hand.FOREHAND, v_s: Any = None,
               w_s: Any = None, p0: Any = None) -> tuple[np.ndarray, np.ndarray] | Refusal:
        v, p = _finite3(v0), _finite3(p_s)
        if v is None or p is None:
            return Refusal("bad_input", f"v0 {v0!r} and p_s {p_s!r} must be finite vectors of 3 (m/s, m)")
        ball = self._ball(v_s, w_s)
        if isinstance(ball, Refusal):
            return ball
        try:
            t = np.asarray(p_L, float).reshape(2)
        except (TypeError, ValueError):
            return Refusal("bad_target", f"landing target p_L = {p_L!r} must be two finite numbers (x, y) in metres")
        tab = self.cfg.table
        if not (self._half_x < t[0] <= tab.length_m and 0.0 <= t[1] <= tab.width_m):  # False for NaN too
            return Refusal("bad_target", f"landing target p_L = {p_L!r} is not on the opponent's half of the table")
        if p0 is not None:
            p0_ = _finite3(p0)
            if p0_ is None:
                return Refusal("bad_input", f"the first camera sample p0 {p0!r} must be a finite vector of 3 (m)")
            p0 = p0_
        # the estimator's velocity at the plane, where the flight from p0 never crosses (a finite 3-vector or unused)
        vs = None if v_s is None else _finite3(v_s)
        vin = self.incoming(v, p, p0, vs)
        if _finite3(vin) is None:
            return Refusal("bad_input", f"the ball of v0 {v.tolist()} never reaches the striking plane in the flight model")
        # the model's features, then the prior's ball: its incoming velocity and p_s
        ctx = np.concatenate((v, p[1:3], ball, vin, p))
        if hand is Hand.BACKHAND:  # the forehand strike this one mirrors (planning/hands.py)
            m = 2.0 * self._mirror_y
            mirror_features(ctx[None, :], self.features, self._mirror_y)
            nf = len(self.features)
            ctx[nf + 1] = -ctx[nf + 1]  # the incoming velocity's y
            ctx[nf + 4] = m - ctx[nf + 4]  # p_s's y
            return ctx, np.array([t[0], m - t[1]])
        return ctx, t

    def _as_hand(self, aim: Aim, hand: Hand) -> Aim:
        """A forehand's action as ``hand``'s: a backhand strikes its mirror (offset and J4, J6 turned, landing's y mirrored)."""
        if hand is not Hand.BACKHAND:
            return aim
        yaw, tilt = mirror_offset((aim.yaw_rad, aim.tilt_rad))
        pL = np.array([aim.predicted_pL_m[0], 2.0 * self._mirror_y - aim.predicted_pL_m[1]])
        return Aim(yaw, tilt, aim.omega_rad_s * OMEGA_MIRROR, pL)

    def aims(self, v0_m_s: Any, p_s_m: Any, p_L_m: Any, k: int = 4, hand: Hand = Hand.FOREHAND, *,
             v_s_m_s: Any = None, w_s_rad_s: Any = None, p0_m: Any = None) -> Iterator[Aim] | Refusal:
        """Up to ``k`` actions for the target, best first, each with an orientation at least 0.1 rad from those before.

        Stage A takes the first whose orientation the arm reaches at p_s. ``hand``: the pre-strike pose the
        offsets turn (a backhand is searched as the forehand strike it mirrors). ``v_s_m_s``, ``w_s_rad_s``: the
        estimator's incoming velocity and spin at the plane (used by a ``spin`` model; None: not known, the
        training mean). ``p0_m``: the first camera sample, where the physics prior's flight starts (the estimate's
        ``p0_m``). A Refusal for bad input.
        """
        chk = self._check(v0_m_s, p_s_m, p_L_m, hand, v_s_m_s, w_s_rad_s, p0_m)
        if isinstance(chk, Refusal):
            return chk
        ctx, target = chk
        self._chosen.clear()
        first = None if self.guide is None else self.guided(ctx, target)
        ranked = None if first is not None else self._cost(ctx, self.coarse, target)

        def chosen(best: np.ndarray, p: np.ndarray) -> Aim:
            # stage C starts from here (try_plan with this offset)
            self._chosen[self._key(target, (float(best[0]), float(best[1])))] = (ctx.copy(), best.copy(), p.copy())
            return self._as_hand(self._aim(best, p), hand)

        def gen() -> Iterator[Aim]:
            tried: list[np.ndarray] = []
            if first is not None:  # the guide's: later aims (another orientation) come from the full ranking
                tried.append(first[0][:2])
                yield chosen(*first)
                if len(tried) >= k:
                    return
            cost, pred = self._cost(ctx, self.coarse, target) if ranked is None else ranked
            for i in np.argsort(cost, kind="stable"):
                a = self.coarse[i]
                if any(float(np.max(np.abs(a[:2] - o))) < 0.1 for o in tried):
                    continue
                tried.append(a[:2])
                yield chosen(*self._polish(ctx, a, target, float(cost[i]), pred[i]))
                if len(tried) >= k:
                    return

        return gen()

    def guided(self, ctx: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """The guided search's action and its predicted landing for a ball ``ctx`` (:meth:`_check`'s) and ``target``
        (the forehand's frame): the guide's ``[strike] aim_guide_rows`` best candidates and its inverse's action
        scored, the best refined as the full search refines its own. None where none of them lands (the full search
        then). Needs :attr:`guide`."""
        g = self.guide
        assert g is not None
        nf = len(self.features)
        g.x[0, :nf] = ctx[:nf]
        g.x[0, nf:nf + 2] = target
        score, a_inv = g()
        A = np.empty((self._guide_rows + 1, len(ACTIONS)))
        A[0] = a_inv
        A[1:] = self.coarse[np.argsort(score, kind="stable")[:self._guide_rows]]
        self._clip(A[:1])
        c, pred = self._cost(ctx, A, target)
        i = int(np.argmin(c))
        if not math.isfinite(float(c[i])):
            return None
        return self._polish(ctx, A[i], target, float(c[i]), pred[i])

    def try_plan(self, v0_m_s: Any, p_s_m: Any, p_L_m: Any, offset: tuple[float, float] | None = None,
                 hand: Hand = Hand.FOREHAND, *, v_s_m_s: Any = None, w_s_rad_s: Any = None,
                 p0_m: Any = None) -> np.ndarray | Refusal:
        """omega4..6 (3,) for the target with the orientation ``offset`` (yaw, tilt, from ``hand``'s base pose) held;
        the best action's without one. A backhand is planned as the forehand strike it mirrors. ``v_s_m_s``,
        ``w_s_rad_s`` as in :meth:`aims`.

        Never raises (for the control loop); bad input gives a Refusal.
        """
        out = self.try_aim(v0_m_s, p_s_m, p_L_m, offset, hand, v_s_m_s=v_s_m_s, w_s_rad_s=w_s_rad_s, p0_m=p0_m)
        return out if isinstance(out, Refusal) else out.omega_rad_s

    def try_aim(self, v0_m_s: Any, p_s_m: Any, p_L_m: Any, offset: tuple[float, float] | None = None,
                hand: Hand = Hand.FOREHAND, *, v_s_m_s: Any = None, w_s_rad_s: Any = None, p0_m: Any = None) -> Aim | Refusal:
        """:meth:`try_plan`'s action whole (with the landing the model predicts for it); never raises."""
        chk = self._check(v0_m_s, p_s_m, p_L_m, hand, v_s_m_s, w_s_rad_s, p0_m)
        if isinstance(chk, Refusal):
            return chk
        ctx, target = chk
        A = self.coarse
        held: dict[bytes, np.ndarray] | None = None
        if offset is not None:
            off = mirror_offset(offset) if hand is Hand.BACKHAND else (float(offset[0]), float(offset[1]))
            known = self._chosen.get(self._key(target, off))
            if known is not None:  # stage C after stage A's search: omega again for the latest estimate, from stage A's
                ctx0, a0, p0 = known
                if np.array_equal(ctx0, ctx):
                    return self._as_hand(self._aim(a0, p0), hand)
                if self._held_by_newton:  # from stage A's action: Gauss-Newton in omega (its cost the latest estimate's)
                    best, p, c0 = self._held_newton(ctx, a0, target)
                    if math.isfinite(c0):
                        return self._as_hand(self._aim(best, p), hand)
                    # stage A's action lands nowhere for the latest estimate: the local set finds one that does
                A = self._clip(a0 + self._local_omega)  # row 0: stage A's own
                c, pred = self._cost(ctx, A, target, {})
                i = int(np.argmin(c))
                return self._as_hand(self._aim(A[i], pred[i]), hand)
            if self._held_by_newton:  # no search before: omega over the held candidates, the best by Gauss-Newton
                A = self.held_newton_coarse.copy()
                A[:, 0], A[:, 1] = off
                best, p, c0 = self._held_newton(ctx, A[0], target, A)
                if math.isfinite(c0):
                    return self._as_hand(self._aim(best, p), hand)
            A = self.held_coarse.copy()  # no search before: omega alone over the held search's candidates
            A[:, 0], A[:, 1] = off
            held = {}  # every batch below holds this orientation: its pose made once (per bit pattern), not thrice
        c, pred = self._cost(ctx, A, target, held)
        i = int(np.argmin(c))
        best, p = self._polish(ctx, A[i], target, float(c[i]), pred[i], held, orientation=held is None)
        return self._as_hand(self._aim(best, p), hand)

    @staticmethod
    def _key(target: np.ndarray, offset: tuple[float, float]) -> tuple[float, ...]:
        return (float(target[0]), float(target[1]), round(offset[0], 12), round(offset[1], 12))

    def plan(self, v0_m_s: Any, p_s_m: Any, p_L_m: Any, *, v_s_m_s: Any = None, w_s_rad_s: Any = None,
             p0_m: Any = None) -> Aim:
        """The best action for the target (outside the control loop: InputError on bad input)."""
        out = self.aims(v0_m_s, p_s_m, p_L_m, k=1, v_s_m_s=v_s_m_s, w_s_rad_s=w_s_rad_s, p0_m=p0_m)
        if isinstance(out, Refusal):
            if out.reason == "bad_target":
                check_target(self.cfg, np.asarray(p_L_m, float))
            raise InputError(out.detail)
        return next(out)
