"""`ttrobot train strike`: fit the paper's random forest (Algorithm 2) on strike data, export it to ONNX, write its card.

The forest (``[strike] n_estimators`` trees and ``min_samples_leaf``, scikit-learn's defaults otherwise) learns
(v0, p_s, p_L) -> omega4..6 from the strikes that met the ball and came down without touching
the net (:func:`ttrobot.strike.features.training_mask`). Its metrics come from a held-out
``[strike] test_fraction`` of those rows; the forest that is shipped is then refit on all of them.
The directory gets ``forest.skops``, ``forest.onnx`` and ``card.json`` (see :mod:`ttrobot.strike.planner`).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from ttrobot import __version__
from ttrobot.config import Config
from ttrobot.errors import DataError
from ttrobot.files import atomic_path, card_files, write_bytes, write_json
from ttrobot.models import STRIKE_DIR, created_utc, model_dir
from ttrobot.strike.baselines import per_output_metrics, random_forest, split_indices
from ttrobot.strike.features import FEATURES, OUTPUTS, strike_hash, xy
from ttrobot.strike.planner import CARD_FILE, FORMAT, ONNX_FILE, SKOPS_FILE, file_sha256, onnx_session

MIN_ROWS = 20
"""Fewer usable strikes than this cannot make a forest worth the name."""


def load_training_data(cfg: Config, data: Path) -> tuple[np.ndarray, np.ndarray, dict[str, str]]:
    """X (n, 8), Y (n, 3) and the file metadata of the usable rows of a strike data set."""
    from ttrobot.data.strike import read_strike_data
    from ttrobot.planning.hands import mirror_y_m

    cols, meta = read_strike_data(data, cfg)
    X, Y = xy(cols, mirror_y_m=mirror_y_m(cfg))  # backhand strikes as the forehand strikes they mirror
    if len(X) < MIN_ROWS:
        raise DataError(
            f"{data} has only {len(X)} usable strikes (paddle contact, landed, no net) of {len(cols['throw'])}; "
            f"collect more (at least {MIN_ROWS})"
        )
    return X, Y, meta


def landing_envelope(cfg: Config, X: np.ndarray) -> dict[str, list[float]] | None:
    """The 2nd-98th percentile box of the training landings on the opponent's half: where the data say balls can go."""
    pL = X[:, 6:8]
    opp = (pL[:, 0] > cfg.table.length_m / 2) & (pL[:, 0] <= cfg.table.length_m) & (pL[:, 1] >= 0) & (pL[:, 1] <= cfg.table.width_m)
    if opp.sum() < MIN_ROWS:
        return None
    lo, hi = np.percentile(pL[opp], 2, axis=0), np.percentile(pL[opp], 98, axis=0)
    return {"x": [float(lo[0]), float(hi[0])], "y": [float(lo[1]), float(hi[1])]}


def export_onnx(forest: Any, path: Path) -> None:
    """Write ``forest`` as an ONNX model with one float32 input (n, 8) and output (n, 3)."""
    from skl2onnx import convert_sklearn
    from skl2onnx.common.data_types import FloatTensorType

    onx = convert_sklearn(
        forest,
        initial_types=[("X", FloatTensorType([None, len(FEATURES)]))],
        final_types=[("omega", FloatTensorType([None, len(OUTPUTS)]))],
        target_opset={"": 17, "ai.onnx.ml": 3},
    )
    write_bytes(path, onx.SerializeToString())


def train(cfg: Config, data: Path, out: Path, seed: int = 0) -> dict[str, Any]:
    """Fit, evaluate, refit, export; returns the card (also written to ``out/card.json``)."""
    import skops.io as sio

    X, Y, meta = load_training_data(cfg, data)
    n = cfg.strike.n_estimators
    tr, te = split_indices(len(X), cfg.strike.test_fraction, seed)
    t0 = time.perf_counter()
    leaf = cfg.strike.min_samples_leaf
    held = random_forest(n, seed, leaf).fit(X[tr], Y[tr])
    metrics = per_output_metrics(Y[te], held.predict(X[te]))
    # a velocity the data hold constant (``[strike] omega_sampling``) has no variance to explain
    metrics["r2"] = [None if c else v for v, c in zip(metrics["r2"], np.ptp(Y, axis=0) == 0.0)]  # type: ignore[misc]
    forest = random_forest(n, seed, leaf).fit(X, Y)
    fit_s = time.perf_counter() - t0
    out.mkdir(parents=True, exist_ok=True)
    with atomic_path(out / SKOPS_FILE) as tmp:
        sio.dump(forest, tmp)
    export_onnx(forest, out / ONNX_FILE)
    # the exported graph must give the forest's answers (float32 rounding: see strike/planner.py)
    sess = onnx_session(out / ONNX_FILE)
    probe = X[: min(len(X), 256)]
    onnx_out = sess.run(None, {sess.get_inputs()[0].name: probe.astype(np.float32)})[0]
    onnx_err = float(np.max(np.abs(onnx_out - forest.predict(probe.astype(np.float32)))))
    card = {
        "format": FORMAT,
        "model": f"RandomForestRegressor(n_estimators={n}, min_samples_leaf={leaf})",
        "n_estimators": n,
        "features": list(FEATURES),
        "outputs": list(OUTPUTS),
        "world_hash": cfg.world_hash(),
        "conditions_hash": cfg.conditions_hash(),
        "conditions": cfg.conditions(),
        "strike_hash": strike_hash(cfg),
        "config_hash": cfg.hash(),
        "dataset": {
            "path": str(data),
            "sha256": file_sha256(Path(data)),
            "seed": meta.get("ttrobot.seed"),
            "throws": meta.get("ttrobot.throws"),
            "strike_point_source": meta.get("ttrobot.strike_point_source"),
            "omega_sampling": json.loads(meta.get("ttrobot.omega_sampling", "null")),
        },
        "train_rows": int(len(X)),
        "landing_envelope_m": landing_envelope(cfg, X),
        "split": {"test_fraction": cfg.strike.test_fraction, "seed": seed, "train": int(len(tr)), "test": int(len(te))},
        "metrics": {
            "test_r2": metrics["r2"], "test_mae_rad_s": metrics["mae"], "test_mse_rad2_s2": metrics["mse"],
            "onnx_vs_sklearn_max_abs_rad_s": onnx_err,
        },
        "fit_s": fit_s,
        "files": card_files(out, [ONNX_FILE, SKOPS_FILE]),
        "version": __version__,
        "created_utc": created_utc(),
    }
    write_json(out / CARD_FILE, card)  # last: a card names only files already in place
    return card


def cli_train(args: argparse.Namespace, cfg: Config) -> int:
    t0 = time.perf_counter()
    out = model_dir(args, STRIKE_DIR)
    card = train(cfg, Path(args.data), out, args.seed)
    m = card["metrics"]
    print(f"wrote {out}: RF-{card['n_estimators']} on {card['train_rows']} strikes "
          f"(p_s from {card['dataset']['strike_point_source']}) in {time.perf_counter() - t0:.1f} s")
    for label, r2, mae in zip(("roll", "pitch", "yaw"), m["test_r2"], m["test_mae_rad_s"]):
        r2_text = "   n/a (held constant in the data)" if r2 is None else f"{r2:6.3f}"
        print(f"  held-out {label:5s}  R2 {r2_text}  MAE {mae:.3f} rad/s")
    print(f"  ONNX vs scikit-learn: max |difference| {m['onnx_vs_sklearn_max_abs_rad_s']:.2e} rad/s")
    return 0
