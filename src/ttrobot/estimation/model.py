"""The residual MLP in numpy (Linear -> ReLU -> Linear -> Tanh, paper Fig. 4), its normalisation, and its files.

PyTorch trains it (``estimation.train``); the control loop runs it here, in numpy, because a
torch forward pass of one row costs tens of microseconds of dispatch overhead while the same
two small matrix products in numpy cost a few. The weights live in safetensors (no code runs on
load) beside a JSON card; loading refuses a damaged file or one made for another world config.

Normalisation, stored with the weights:

* inputs: ``x_n = (x - x_mean) / x_scale`` (mean and standard deviation of the training set;
  a constant feature, such as p_k's x = a, gets scale 1);
* outputs: the network's tanh output ``y_n`` in (-1, 1) maps to
  ``y = y_center + y_scale * y_n``, with ``y_center`` the middle of the training targets' range and
  ``y_scale`` its half-width times a margin > 1, so that no target sits where tanh saturates (and
  at least a configured floor, for targets that are constant up to rounding).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ttrobot.errors import ModelError
from ttrobot.files import atomic_path, card_files, check_card_files, read_model_card, write_json

WEIGHTS_FILE = "residual.safetensors"
CARD_FILE = "card.json"
FORMAT = "ttrobot-residual-mlp-1"
_TENSORS = ("W1", "b1", "W2", "b2", "x_mean", "x_scale", "y_center", "y_scale")


@dataclass(frozen=True)
class Normaliser:
    """Affine maps of the inputs and outputs (see the module docstring)."""

    x_mean: np.ndarray
    x_scale: np.ndarray
    y_center: np.ndarray
    y_scale: np.ndarray

    @staticmethod
    def fit(X: np.ndarray, Y: np.ndarray, margin: float, y_floor: np.ndarray | tuple[float, ...]) -> Normaliser:
        """From training inputs ``X`` (n, f) and targets ``Y`` (n, o).

        ``margin`` > 1 widens the output range; ``y_floor`` (o,) is the smallest output scale, so
        that a target that is constant up to rounding (delta_y here) is not blown up into noise
        the network would spend itself fitting.
        """
        x_mean = X.mean(axis=0)
        x_scale = X.std(axis=0)
        x_scale = np.where(x_scale > 1e-12 * np.maximum(1.0, np.abs(x_mean)), x_scale, 1.0)
        lo, hi = Y.min(axis=0), Y.max(axis=0)
        y_center = 0.5 * (lo + hi)
        y_scale = np.maximum(0.5 * (hi - lo) * margin, np.asarray(y_floor, dtype=float))
        y_scale = np.where(y_scale > 0.0, y_scale, 1.0)
        return Normaliser(x_mean, x_scale, y_center, y_scale)

    def x_to_n(self, X: np.ndarray) -> np.ndarray:
        return (X - self.x_mean) / self.x_scale

    def y_to_n(self, Y: np.ndarray) -> np.ndarray:
        return (Y - self.y_center) / self.y_scale

    def y_from_n(self, Yn: np.ndarray) -> np.ndarray:
        return self.y_center + self.y_scale * Yn


class ResidualMLP:
    """The trained network with its normalisation, evaluated in numpy (float64).

    ``W1`` (h, f), ``b1`` (h,), ``W2`` (o, h), ``b2`` (o,) are the two linear layers in torch's
    layout (``y = W x + b``). :meth:`predict_one` folds the input normalisation and the first bias
    into the first layer once, so a call is two small matrix-vector products, a ReLU, and a tanh
    and an affine map on three floats.
    """

    def __init__(self, W1: np.ndarray, b1: np.ndarray, W2: np.ndarray, b2: np.ndarray, norm: Normaliser) -> None:
        self.W1 = np.ascontiguousarray(W1, dtype=float)
        self.b1 = np.ascontiguousarray(b1, dtype=float)
        self.W2 = np.ascontiguousarray(W2, dtype=float)
        self.b2 = np.ascontiguousarray(b2, dtype=float)
        self.norm = norm
        h, f = self.W1.shape
        o = self.W2.shape[0]
        shapes_ok = (
            self.b1.shape == (h,) and self.W2.shape == (o, h) and self.b2.shape == (o,)
            and norm.x_mean.shape == (f,) and norm.x_scale.shape == (f,)
            and norm.y_center.shape == (o,) and norm.y_scale.shape == (o,)
        )
        if not shapes_ok:
            raise ModelError(f"residual MLP tensors have inconsistent shapes (W1 {self.W1.shape}, W2 {self.W2.shape}); "
                             "the model file is damaged: train it again")
        arrays = (self.W1, self.b1, self.W2, self.b2, norm.x_mean, norm.x_scale, norm.y_center, norm.y_scale)
        if not all(np.all(np.isfinite(a)) for a in arrays) or np.any(norm.x_scale == 0.0):
            raise ModelError("residual MLP tensors hold NaN, infinite or zero-scale values; the model is damaged: train it again")
        # x_n = (x - m) / s  =>  W1 x_n + b1 = (W1 / s) x + (b1 - (W1 / s) m); the bias rides on a
        # trailing 1 of the input, so the first layer is one matrix-vector product
        W1x = self.W1 / norm.x_scale
        self._W1a = np.ascontiguousarray(np.hstack([W1x, (self.b1 - W1x @ norm.x_mean)[:, None]]))
        self._b2 = tuple(float(v) for v in self.b2)
        self._yc = tuple(float(v) for v in norm.y_center)
        self._ys = tuple(float(v) for v in norm.y_scale)

    @property
    def hidden_width(self) -> int:
        return int(self.W1.shape[0])

    @property
    def n_inputs(self) -> int:
        return int(self.W1.shape[1])

    @property
    def n_outputs(self) -> int:
        return int(self.W2.shape[0])

    def predict_n(self, Xn: np.ndarray) -> np.ndarray:
        """Normalised outputs for normalised inputs ``Xn`` (n, f): the network itself."""
        h = np.maximum(Xn @ self.W1.T + self.b1, 0.0)
        return np.tanh(h @ self.W2.T + self.b2)

    def predict(self, X: np.ndarray) -> np.ndarray:
        """Targets (n, o) in SI units for raw inputs ``X`` (n, f)."""
        return self.norm.y_from_n(self.predict_n(self.norm.x_to_n(np.asarray(X, dtype=float))))

    def predict_one(self, x_aug: np.ndarray) -> list[float]:
        """Targets for one raw input: the control loop's path.

        ``x_aug`` is the input vector (f,) with a trailing 1 appended, shape (f + 1,); returns the
        o targets as floats. Three numpy calls (about 2 us); the rest is plain-float arithmetic.
        """
        h = self._W1a @ x_aug
        np.maximum(h, 0.0, out=h)
        z = (self.W2 @ h).tolist()
        b, c, s = self._b2, self._yc, self._ys
        return [c[i] + s[i] * math.tanh(z[i] + b[i]) for i in range(len(z))]

    # ------------------------------------------------------------------ files
    def tensors(self) -> dict[str, np.ndarray]:
        n = self.norm
        return {"W1": self.W1, "b1": self.b1, "W2": self.W2, "b2": self.b2,
                "x_mean": n.x_mean, "x_scale": n.x_scale, "y_center": n.y_center, "y_scale": n.y_scale}

    def save(self, out_dir: Path, card: dict[str, Any], header: dict[str, str]) -> None:
        """Write the weights (safetensors, float64) and ``card`` (JSON, listing every file with its sha256) into ``out_dir``."""
        from safetensors.numpy import save_file

        out_dir.mkdir(parents=True, exist_ok=True)
        with atomic_path(out_dir / WEIGHTS_FILE) as tmp:
            save_file({k: np.ascontiguousarray(v, dtype=np.float64) for k, v in self.tensors().items()}, str(tmp),
                      metadata={"format": FORMAT, **header})
        card = {**card, "format": FORMAT, "weights_file": WEIGHTS_FILE, "files": card_files(out_dir, [WEIGHTS_FILE])}
        write_json(out_dir / CARD_FILE, card)  # last: a card names only files already in place


def read_card(model_dir: str | Path) -> dict[str, Any]:
    """The JSON card of the model in ``model_dir``; ModelError if missing or unreadable."""
    return read_model_card(model_dir, fmt=FORMAT, what="residual model", kind="a residual-MLP",
                           train="ttrobot train residual --data data/residual.parquet")


def load_mlp(model_dir: str | Path, world_hash: str) -> tuple[ResidualMLP, dict[str, Any]]:
    """Load the network in ``model_dir`` made for the world with ``world_hash``; returns it and its card.

    Raises ModelError when the card or weights are missing or damaged (every file the card lists
    must match its sha256; a card without the list is refused) or the model was made for another world config.
    """
    d = Path(model_dir)
    card = read_card(d)
    if card.get("world_hash") != world_hash:
        raise ModelError(
            f"the residual model in {d} was made for world config {card.get('world_hash')}, but the config in use is "
            f"{world_hash}; train it again for this config (`ttrobot train residual --data ... --out {d}`)"
        )
    wpath = d / WEIGHTS_FILE
    check_card_files(card, d, [wpath.name], retrain=f"`ttrobot train residual --data ... --out {d}`")
    from safetensors import SafetensorError
    from safetensors.numpy import load_file

    try:
        t = load_file(str(wpath))
    except (SafetensorError, OSError, ValueError) as exc:
        raise ModelError(f"{wpath} is damaged ({exc}); train the model again") from None
    missing = [k for k in _TENSORS if k not in t]
    if missing:
        raise ModelError(f"{wpath} lacks tensors {missing}; train the model again")
    norm = Normaliser(t["x_mean"], t["x_scale"], t["y_center"], t["y_scale"])
    return ResidualMLP(t["W1"], t["b1"], t["W2"], t["b2"], norm), card


def r2_score(y_true: np.ndarray, y_pred: np.ndarray) -> float:
    """Coefficient of determination 1 - SS_res / SS_tot (as scikit-learn's, without importing it)."""
    ss_res = float(np.sum((y_true - y_pred) ** 2))
    ss_tot = float(np.sum((y_true - np.mean(y_true)) ** 2))
    return 1.0 - ss_res / ss_tot if ss_tot > 0.0 else (1.0 if ss_res == 0.0 else -math.inf)
