"""`ttrobot train aim`: fit the aim planner's physics prior and its landing model (v0, p_s, offset, omega, prior) -> p_L.


The ball features are the world's feature set (:func:`ttrobot.strike.aim.feature_set_for`; ``--features`` to choose):
``spin`` learns from the estimator's incoming velocity and spin at the plane as the strike data recorded them
(``collect strike --strike-point tracking``: the robot's estimates from camera samples, never the simulator's).

First the physics prior's four constants (:mod:`ttrobot.strike.aim_prior`: the wrist's acceleration, the paddle's
restitution and friction) are fitted to the training split's landings by least squares; then the MLPs learn the
residual of the landing (and of the net height) from the prior, with the prior's outputs as inputs too. Several data
sets can be learnt as one (``--data A B``: the narrow launcher's strikes and the whole table's, one planner for both).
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
from collections.abc import Sequence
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
    model_inputs,
)
from ttrobot.strike.aim_prior import CONSTANTS, StrikePrior, fit_constants
from ttrobot.strike.baselines import split_indices
from ttrobot.strike.features import strike_hash, training_mask

MIN_ROWS = 30
"""Fewer usable strikes than this cannot teach a landing model anything (it takes hundreds to aim well: see the card's metrics)."""


def _concat(parts: list[dict[str, Any]]) -> dict[str, Any]:
    """The columns of several strike data sets as one (the columns they all have)."""
    keys = [k for k in parts[0] if all(k in p for p in parts[1:])]
    return {k: np.concatenate([np.asarray(p[k]) for p in parts]) for k in keys}


def _finite(cols: dict[str, Any], names: tuple[str, ...]) -> np.ndarray:
    return np.all(np.isfinite(np.column_stack([np.asarray(cols[c], float) for c in names])), axis=1)


def ball_rows(cols: dict[str, Any], m: np.ndarray, cfg: Config,
              features: tuple[str, ...] = FEATURE_SETS["base"]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For the rows in ``m``: the models' ball and action inputs X (n, ``features`` + :data:`ACTIONS`), the
    incoming velocity at the plane (n, 3; the world's flight model from camera sample 0 with v0, as the planner
    computes it) and p_s (n, 3), backhand rows given as the forehand strikes they mirror in y = the base's
    (planning/hands.py: v0_y (v_s's y, w_s's x and z) and the velocity's y negated, p_s's y mirrored, yaw, tilt, J4 and
    J6 negated)."""
    from ttrobot.physics.shooting import FlightModel

    X = np.column_stack([np.asarray(cols[c], float)[m] for c in features + ACTIONS])
    PS = np.column_stack([np.asarray(cols[f"ps_{a}_m"], float)[m] for a in "xyz"])
    P0 = np.column_stack([np.asarray(cols[f"p0_{a}_m"], float)[m] for a in "xyz"])
    V0 = np.column_stack([np.asarray(cols[f"v0_{a}_m_s"], float)[m] for a in "xyz"])
    fm = FlightModel.from_config(cfg)
    VIN = np.array([fm.fly(p, v).crossing_v_m_s if np.all(np.isfinite(p)) and np.all(np.isfinite(v)) else np.full(3, np.nan)
                    for p, v in zip(P0, V0)]).reshape(-1, 3)
    if "hand" in cols:
        back = np.asarray(cols["hand"])[m] == "backhand"
        if back.any():
            y0 = mirror_y_m(cfg)
            nf = len(features)
            Xb = X[back]
            mirror_features(Xb, features, y0)
            X[back] = Xb
            X[back, nf:nf + 2] = -X[back, nf:nf + 2]  # yaw, tilt
            X[back, nf + 2:] = X[back, nf + 2:] * OMEGA_MIRROR
            VIN[back, 1] = -VIN[back, 1]
            PS[back, 1] = 2.0 * y0 - PS[back, 1]
    return X, VIN, PS


def landing_rows(cols: dict[str, Any], cfg: Config, features: tuple[str, ...] = FEATURE_SETS["base"]
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The landing model's rows (:func:`~ttrobot.strike.features.training_mask` over every orientation): X, incoming
    velocity, p_s (see :func:`ball_rows`), the landings Y (n, 2), backhands mirrored, and the rows' indices in ``cols``;
    rows the flight model cannot fly (no crossing) are left out."""
    m = training_mask(cols, base_only=False) & _finite(cols, features)
    X, VIN, PS = ball_rows(cols, m, cfg, features)
    Y = np.column_stack([np.asarray(cols[c], float)[m] for c in AIM_OUTPUTS])
    if "hand" in cols:
        back = np.asarray(cols["hand"])[m] == "backhand"
        Y[back, 1] = 2.0 * mirror_y_m(cfg) - Y[back, 1]
    fin = np.all(np.isfinite(VIN), axis=1)
    return X[fin], VIN[fin], PS[fin], Y[fin], np.flatnonzero(m)[fin]


def aim_xy(cols: dict[str, Any], cfg: Config, features: tuple[str, ...] = FEATURE_SETS["base"]) -> tuple[np.ndarray, np.ndarray]:
    """Inputs X (n, ``features`` + :data:`ACTIONS`, without the prior) and landings Y (n, 2) of the landing model's rows
    (:func:`landing_rows`): what a model without the physics prior learns from (``benchmarks/aim_features.py``)."""
    X, _, _, Y, _ = landing_rows(cols, cfg, features)
    return X, Y


def advance_of(cols: dict[str, Any]) -> np.ndarray:
    """Each row's blade rule (column ``contact_advance_s``: :func:`ttrobot.strike.aim_prior.blade_point`), NaN (the
    blade at p_s) for data collected before it."""
    n = len(cols["throw"])
    return np.asarray(cols["contact_advance_s"], float) if "contact_advance_s" in cols else np.full(n, np.nan)


def clearance_rows(cols: dict[str, Any], cfg: Config, features: tuple[str, ...] = FEATURE_SETS["base"]
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The net model's rows: every strike that met the ball and reached the net (those that touched it too: their
    heights say how low is too low), as :func:`ball_rows`, the ball's height at the net's front plane (n,) and each
    row's blade rule (:func:`advance_of`)."""
    ok = (np.asarray(cols["status"]) == "ok") & np.asarray(cols["contact"], bool)
    X, VIN, PS = ball_rows(cols, ok, cfg, features)
    Z = np.asarray(cols["z_net_m"], float)[ok]
    fin = np.all(np.isfinite(X), axis=1) & np.isfinite(Z) & np.all(np.isfinite(VIN), axis=1)
    return X[fin], VIN[fin], PS[fin], Z[fin], advance_of(cols)[ok][fin]


def with_prior(prior: StrikePrior, X: np.ndarray, VIN: np.ndarray, PS: np.ndarray,
               advance_s: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The models' inputs (X, then the prior's outputs: :func:`ttrobot.strike.aim.model_inputs`) and the prior (n, 3);
    ``advance_s``: each row's blade rule (None: the blade at p_s)."""
    adv = np.full(len(X), np.nan) if advance_s is None else advance_s
    pri = prior.batch(VIN, PS, X[:, -len(ACTIONS):], advance_s=adv)
    return np.column_stack([X, pri]), pri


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


def landing_errors(t: dict[str, np.ndarray], X: np.ndarray, Y: np.ndarray, base: np.ndarray | None = None) -> dict[str, float]:
    """Median, p90 and max distance (m) between the ensemble's landings (plus ``base``, the prior's, if given) and the true ones."""
    P = members(t)(X) + (0.0 if base is None else base)
    e = np.hypot(*(P - Y).T)
    return {"median_m": float(np.median(e)), "p90_m": float(np.percentile(e, 90)), "max_m": float(np.max(e))}


def _errors(e: np.ndarray) -> dict[str, float]:
    e = e[np.isfinite(e)]
    return {"median_m": float(np.median(e)), "p90_m": float(np.percentile(e, 90))} if len(e) else {}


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


def train(cfg: Config, data: Path | Sequence[Path], out: Path, seed: int = 0, features: str = "auto") -> dict[str, Any]:
    """Fit, evaluate on the held-out share, refit on all rows, write; returns the card (also ``out/card.json``).

    ``data``: one strike data set or several (e.g. the narrow launcher's and the whole table's: one planner for both),
    learnt as one. The prior's constants are fitted on the training split's landings (so the held-out figures are
    honest) and shipped as fitted. ``features``: ``auto`` (:func:`choose_features`), or a name of :data:`FEATURE_SETS`.
    """
    from safetensors.numpy import save_file

    from ttrobot.data.strike import read_strike_data

    paths = [Path(data)] if isinstance(data, (str, Path)) else [Path(d) for d in data]
    read = [read_strike_data(p, cfg) for p in paths]
    cols = _concat([{**c, "_data": np.full(len(c["throw"]), i)} for i, (c, _) in enumerate(read)])
    fset, why = choose_features(cols, cfg, features)
    feats = FEATURE_SETS[fset]
    X, VIN, PS, Y, rows = landing_rows(cols, cfg, feats)
    ADV = advance_of(cols)[rows]
    if len(X) < MIN_ROWS:
        raise DataError(f"{', '.join(map(str, paths))} hold only {len(X)} usable strikes (paddle contact, landed, no net) of "
                        f"{len(cols['throw'])}; collect more (at least {MIN_ROWS})")
    sc = cfg.strike
    tr, te = split_indices(len(X), sc.test_fraction, seed)
    t0 = time.perf_counter()
    prior = StrikePrior.from_config(cfg)
    constants, prior_fit = fit_constants(prior, VIN[tr], PS[tr], X[tr, len(feats):], None, Y[tr], ADV[tr])
    prior = StrikePrior.from_config(cfg, constants)
    XP, pri = with_prior(prior, X, VIN, PS, ADV)
    R = Y - pri[:, :2]  # the landing model learns what the prior leaves out
    held = fit_ensemble(XP[tr], R[tr], sc.aim_hidden, sc.aim_epochs, seed, sc.aim_ensemble)
    metrics: dict[str, Any] = {"test": landing_errors(held, XP[te], Y[te], pri[te, :2]),
                               "train": landing_errors(held, XP[tr], Y[tr], pri[tr, :2]),
                               "prior_alone_test": _errors(np.hypot(*(pri[te, :2] - Y[te]).T))}
    if len(paths) > 1:  # each data set's own held-out figure (e.g. each launcher's)
        src = np.asarray(cols["_data"])[rows][te]
        e = np.hypot(*(members(held)(XP[te]) + pri[te, :2] - Y[te]).T)
        metrics["test_by_data"] = [{"path": str(p), "rows": int(np.sum(src == i)), **_errors(e[src == i])} for i, p in enumerate(paths)]
    # the shipped ensemble learns from every row (the metrics above are of the same fit on the training split)
    tensors = fit_ensemble(XP, R, sc.aim_hidden, sc.aim_epochs, seed, sc.aim_ensemble)
    # the net: how high the ball passes it, over every strike that reached it (the landing model never sees net balls)
    XN, VN, PN, ZN, AN = clearance_rows(cols, cfg, feats)
    XNP, pn = with_prior(prior, XN, VN, PN, AN)
    RN = (ZN - pn[:, 2])[:, None]
    ntr, nte = split_indices(len(XN), sc.test_fraction, seed)
    clear = fit(XNP[ntr], RN[ntr], sc.aim_hidden, sc.aim_epochs, seed)
    e = np.abs(LandingMLP(clear)(XNP[nte])[:, 0] - RN[nte, 0])
    metrics["net_clearance"] = {"test_rows": int(len(nte)), "mae_m": float(np.mean(e)), "p90_abs_m": float(np.percentile(e, 90)),
                                "prior_alone_mae_m": float(np.mean(np.abs(RN[nte, 0])))}
    clear = fit(XNP, RN, sc.aim_hidden, sc.aim_epochs, seed)
    tensors.update({f"net_{k}": v for k, v in clear.items()})
    fit_s = time.perf_counter() - t0
    A = X[:, len(feats):]
    out.mkdir(parents=True, exist_ok=True)
    with atomic_path(out / WEIGHTS_FILE) as tmp:
        save_file(tensors, str(tmp))
    datasets = [{"path": str(p), "sha256": sha256_file(p), "seed": meta.get("ttrobot.seed"), "throws": meta.get("ttrobot.throws"),
                 "strike_point_source": meta.get("ttrobot.strike_point_source")}
                for p, (_, meta) in zip(paths, read)]
    card = {
        "format": FORMAT,
        "model": f"physics prior (ball reflected off the moving paddle, flown to the table) + {sc.aim_ensemble} x MLP "
                 f"{XP.shape[1]} -> {sc.aim_hidden} tanh -> {sc.aim_hidden} tanh -> 2 (the landing's residual from the prior), "
                 "averaged, with a net clearance model (residual too); searched over actions",
        "features": list(model_inputs(feats)),
        "feature_set": {"name": fset, "why": why},
        "outputs": list(AIM_OUTPUTS),
        "world_hash": cfg.world_hash(),
        "conditions_hash": cfg.conditions_hash(),
        "conditions": cfg.conditions(),
        "strike_hash": strike_hash(cfg),
        "config_hash": cfg.hash(),
        # where the blade waited in the strikes learnt from (the whole-table rule, strike.aim_prior.blade_point): the
        # agent places it by the config's rule, so a model whose strikes were placed otherwise is refused at load
        "blade_rule": {"advance_s": sorted({float(a) for a in ADV if np.isfinite(a)}),
                       "drop_m": float(cfg.strike.whole_table_contact_drop_m)},
        "dataset": datasets[0],
        "datasets": datasets,
        "train_rows": int(len(X)),
        "action_box": {"names": list(ACTIONS), "low": A.min(axis=0).tolist(), "high": A.max(axis=0).tolist()},
        "prior": {"names": list(CONSTANTS), "constants": list(constants), "fit_train": prior_fit},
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
    data = args.data if isinstance(args.data, list) else [args.data]
    card = train(cfg, [Path(d) for d in data], out, args.seed, getattr(args, "features", "auto"))
    m, pa = card["metrics"]["test"], card["metrics"]["prior_alone_test"]
    fs = card["feature_set"]
    print(f"wrote {out}: physics prior + landing model on {card['train_rows']} strikes in {time.perf_counter() - t0:.1f} s")
    print(f"  features: {fs['name']} ({fs['why']}): {', '.join(card['features'][:-len(ACTIONS) - 3])}")
    print(f"  held-out landing prediction error: median {100 * m['median_m']:.1f} cm, p90 {100 * m['p90_m']:.1f} cm, "
          f"max {100 * m['max_m']:.1f} cm ({card['split']['test']} strikes); the prior alone: median "
          f"{100 * pa.get('median_m', float('nan')):.1f} cm, p90 {100 * pa.get('p90_m', float('nan')):.1f} cm")
    for d in card["metrics"].get("test_by_data", []):
        print(f"    {d['path']}: median {100 * d.get('median_m', float('nan')):.1f} cm, p90 "
              f"{100 * d.get('p90_m', float('nan')):.1f} cm ({d['rows']} strikes)")
    return 0
