"""`ttrobot train aim`: fit the aim planner's landing model (v0, p_s[, v_s, w_s], orientation offset, omega) -> p_L in PyTorch.

The ball features are the world's feature set (:func:`ttrobot.strike.aim.feature_set_for`; ``--features`` to choose):
``spin`` learns from the estimator's incoming velocity and spin at the plane as the strike data recorded them
(``collect strike --strike-point tracking``: the robot's estimates from camera samples, never the simulator's).

The rows are the strikes that met the ball and came down on z = r without touching the net
(:func:`ttrobot.strike.features.training_mask` over every orientation, the base pose's rows too).
``[strike] aim_ensemble`` MLPs (seeds in a row) with two tanh layers of ``aim_hidden`` units learn the
landing (x, y) on MSE with full-batch Adam (``aim_epochs`` steps, the learning rate cosine-annealed),
on one thread with deterministic algorithms; a regression of the same shape learns how high the
ball passes the net (``z_net_m``, over every strike that reached it). Their metrics (on a held-out
``[strike] test_fraction``) go on the card; the shipped
models are then refit on every row. The
directory gets ``aim.safetensors`` and ``card.json`` (see :mod:`ttrobot.strike.aim`).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import numpy as np

from ttrobot import __version__
from ttrobot.config import Config
from ttrobot.errors import DataError
from ttrobot.files import atomic_path, card_files, sha256_file, write_json
from ttrobot.models import AIM_DIR, created_utc, model_dir
from ttrobot.planning.hands import OMEGA_MIRROR, mirror_y_m
from ttrobot.strike.aim import (
    ACTIONS,
    AIM_OUTPUTS,
    CARD_FILE,
    FEATURE_SETS,
    FORMAT,
    WEIGHTS_FILE,
    LandingMLP,
    feature_set_for,
    members,
    mirror_features,
)
from ttrobot.strike.baselines import split_indices
from ttrobot.strike.features import strike_hash, training_mask

MIN_ROWS = 30
"""Fewer usable strikes than this cannot teach a landing model anything (it takes hundreds to aim well: see the card's metrics)."""


def _mirror_backhand(cols: dict[str, Any], m: np.ndarray, X: np.ndarray, Y: np.ndarray | None, cfg: Config,
                     features: tuple[str, ...]) -> None:
    """Backhand rows (column ``hand``) as the forehand strikes they mirror in y = the base's (planning/hands.py):
    v0_y (v_s's y, w_s's x and z) negated, p_s's y and the landing's y mirrored, the aim offset's yaw and tilt and J4
    and J6 negated, so one model learns both hands (in place)."""
    if "hand" not in cols:
        return
    back = np.asarray(cols["hand"])[m] == "backhand"
    if not back.any():
        return
    y0 = mirror_y_m(cfg)
    nf = len(features)
    Xb = X[back]
    mirror_features(Xb, features, y0)
    X[back] = Xb
    X[back, nf:nf + 2] = -X[back, nf:nf + 2]  # yaw, tilt
    X[back, nf + 2:] = X[back, nf + 2:] * OMEGA_MIRROR
    if Y is not None:
        Y[back, 1] = 2.0 * y0 - Y[back, 1]


def _finite(cols: dict[str, Any], names: tuple[str, ...]) -> np.ndarray:
    return np.all(np.isfinite(np.column_stack([np.asarray(cols[c], float) for c in names])), axis=1)


def aim_xy(cols: dict[str, Any], cfg: Config, features: tuple[str, ...] = FEATURE_SETS["base"]) -> tuple[np.ndarray, np.ndarray]:
    """Inputs X (n, ``features`` + :data:`ACTIONS`) and landings Y (n, 2) of the usable rows (backhands as the
    forehands they mirror)."""
    m = training_mask(cols, base_only=False) & _finite(cols, features)
    X = np.column_stack([np.asarray(cols[c], float)[m] for c in features + ACTIONS])
    Y = np.column_stack([np.asarray(cols[c], float)[m] for c in AIM_OUTPUTS])
    _mirror_backhand(cols, m, X, Y, cfg, features)
    return X, Y


def clearance_xy(cols: dict[str, Any], cfg: Config,
                 features: tuple[str, ...] = FEATURE_SETS["base"]) -> tuple[np.ndarray, np.ndarray]:
    """Inputs X (n, ``features`` + :data:`ACTIONS`) and the ball's height at the net's front plane Y (n, 1) of every
    strike that met the ball and reached the net (those that touched it too: their heights say how low is too low;
    backhands mirrored)."""
    ok = (np.asarray(cols["status"]) == "ok") & np.asarray(cols["contact"], bool)
    X = np.column_stack([np.asarray(cols[c], float)[ok] for c in features + ACTIONS])
    Y = np.asarray(cols["z_net_m"], float)[ok][:, None]
    _mirror_backhand(cols, ok, X, None, cfg, features)
    fin = np.all(np.isfinite(X), axis=1) & np.isfinite(Y[:, 0])
    return X[fin], Y[fin]


def fit(X: np.ndarray, Y: np.ndarray, hidden: int, epochs: int, seed: int) -> dict[str, np.ndarray]:
    """An MLP's tensors (numpy, float32) fitted to ``X`` -> ``Y`` on MSE."""
    import torch

    threads, det = torch.get_num_threads(), torch.are_deterministic_algorithms_enabled()
    torch.set_num_threads(1)
    torch.use_deterministic_algorithms(True)
    try:
        torch.manual_seed(seed)
        x_mean, x_scale = X.mean(axis=0), X.std(axis=0)
        x_scale = np.where(x_scale > 1e-9, x_scale, 1.0)
        y_mean, y_scale = Y.mean(axis=0), np.maximum(Y.std(axis=0), 1e-3)
        xt = torch.tensor((X - x_mean) / x_scale, dtype=torch.float32)
        yt = torch.tensor((Y - y_mean) / y_scale, dtype=torch.float32)
        net = torch.nn.Sequential(torch.nn.Linear(X.shape[1], hidden), torch.nn.Tanh(), torch.nn.Linear(hidden, hidden),
                                  torch.nn.Tanh(), torch.nn.Linear(hidden, Y.shape[1]))
        opt = torch.optim.Adam(net.parameters(), lr=1e-2)
        sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=epochs, eta_min=1e-4)
        for _ in range(epochs):
            opt.zero_grad()
            loss = torch.mean((net(xt) - yt) ** 2)
            loss.backward()
            opt.step()
            sched.step()
        lin = [m for m in net if isinstance(m, torch.nn.Linear)]
        t = {f"W{i + 1}": m.weight.detach().numpy().T.copy() for i, m in enumerate(lin)}
        t.update({f"b{i + 1}": m.bias.detach().numpy().copy() for i, m in enumerate(lin)})
    finally:
        torch.set_num_threads(threads)
        torch.use_deterministic_algorithms(det)
    t.update({"x_mean": x_mean, "x_scale": x_scale, "y_mean": y_mean, "y_scale": y_scale})
    return {k: np.ascontiguousarray(v, dtype=np.float32) for k, v in t.items()}


def fit_ensemble(X: np.ndarray, Y: np.ndarray, hidden: int, epochs: int, seed: int, n: int) -> dict[str, np.ndarray]:
    """``n`` landing MLPs of seeds ``seed``, ``seed + 1``, ...; member i's tensors under ``m{i}_``."""
    out: dict[str, np.ndarray] = {}
    for i in range(n):
        out.update({f"m{i}_{k}": v for k, v in fit(X, Y, hidden, epochs, seed + i).items()})
    return out


def landing_errors(t: dict[str, np.ndarray], X: np.ndarray, Y: np.ndarray) -> dict[str, float]:
    """Median, p90 and max distance (m) between the ensemble's landings and the true ones."""
    e = np.hypot(*(members(t)(X) - Y).T)
    return {"median_m": float(np.median(e)), "p90_m": float(np.percentile(e, 90)), "max_m": float(np.max(e))}


def choose_features(cols: dict[str, Any], cfg: Config, choice: str = "auto") -> tuple[str, str]:
    """The feature set's name for these data and why: ``auto`` is the world's (:func:`feature_set_for`), unless the
    data carry no estimate of the ball at the plane (p_s from the two-sample estimator or the truth): then ``base``.
    DataError when ``spin`` is asked for and the data cannot give it."""
    if choice not in ("auto", *FEATURE_SETS):
        raise DataError(f"aim feature set {choice!r} is not one of auto, {', '.join(FEATURE_SETS)}")
    name = feature_set_for(cfg) if choice == "auto" else choice
    if name == "base":
        return name, "the world's" if choice == "auto" else "asked for"
    ok = training_mask(cols, base_only=False)
    have = int((ok & _finite(cols, FEATURE_SETS[name])).sum())
    if have >= max(MIN_ROWS, ok.sum() // 2):
        return name, "the world's" if choice == "auto" else "asked for"
    if choice == "auto":
        return "base", (f"the data carry no estimate of the ball at the plane ({have} of {int(ok.sum())} usable rows): "
                        "collect them with `--strike-point tracking` to learn the spin")
    raise DataError(f"the data carry the ball's estimate at the plane (vs_*, ws_*) on only {have} of {int(ok.sum())} "
                    "usable rows; collect them with `ttrobot collect strike --strike-point tracking`")


def train(cfg: Config, data: Path, out: Path, seed: int = 0, features: str = "auto") -> dict[str, Any]:
    """Fit, evaluate on the held-out share, refit on all rows, write; returns the card (also ``out/card.json``).

    ``features``: ``auto`` (:func:`choose_features`), or a name of :data:`FEATURE_SETS`.
    """
    from safetensors.numpy import save_file

    from ttrobot.data.strike import read_strike_data

    cols, meta = read_strike_data(data, cfg)
    fset, why = choose_features(cols, cfg, features)
    feats = FEATURE_SETS[fset]
    X, Y = aim_xy(cols, cfg, feats)
    if len(X) < MIN_ROWS:
        raise DataError(f"{data} has only {len(X)} usable strikes (paddle contact, landed, no net) of {len(cols['throw'])}; "
                        f"collect more (at least {MIN_ROWS})")
    sc = cfg.strike
    tr, te = split_indices(len(X), sc.test_fraction, seed)
    t0 = time.perf_counter()
    held = fit_ensemble(X[tr], Y[tr], sc.aim_hidden, sc.aim_epochs, seed, sc.aim_ensemble)
    metrics: dict[str, Any] = {"test": landing_errors(held, X[te], Y[te]), "train": landing_errors(held, X[tr], Y[tr])}
    # the shipped ensemble learns from every row (the metrics above are of the same fit on the training split)
    tensors = fit_ensemble(X, Y, sc.aim_hidden, sc.aim_epochs, seed, sc.aim_ensemble)
    # the net: how high the ball passes it, over every strike that reached it (the landing model never sees net balls)
    XN, YN = clearance_xy(cols, cfg, feats)
    ntr, nte = split_indices(len(XN), sc.test_fraction, seed)
    clear = fit(XN[ntr], YN[ntr], sc.aim_hidden, sc.aim_epochs, seed)
    e = np.abs(LandingMLP(clear)(XN[nte])[:, 0] - YN[nte, 0])
    metrics["net_clearance"] = {"test_rows": int(len(nte)), "mae_m": float(np.mean(e)), "p90_abs_m": float(np.percentile(e, 90))}
    clear = fit(XN, YN, sc.aim_hidden, sc.aim_epochs, seed)
    tensors.update({f"net_{k}": v for k, v in clear.items()})
    fit_s = time.perf_counter() - t0
    A = X[:, len(feats):]
    out.mkdir(parents=True, exist_ok=True)
    with atomic_path(out / WEIGHTS_FILE) as tmp:
        save_file(tensors, str(tmp))
    card = {
        "format": FORMAT,
        "model": f"{sc.aim_ensemble} x MLP {X.shape[1]} -> {sc.aim_hidden} tanh -> {sc.aim_hidden} tanh -> 2 (landing x, y), "
                 "averaged, with a net clearance model; searched over actions",
        "features": list(feats + ACTIONS),
        "feature_set": {"name": fset, "why": why},
        "outputs": list(AIM_OUTPUTS),
        "world_hash": cfg.world_hash(),
        "conditions_hash": cfg.conditions_hash(),
        "conditions": cfg.conditions(),
        "strike_hash": strike_hash(cfg),
        "config_hash": cfg.hash(),
        "dataset": {"path": str(data), "sha256": sha256_file(Path(data)), "seed": meta.get("ttrobot.seed"),
                    "throws": meta.get("ttrobot.throws"), "strike_point_source": meta.get("ttrobot.strike_point_source")},
        "train_rows": int(len(X)),
        "action_box": {"names": list(ACTIONS), "low": A.min(axis=0).tolist(), "high": A.max(axis=0).tolist()},
        "split": {"test_fraction": sc.test_fraction, "seed": seed, "train": int(len(tr)), "test": int(len(te))},
        "training": {"hidden": sc.aim_hidden, "epochs": sc.aim_epochs, "optimizer": "Adam, lr 1e-2 cosine to 1e-4, full batch"},
        "metrics": metrics,
        "fit_s": fit_s,
        "files": card_files(out, [WEIGHTS_FILE]),
        "version": __version__,
        "created_utc": created_utc(),
    }
    write_json(out / CARD_FILE, card)  # last: a card names only files already in place
    return card


def cli_train(args: argparse.Namespace, cfg: Config) -> int:
    t0 = time.perf_counter()
    out = model_dir(args, AIM_DIR)
    card = train(cfg, Path(args.data), out, args.seed, getattr(args, "features", "auto"))
    m = card["metrics"]["test"]
    fs = card["feature_set"]
    print(f"wrote {out}: landing model on {card['train_rows']} strikes in {time.perf_counter() - t0:.1f} s")
    print(f"  features: {fs['name']} ({fs['why']}): {', '.join(card['features'][:-len(ACTIONS)])}")
    print(f"  held-out landing prediction error: median {100 * m['median_m']:.1f} cm, p90 {100 * m['p90_m']:.1f} cm, "
          f"max {100 * m['max_m']:.1f} cm ({card['split']['test']} strikes)")
    return 0
