"""The striking velocity planner (paper III-C, eq. 5): (v0, p_s, p_L) -> omega4..6, a random forest run in ONNX Runtime.

scikit-learn trains the forest (:mod:`ttrobot.strike.train`); the control loop runs its ONNX
export here, because scikit-learn's ``predict`` of one row through 160 trees costs about 7 ms of
per-call overhead, while ONNX Runtime (one thread, the session made once) takes tens of
microseconds. Files of a model directory, none of which runs code when loaded:

* ``forest.onnx`` -- the forest for inference (float32 inputs and outputs);
* ``forest.skops`` -- the scikit-learn forest itself (loaded only with its types checked
  against an allow-list), for analysis and for the ONNX-equals-scikit-learn test;
* ``card.json`` -- what it was trained on, for which config, and every file above with its SHA-256
  (checked on load; a card without that list is refused), see :mod:`ttrobot.strike.train`.

ONNX Runtime's tree ensemble keeps thresholds and leaf values in float32, while scikit-learn
keeps leaf values in float64 (it compares float32 inputs too): the two agree to float32
rounding of a mean of 160 leaves, ~1e-6 rad/s on velocities of a few rad/s.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from ttrobot.config import Config
from ttrobot.errors import InputError, ModelError, Refusal
from ttrobot.files import check_card_files, read_model_card, sha256_file
from ttrobot.planning.hands import OMEGA_MIRROR, Hand, mirror_y_m
from ttrobot.strike.features import FEATURES, OUTPUTS, strike_hash
from ttrobot.strike.targets import check_target, opponent_half

ONNX_FILE = "forest.onnx"
SKOPS_FILE = "forest.skops"
CARD_FILE = "card.json"
FORMAT = "ttrobot-strike-forest-1"
SKOPS_TRUSTED = (
    "sklearn.ensemble._forest.RandomForestRegressor",
    "sklearn.tree._classes.DecisionTreeRegressor",
    "sklearn.tree._tree.Tree",
    "numpy.dtype",
    "numpy.ndarray",
    "builtins.slice",
)
"""Types outside skops' default trust list that a ``forest.skops`` may contain; anything else is refused
before it is built, and what is built must be a ``RandomForestRegressor``."""


NoStrikePlan = Refusal
"""The planner's typed refusal inside the control loop (the caller then does not strike): the one refusal
type, :class:`ttrobot.errors.Refusal`, with ``reason`` ``bad_target`` (off the table / robot's half) or
``bad_input`` (non-finite v0 or p_s)."""


def file_sha256(path: Path) -> str:
    return sha256_file(path)


def read_card(model_dir: Path) -> dict[str, Any]:
    """The JSON card of a planner directory; ModelError if it is missing or not a planner card."""
    return read_model_card(model_dir, fmt=FORMAT, what="striking velocity planner", kind="a striking velocity planner",
                           train="ttrobot train strike --data STRIKES.parquet")


def check_card(card: dict[str, Any], cfg: Config, where: Path) -> None:
    """ModelError unless the card's config hashes are this config's."""
    if card.get("world_hash") != cfg.world_hash():
        raise ModelError(
            f"the striking velocity planner in {where} was trained for another world config "
            f"(world hash {card.get('world_hash')}, this config's is {cfg.world_hash()}); "
            "collect strike data and train it again with this config"
        )
    if card.get("strike_hash") != strike_hash(cfg):
        raise ModelError(
            f"the striking velocity planner in {where} was trained with other hitting-controller or pre-strike "
            f"settings (strike hash {card.get('strike_hash')}, this config's is {strike_hash(cfg)}); "
            "collect strike data and train it again with this config"
        )
    if list(card.get("features", [])) != list(FEATURES) or list(card.get("outputs", [])) != list(OUTPUTS):
        raise ModelError(f"the planner in {where} has inputs {card.get('features')} / outputs {card.get('outputs')}, "
                         f"expected {list(FEATURES)} / {list(OUTPUTS)}; train it again with this version")


def _check_files(d: Path, card: dict[str, Any], needed: str) -> Path:
    """``d / needed`` after checking every file the card lists (all of the model's files, each by SHA-256)."""
    check_card_files(card, d, [ONNX_FILE, SKOPS_FILE], retrain=f"`ttrobot train strike --data ... --out {d}`")
    return d / needed


def onnx_session(path: Path) -> Any:
    """An ONNX Runtime session on one thread (made once: making one costs milliseconds)."""
    import onnxruntime as ort

    so = ort.SessionOptions()
    so.intra_op_num_threads = 1
    so.inter_op_num_threads = 1
    so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    so.log_severity_level = 3  # errors only: a warning logged per call would cost more than the forest
    try:
        return ort.InferenceSession(str(path), sess_options=so, providers=["CPUExecutionProvider"])
    except Exception as exc:  # onnxruntime raises its own exception types for a bad file
        raise ModelError(f"{path} is not a loadable ONNX model ({exc}); train the planner again") from None


def load_sklearn_forest(model_dir: Path, cfg: Config | None = None) -> Any:
    """The scikit-learn forest of a planner directory, loaded with skops after checking its types."""
    import skops.io as sio

    d = Path(model_dir)
    card = read_card(d)
    if cfg is not None:
        check_card(card, cfg, d)
    path = _check_files(d, card, SKOPS_FILE)
    try:
        untrusted = sio.get_untrusted_types(file=path)
    except Exception as exc:
        raise ModelError(f"{path} is not a readable skops file ({exc}); train the planner again") from None
    bad = [t for t in untrusted if t not in SKOPS_TRUSTED]
    if bad:
        raise ModelError(f"{path} holds types outside the planner's allow-list: {bad}; refusing to load it")
    from sklearn.ensemble import RandomForestRegressor

    try:
        forest = sio.load(path, trusted=list(untrusted))
    except Exception as exc:
        raise ModelError(f"{path} could not be loaded ({exc}); train the planner again") from None
    if not isinstance(forest, RandomForestRegressor):
        raise ModelError(f"{path} holds a {type(forest).__name__}, not a random forest; train the planner again")
    return forest


class StrikeVelocityPlanner:
    """(v0, p_s, p_L) -> (omega4, omega5, omega6) in rad/s, the paper's RF-160 run in ONNX Runtime.

    Make one with :meth:`load` (once: it builds the ONNX session); :meth:`plan` costs tens of
    microseconds. The commanded velocities are clipped to the motors' top speeds.

    A target beyond where the training strikes landed (the card's ``landing_envelope_m``, the
    2nd-98th percentile box of those landings) is aimed at through the nearest point of that box:
    the forest cannot aim where its data never went, and asked to, it mixes strikes that land
    apart. The landing error is still scored against the target asked for.
    """

    def __init__(self, cfg: Config, session: Any, card: dict[str, Any], model_dir: Path) -> None:
        self.cfg = cfg
        self.card = card
        self.model_dir = model_dir
        self._sess = session
        self._input = session.get_inputs()[0].name
        self._output = session.get_outputs()[0].name
        self._x = np.zeros((1, len(FEATURES)), dtype=np.float32)
        vmax = cfg.arm.max_velocity_rad_s[3:6]
        self._vmax = vmax
        self._half_x = opponent_half(cfg).x_min_m
        self._mirror_y = mirror_y_m(cfg)
        env = card.get("landing_envelope_m")
        self.aim_box_m: tuple[float, float, float, float] | None = (
            None if not env else (float(env["x"][0]), float(env["x"][1]), float(env["y"][0]), float(env["y"][1])))
        """Where targets are aimed through: (x_min, x_max, y_min, y_max) in m, or None (no envelope in the card)."""

    @classmethod
    def load(cls, model_dir: Path | str, cfg: Config) -> StrikeVelocityPlanner:
        """Load the planner in ``model_dir`` (e.g. ``models/strike``) for ``cfg``.

        Raises ModelError when the directory holds no planner, a file is damaged, or the planner
        was trained for another config.
        """
        d = Path(model_dir)
        card = read_card(d)
        check_card(card, cfg, d)
        path = _check_files(d, card, ONNX_FILE)
        return cls(cfg, onnx_session(path), card, d)

    def predict(self, X: np.ndarray) -> np.ndarray:
        """Raw forest output for inputs ``X`` (n, 8) in :data:`FEATURES` order: (n, 3) rad/s, no checks."""
        out = self._sess.run([self._output], {self._input: np.asarray(X, dtype=np.float32).reshape(-1, len(FEATURES))})[0]
        return np.asarray(out, dtype=float).reshape(-1, len(OUTPUTS))

    def plan(self, v0_m_s: np.ndarray, p_s_m: np.ndarray, p_L_m: np.ndarray, hand: Hand = Hand.FOREHAND) -> np.ndarray:
        """Wrist velocities (3,) rad/s that send a ball with the robot's ``v0`` met at ``p_s`` to ``p_L`` (x, y).

        ``hand``: the pre-strike pose the arm waits in (:mod:`ttrobot.planning.hands`). A backhand is
        planned as the forehand strike it mirrors (inputs mirrored in y, J4 and J6 turned the other way).
        Raises InputError when ``p_L`` is off the table or on the robot's own half, or when
        ``v0`` / ``p_s`` are not finite vectors of 3. Inside the control loop use :meth:`try_plan`.
        """
        bad = self._fill(v0_m_s, p_s_m, p_L_m, hand)
        if bad is not None:
            if bad[0] == "bad_target":
                check_target(self.cfg, p_L_m)  # raises with the full message
            raise InputError(bad[1])
        return self._run(hand)

    def try_plan(self, v0_m_s: np.ndarray, p_s_m: np.ndarray, p_L_m: np.ndarray,
                 hand: Hand = Hand.FOREHAND) -> np.ndarray | NoStrikePlan:
        """Like :meth:`plan` but never raises: bad input gives :class:`NoStrikePlan` (for the control loop)."""
        bad = self._fill(v0_m_s, p_s_m, p_L_m, hand)
        if bad is not None:
            return NoStrikePlan(*bad)
        return self._run(hand)

    def _fill(self, v0: Any, p_s: Any, p_L: Any, hand: Hand = Hand.FOREHAND) -> tuple[str, str] | None:
        """Write the input row; ``(reason, message)`` if an input is refused (cheap: plain floats, no arrays)."""
        x = self._x[0]
        try:
            if len(v0) != 3 or len(p_s) != 3:
                raise ValueError
            vals = (float(v0[0]), float(v0[1]), float(v0[2]), float(p_s[0]), float(p_s[1]), float(p_s[2]))
        except (TypeError, ValueError):
            return "bad_input", f"v0 {v0!r} and p_s {p_s!r} must be finite vectors of 3 (m/s, m)"
        if not all(map(math.isfinite, vals)):
            return "bad_input", f"v0 {v0!r} and p_s {p_s!r} must be finite vectors of 3 (m/s, m)"
        try:
            if len(p_L) != 2:
                raise ValueError
            lx, ly = float(p_L[0]), float(p_L[1])
        except (TypeError, ValueError):
            return "bad_target", f"landing target p_L = {p_L!r} must be two finite numbers (x, y) in metres"
        t = self.cfg.table
        if not (self._half_x < lx <= t.length_m and 0.0 <= ly <= t.width_m):  # False for NaN too
            return "bad_target", f"landing target p_L = {p_L!r} is not on the opponent's half of the table"
        x[0], x[1], x[2], x[3], x[4], x[5] = vals
        if hand is Hand.BACKHAND:  # the forehand strike this one mirrors
            x[1], x[4], ly = -x[1], 2.0 * self._mirror_y - x[4], 2.0 * self._mirror_y - ly
        box = self.aim_box_m
        if box is not None:
            lx, ly = min(max(lx, box[0]), box[1]), min(max(ly, box[2]), box[3])
        x[6], x[7] = lx, ly
        return None

    def _run(self, hand: Hand = Hand.FOREHAND) -> np.ndarray:
        out = self._sess.run([self._output], {self._input: self._x})[0]
        w = np.asarray(out, dtype=float).reshape(3)
        if not np.all(np.isfinite(w)):
            return np.zeros(3)
        if hand is Hand.BACKHAND:
            w = w * OMEGA_MIRROR
        return np.clip(w, -self._vmax, self._vmax)
