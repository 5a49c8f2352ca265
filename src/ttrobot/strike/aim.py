"""Aim anywhere: choose the paddle's pre-strike orientation and the wrist velocities per target, from a learned landing model.

The paper's planner maps (v0, p_s, p_L) straight to omega4..6 with the paddle's orientation fixed
(its θ_d), so it reaches only a band of the opponent's half and, asked for the inverse, averages
strikes that land alike. This planner learns the *forward* map instead, which is a function (one
action lands in one place), and inverts it by search when it decides:

* the **action** is the paddle's orientation offset from the base pre-strike rotation (yaw about the
  world's z, tilt about the handle: :func:`ttrobot.planning.kinematics.offset_rotation`) and the
  wrist velocities omega4..6;
* the **landing model** is a small ensemble of MLPs (``[strike] aim_ensemble`` seeds, averaged),
  (v0, p_s[, the ball at the plane], action) -> landing point p_L (x, y) on z = r, trained
  in PyTorch on the strike data (which vary both; :mod:`ttrobot.strike.aim_train`) and run in
  numpy here; its weights are safetensors beside a JSON card (no code runs on load);
* a **net clearance model** (the same MLP, over every strike that reached the net, those that
  touched it too) predicts how high the ball's centre passes the net's front plane, which the
  landing model, trained on balls that came down clear, cannot say;
* the **search** (:meth:`AimPlanner.aims`) scores a fixed Latin-hypercube set of actions inside the
  data's action box for the target (squared landing error plus a cost on passing lower than the net's top + r + a margin), keeps
  the best, and refines it twice around itself (fixed perturbation sets: a decision is a pure
  function of its inputs). A small cost on the distance
  from the box's centre breaks ties toward actions the data cover densely.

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

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ttrobot.config import Config
from ttrobot.errors import InputError, ModelError, Refusal
from ttrobot.files import check_card_files, read_model_card
from ttrobot.planning.hands import OMEGA_MIRROR, Hand, mirror_offset, mirror_y_m
from ttrobot.strike._search_kernel import context_column, perturbed, search_cost
from ttrobot.strike.features import strike_hash
from ttrobot.strike.targets import check_target, opponent_half

WEIGHTS_FILE = "aim.safetensors"
CARD_FILE = "card.json"
FORMAT = "ttrobot-strike-aim-1"
AIM_FEATURES: tuple[str, ...] = ("v0_x_m_s", "v0_y_m_s", "v0_z_m_s", "ps_y_m", "ps_z_m")
"""What the robot knows of the ball when it decides: its v0 (eq. 1) and the striking point (y, z; x is the plane)."""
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
_EMPTY = np.zeros(0)
_EMPTY2 = np.zeros((0, 0))
_TIE_COST_M2 = 1e-4
"""Cost (m^2) per unit of squared normalised distance from the action box's centre: 1 cm at the box's edge."""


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
        out = self.members[0](X)
        for m in self.members[1:]:
            out = out + m(X)
        return out / len(self.members)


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

    def __call__(self, X: np.ndarray) -> np.ndarray:
        t = self.t
        h = np.tanh(((X - t["x_mean"]) / t["x_scale"]) @ t["W1"] + t["b1"])
        h = np.tanh(h @ t["W2"] + t["b2"])
        return (h @ t["W3"] + t["b3"]) * t["y_scale"] + t["y_mean"]


class FusedSearch:
    """The landing ensemble and the net clearance model evaluated together in float32, for the search's batches.

    The search scores hundreds of actions per decision; evaluated member by member in float64 (:class:`Ensemble`,
    :class:`LandingMLP`) that is ~40 numpy calls and 8 float64 ``tanh`` of (N, 24). Here each model's input
    normalisation is folded into its first layer, whose context part (v0, p_s: the same for every action) is one
    column and whose actions' part can be precomputed for a fixed set of actions; each layer of the four models is
    one batched matmul and one in-place ``tanh`` over (4, H, N) (hidden-major, so that each bias is added along the
    N actions), and the last layers carry the output scaling and the ensemble's mean: landing x, y and the net
    clearance. float32, as the weights were trained (PyTorch's float32) and stored: the outputs agree with the
    float64 reference to ~1e-6 m (tested), far below the model's own error (cm).
    """

    def __init__(self, model: Ensemble, net: LandingMLP, n_context: int) -> None:
        nets = [*model.members, net]
        if len({(m.t["W1"].shape, m.t["W2"].shape) for m in nets}) != 1:
            raise ModelError("the aim planner's landing and net models have different hidden widths; train it again")
        n_m = len(model.members)
        # transposed (4, H, features): a layer is W @ z with z (4, H, N)
        W1 = np.stack([(m.t["W1"] / m.t["x_scale"][:, None]).T for m in nets])
        self.W1_context = np.ascontiguousarray(W1[:, :, :n_context])
        self.W1_action = np.ascontiguousarray(W1[:, :, n_context:])
        """(4, H, n actions) float64: the actions' part of the first layers."""
        self.W1_action32 = self.W1_action.astype(np.float32)
        self.b1 = np.stack([m.t["b1"] - (m.t["x_mean"] / m.t["x_scale"]) @ m.t["W1"] for m in nets])[:, :, None]
        self.W2 = np.stack([m.t["W2"].T for m in nets]).astype(np.float32)
        self.b2 = np.stack([m.t["b2"] for m in nets])[:, :, None].astype(np.float32)
        h = self.W2.shape[1]
        W3 = np.zeros((len(nets), 3, h))
        b3 = np.zeros(3)
        for i, m in enumerate(model.members):
            W3[i, :2] = (m.t["W3"] * m.t["y_scale"] / n_m).T
            b3[:2] += (m.t["b3"] * m.t["y_scale"] + m.t["y_mean"]) / n_m
        W3[n_m, 2] = net.t["W3"][:, 0] * net.t["y_scale"][0]
        b3[2] = net.t["b3"][0] * net.t["y_scale"][0] + net.t["y_mean"][0]
        self.W3, self.b3 = W3.astype(np.float32), b3[:, None]

    def actions_layer(self, A: np.ndarray) -> np.ndarray:
        """The actions' part of the first layers (4, H, N), float32 (to precompute for a fixed set of actions)."""
        return (self.W1_action @ np.asarray(A, float).T).astype(np.float32)

    def last_layers(self, ctx: np.ndarray, At: np.ndarray | None = None, pre: np.ndarray | None = None) -> np.ndarray:
        """The models' last layers before their sum (4, 3, N) float32, for actions ``At`` (n actions, N) float32 (the
        actions transposed) or the precomputed first layer ``pre``."""
        c = context_column(self.W1_context, np.ascontiguousarray(ctx, dtype=float), self.b1)
        if pre is None:
            assert At is not None
            z = self.W1_action32 @ At + c
        else:
            z = pre + c
        np.tanh(z, out=z)
        z = self.W2 @ z
        z += self.b2
        np.tanh(z, out=z)
        return self.W3 @ z

    def outputs(self, ctx: np.ndarray, A: np.ndarray | None = None, pre: np.ndarray | None = None) -> np.ndarray:
        """(3, N) float64: the ensemble's landing x, y and the net clearance for context ``ctx`` and actions ``A``
        (N, n actions), or their precomputed :meth:`actions_layer` ``pre``."""
        c = (self.W1_context @ np.asarray(ctx, float)[:, None] + self.b1).astype(np.float32)  # (4, H, 1)
        z = (pre + c) if pre is not None else (self.W1_action32 @ np.asarray(A, np.float32).T + c)
        np.tanh(z, out=z)
        z = self.W2 @ z
        z += self.b2
        np.tanh(z, out=z)
        return np.add.reduce(self.W3 @ z, axis=0, dtype=np.float64) + self.b3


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


def load_weights(model_dir: Path, cfg: Config) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """The landing model's tensors and card, after checking the card's config hashes and every file's SHA-256."""
    from safetensors.numpy import load_file

    d = Path(model_dir)
    card = read_card(d)
    if card.get("world_hash") != cfg.world_hash() or card.get("strike_hash") != strike_hash(cfg):
        raise ModelError(f"the aim planner in {d} was trained for another world or other hitting-controller / pre-strike "
                         f"settings (world {card.get('world_hash')}, strike {card.get('strike_hash')}; this config's: "
                         f"{cfg.world_hash()}, {strike_hash(cfg)}); collect strike data and train it again with this config")
    if not any(list(card.get("features", [])) == list(f + ACTIONS) for f in FEATURE_SETS.values()) \
            or list(card.get("outputs", [])) != list(AIM_OUTPUTS):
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
        self.features: tuple[str, ...] = tuple(card["features"][:-len(ACTIONS)])
        """The ball features the landing model was trained on (one of :data:`FEATURE_SETS`)."""
        self.model = members(tensors)
        # a feature the estimator does not give (the paper's estimator has no v_s, no spin) is its training mean
        self._fill = np.asarray(self.model.members[0].t["x_mean"][:len(self.features)], float)
        self.net = LandingMLP({k[4:]: v for k, v in tensors.items() if k.startswith("net_")})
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
        self.search = FusedSearch(self.model, self.net, len(self.features))
        self._pre_coarse = self.search.actions_layer(self.coarse)
        self._pre_omega = self.search.actions_layer(np.column_stack([np.zeros((n, 2)), self.coarse[:, 2:]]))
        """The coarse set's first layer with its orientation columns zeroed (stage C holds the orientation)."""
        self._reg_coarse = np.sum(((self.coarse - self.center) / self.half) ** 2, axis=1)
        self._half_x = opponent_half(cfg).x_min_m
        self._z_net_min = cfg.net.height_m + cfg.ball.radius_m + cfg.strike.aim_net_clearance_m
        self._vmax = cfg.arm.max_velocity_rad_s[3:6]
        self._mirror_y = mirror_y_m(cfg)

    @classmethod
    def load(cls, model_dir: Path | str, cfg: Config) -> AimPlanner:
        """The aim planner in ``model_dir`` (e.g. ``models/aim``) for ``cfg``; ModelError if missing, damaged or foreign."""
        t, card = load_weights(Path(model_dir), cfg)
        return cls(cfg, t, card, Path(model_dir))

    # ------------------------------------------------------------------ the search
    def _kernel_cost(self, ctx: np.ndarray, target: np.ndarray, *, At: np.ndarray | None = None, pre: np.ndarray | None = None,
                     reg: np.ndarray | None = None, A: np.ndarray | None = None) -> np.ndarray:
        """:meth:`_fast_cost` with its small steps compiled (``strike/_search_kernel.py``): what the search runs.
        Actions as ``At`` (transposed, float32) or ``pre``; the tie-break from ``reg`` or from ``A``."""
        o = self.search.last_layers(ctx, At, pre)
        return search_cost(o, self.search.b3, np.asarray(target, float), self._z_net_min, _NET_COST, _TIE_COST_M2,
                           _EMPTY if reg is None else reg, _EMPTY2 if A is None else A, self.center, self.half)

    def _fast_cost(self, ctx: np.ndarray, A: np.ndarray, target: np.ndarray, pre: np.ndarray | None = None,
                   reg: np.ndarray | None = None) -> np.ndarray:
        """The search's cost of each action (N,): :meth:`_cost`'s, from :class:`FusedSearch`'s outputs (numpy)."""
        x, y, z = self.search.outputs(ctx, A, pre)
        dx, dy = x - target[0], y - target[1]
        low = np.maximum(self._z_net_min - z, 0.0)
        if reg is None:
            reg = np.sum(((A - self.center) / self.half) ** 2, axis=1)
        return dx * dx + dy * dy + _NET_COST * low * low + _TIE_COST_M2 * reg

    def _cost(self, ctx: np.ndarray, A: np.ndarray, target: np.ndarray) -> np.ndarray:
        """The search's cost, member by member in float64: the reference :meth:`_fast_cost` is tested against."""
        nf = len(self.features)
        X = np.empty((len(A), nf + len(ACTIONS)))
        X[:, :nf] = ctx
        X[:, nf:] = A
        d = self.model(X) - target
        low = np.maximum(self._z_net_min - self.net(X)[:, 0], 0.0)
        reg = np.sum(((A - self.center) / self.half) ** 2, axis=1)
        return np.sum(d * d, axis=1) + _NET_COST * low * low + _TIE_COST_M2 * reg

    def _refine(self, ctx: np.ndarray, a: np.ndarray, target: np.ndarray, free: np.ndarray, cost_a: float) -> np.ndarray:
        """Refine action ``a`` (of cost ``cost_a``) twice around itself (the fixed perturbation sets)."""
        best, best_c = a, cost_a
        for step in self.steps:
            A, At = perturbed(best, step, free, self.lo, self.hi)
            c = self._kernel_cost(ctx, target, At=At, A=A)
            i = int(np.argmin(c))
            if c[i] < best_c:
                best, best_c = A[i], float(c[i])
        return best

    def _aim(self, ctx: np.ndarray, a: np.ndarray) -> Aim:
        w = np.clip(a[2:5], -self._vmax, self._vmax)
        return Aim(float(a[0]), float(a[1]), w, self.search.outputs(ctx, a[None, :])[:2, 0])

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
               w_s: Any = None) -> tuple[np.ndarray, np.ndarray] | Refusal:
        try:
            v = np.asarray(v0, float).reshape(3)
            p = np.asarray(p_s, float).reshape(3)
        except (TypeError, ValueError):
            return Refusal("bad_input", f"v0 {v0!r} and p_s {p_s!r} must be finite vectors of 3 (m/s, m)")
        if not (np.all(np.isfinite(v)) and np.all(np.isfinite(p))):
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
        ctx = np.r_[v, p[1], p[2], ball]
        if hand is Hand.BACKHAND:  # the forehand strike this one mirrors (planning/hands.py)
            mirror_features(ctx[None, :], self.features, self._mirror_y)
            return ctx, np.array([t[0], 2.0 * self._mirror_y - t[1]])
        return ctx, t

    def _as_hand(self, aim: Aim, hand: Hand) -> Aim:
        """A forehand's action as ``hand``'s: a backhand strikes its mirror (offset and J4, J6 turned, landing's y mirrored)."""
        if hand is not Hand.BACKHAND:
            return aim
        yaw, tilt = mirror_offset((aim.yaw_rad, aim.tilt_rad))
        pL = np.array([aim.predicted_pL_m[0], 2.0 * self._mirror_y - aim.predicted_pL_m[1]])
        return Aim(yaw, tilt, aim.omega_rad_s * OMEGA_MIRROR, pL)

    def aims(self, v0_m_s: Any, p_s_m: Any, p_L_m: Any, k: int = 4, hand: Hand = Hand.FOREHAND, *,
             v_s_m_s: Any = None, w_s_rad_s: Any = None) -> Iterator[Aim] | Refusal:
        """Up to ``k`` actions for the target, best first, each with an orientation at least 0.1 rad from those before.

        Stage A takes the first whose orientation the arm reaches at p_s. ``hand``: the pre-strike pose the
        offsets turn (a backhand is searched as the forehand strike it mirrors). ``v_s_m_s``, ``w_s_rad_s``: the
        estimator's incoming velocity and spin at the plane (used by a ``spin`` model; None: not known, the
        training mean). A Refusal for bad input.
        """
        chk = self._check(v0_m_s, p_s_m, p_L_m, hand, v_s_m_s, w_s_rad_s)
        if isinstance(chk, Refusal):
            return chk
        ctx, target = chk
        cost = self._kernel_cost(ctx, target, pre=self._pre_coarse, reg=self._reg_coarse)
        order = np.argsort(cost, kind="stable")
        free = np.ones(len(ACTIONS))

        def gen() -> Iterator[Aim]:
            tried: list[np.ndarray] = []
            for i in order:
                a = self.coarse[i]
                if any(float(np.max(np.abs(a[:2] - o))) < 0.1 for o in tried):
                    continue
                tried.append(a[:2])
                yield self._as_hand(self._aim(ctx, self._refine(ctx, a, target, free, float(cost[i]))), hand)
                if len(tried) >= k:
                    return

        return gen()

    def try_plan(self, v0_m_s: Any, p_s_m: Any, p_L_m: Any, offset: tuple[float, float] | None = None,
                 hand: Hand = Hand.FOREHAND, *, v_s_m_s: Any = None, w_s_rad_s: Any = None) -> np.ndarray | Refusal:
        """omega4..6 (3,) for the target with the orientation ``offset`` (yaw, tilt, from ``hand``'s base pose) held;
        the best action's without one. A backhand is planned as the forehand strike it mirrors. ``v_s_m_s``,
        ``w_s_rad_s`` as in :meth:`aims`.

        Never raises (for the control loop); bad input gives a Refusal.
        """
        out = self.try_aim(v0_m_s, p_s_m, p_L_m, offset, hand, v_s_m_s=v_s_m_s, w_s_rad_s=w_s_rad_s)
        return out if isinstance(out, Refusal) else out.omega_rad_s

    def try_aim(self, v0_m_s: Any, p_s_m: Any, p_L_m: Any, offset: tuple[float, float] | None = None,
                hand: Hand = Hand.FOREHAND, *, v_s_m_s: Any = None, w_s_rad_s: Any = None) -> Aim | Refusal:
        """:meth:`try_plan`'s action whole (with the landing the model predicts for it); never raises."""
        chk = self._check(v0_m_s, p_s_m, p_L_m, hand, v_s_m_s, w_s_rad_s)
        if isinstance(chk, Refusal):
            return chk
        ctx, target = chk
        A, pre, reg = self.coarse, self._pre_coarse, self._reg_coarse
        free = np.ones(len(ACTIONS))
        if offset is not None:
            A = A.copy()
            A[:, 0], A[:, 1] = mirror_offset(offset) if hand is Hand.BACKHAND else offset
            free[:2] = 0.0
            pre = self._pre_omega + (self.search.W1_action[:, :, :2] @ A[0, :2])[:, :, None].astype(np.float32)
            reg = None
        c = self._kernel_cost(ctx, target, pre=pre, reg=reg, A=A)
        i = int(np.argmin(c))
        a = self._refine(ctx, A[i], target, free, float(c[i]))
        return self._as_hand(self._aim(ctx, a), hand)

    def plan(self, v0_m_s: Any, p_s_m: Any, p_L_m: Any, *, v_s_m_s: Any = None, w_s_rad_s: Any = None) -> Aim:
        """The best action for the target (outside the control loop: InputError on bad input)."""
        out = self.aims(v0_m_s, p_s_m, p_L_m, k=1, v_s_m_s=v_s_m_s, w_s_rad_s=w_s_rad_s)
        if isinstance(out, Refusal):
            if out.reason == "bad_target":
                check_target(self.cfg, np.asarray(p_L_m, float))
            raise InputError(out.detail)
        return next(out)
