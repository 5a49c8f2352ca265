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
from ttrobot.errors import DataError, Refusal
from ttrobot.files import atomic_path, card_files, sha256_file, write_json
from ttrobot.models import AIM_DIR, created_utc, model_dir
from ttrobot.planning.hands import OMEGA_MIRROR, Hand, mirror_y_m
from ttrobot.strike.aim import (
    ACTIONS,
    AIM_OUTPUTS,
    CARD_FILE,
    FEATURE_SETS,
    FORMAT,
    WEIGHTS_FILE,
    AimPlanner,
    LandingMLP,
    feature_set_for,
    members,
    mirror_features,
    model_inputs,
)
from ttrobot.strike.aim_guide import INVERSE, RANK, SearchGuide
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


def fit(X: np.ndarray, Y: np.ndarray, hidden: int, epochs: int, seed: int, *, batch: int | None = None,
        shared_y_scale: bool = False) -> dict[str, np.ndarray]:
    """An MLP's tensors (numpy, float32) fitted to ``X`` -> ``Y`` on MSE.

    ``batch`` None: ``epochs`` full-batch Adam steps, lr 1e-2 cosine to 1e-4 (the landing models'). Else ``epochs``
    passes over shuffled minibatches of ``batch`` rows (a seeded permutation each), lr 2e-3 cosine to 0 over all steps
    (the guide's, of 10^4 rows and 256 outputs). ``shared_y_scale``: one mean and scale for every output (outputs of
    one kind, e.g. the costs of all the search's candidates: a column that hardly varies is not magnified).
    """
    import torch

    threads, det = torch.get_num_threads(), torch.are_deterministic_algorithms_enabled()
    torch.set_num_threads(1)
    torch.use_deterministic_algorithms(True)
    try:
        torch.manual_seed(seed)
        x_mean, x_scale = X.mean(axis=0), X.std(axis=0)
        x_scale = np.where(x_scale > 1e-9, x_scale, 1.0)
        y_mean, y_scale = Y.mean(axis=0), np.maximum(Y.std(axis=0), 1e-3)
        if shared_y_scale:
            y_mean, y_scale = np.full(Y.shape[1], Y.mean()), np.full(Y.shape[1], max(float(Y.std()), 1e-3))
        xt = torch.tensor((X - x_mean) / x_scale, dtype=torch.float32)
        yt = torch.tensor((Y - y_mean) / y_scale, dtype=torch.float32)
        net = torch.nn.Sequential(torch.nn.Linear(X.shape[1], hidden), torch.nn.Tanh(), torch.nn.Linear(hidden, hidden),
                                  torch.nn.Tanh(), torch.nn.Linear(hidden, Y.shape[1]))
        if batch is None:
            opt = torch.optim.Adam(net.parameters(), lr=1e-2)
            sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=epochs, eta_min=1e-4)
            for _ in range(epochs):
                opt.zero_grad()
                loss = torch.mean((net(xt) - yt) ** 2)
                loss.backward()
                opt.step()
                sched.step()
        else:
            b = max(1, min(batch, len(xt)))
            starts = range(0, len(xt) - b + 1, b)
            opt = torch.optim.Adam(net.parameters(), lr=2e-3)
            sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=epochs * len(starts))
            gen = torch.Generator().manual_seed(seed)
            for _ in range(epochs):
                perm = torch.randperm(len(xt), generator=gen)
                for i in starts:
                    idx = perm[i:i + b]
                    opt.zero_grad()
                    loss = torch.mean((net(xt[idx]) - yt[idx]) ** 2)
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


GUIDE_HOLDOUT = 0.1
"""The share of the guide's contexts held out for its card's figures (the shipped guide learns from the rest)."""


def guide_contexts(planner: AimPlanner, cfg: Config, n: int, seed: int) -> dict[str, np.ndarray]:
    """``n`` balls and targets as the search meets them, each with the full search's answer (the guide's data).

    The balls are the config's launcher's (a quarter the narrow launcher's under the whole table: the planner serves
    ``--launcher ranges`` too), flown by the world's flight model to the plane (p_s; the features at the plane the
    crossing's velocity and the launch spin); the targets uniform over :func:`ttrobot.strike.targets.target_region`;
    the hand a fair coin (a backhand is searched as the forehand it mirrors). Returns ``ctx`` (the search's ball rows),
    ``target`` (forehand frame), ``x`` (the guide's inputs), ``cost`` (the candidates' costs, inf where none lands),
    ``action`` (the full search's refined answer) and ``best_cost`` (its cost)."""
    from ttrobot.config import with_launcher  # noqa: PLC0415
    from ttrobot.physics.shooting import FlightModel  # noqa: PLC0415
    from ttrobot.sim.launcher import Launcher  # noqa: PLC0415
    from ttrobot.strike.targets import target_region  # noqa: PLC0415

    rng = np.random.default_rng([seed, 0x6A1DE])
    modes = [(cfg.launcher.mode, n)]
    if cfg.launcher.mode == "whole_table":
        modes = [("whole_table", n - n // 4), ("ranges", n // 4)]
    nf, spin = len(planner.features), planner.uses_ball_at_plane
    rows: dict[str, list[np.ndarray]] = {k: [] for k in ("ctx", "target", "x", "cost", "action", "best_cost")}
    for mode, m in modes:
        c = with_launcher(cfg, mode)
        launcher, flight, region = Launcher(c), FlightModel.from_config(c), target_region(c)
        got = tries = 0
        while got < m:
            tries += 1
            if tries > 20 * m + 100:
                raise DataError(f"the {mode} launcher gave only {got} of {m} balls that cross the striking plane; check "
                                "[launcher] and [strike_window]")
            p0, v0, w0 = launcher.sample(rng)
            f = flight.fly(p0, v0, w0)
            target = region.sample(rng, 1)[0]
            hand = Hand.BACKHAND if rng.random() < 0.5 else Hand.FOREHAND
            if not np.all(np.isfinite(f.crossing_m)):
                continue
            chk = planner._check(v0, f.crossing_m, target, hand, f.crossing_v_m_s if spin else None, w0 if spin else None, p0)
            if isinstance(chk, Refusal):
                continue
            ctx, t = chk
            cost, pred = planner._cost(ctx, planner.coarse, t)
            i = int(np.argmin(cost))
            if not np.isfinite(cost[i]):
                continue
            best, _ = planner._refine(ctx, planner.coarse[i], t, np.ones(len(ACTIONS)), float(cost[i]), pred[i])
            bc, _ = planner._cost(ctx, best[None, :], t)
            for k, v in (("ctx", ctx), ("target", t), ("x", np.concatenate((ctx[:nf], t))), ("cost", cost),
                         ("action", best), ("best_cost", bc[:1])):
                rows[k].append(np.asarray(v, float))
            got += 1
    return {k: np.array(v) for k, v in rows.items()}


def fit_guide(cfg: Config, tensors: dict[str, np.ndarray], card: dict[str, Any], seed: int) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """The search's guide (:mod:`ttrobot.strike.aim_guide`) for the planner of ``tensors`` and ``card``: its tensors
    and its card entry (what it learnt from, and the guided search's cost against the full one's on held-out balls)."""
    import dataclasses  # noqa: PLC0415

    sc = cfg.strike
    t0 = time.perf_counter()
    full_cfg = dataclasses.replace(cfg, strike=dataclasses.replace(sc, aim_guide_rows=0))
    planner = AimPlanner(full_cfg, tensors, card)  # the full search, whose answers the guide learns
    d = guide_contexts(planner, cfg, sc.aim_guide_contexts, seed)
    label_s = time.perf_counter() - t0
    n = len(d["x"])
    n_te = min(n - 1, max(1, int(round(GUIDE_HOLDOUT * n))))
    tr, te = np.arange(n - n_te), np.arange(n - n_te, n)
    # the ranker learns each candidate's cost as a distance (its square root), clipped at 1 m: a candidate that does
    # not land or lands far is "bad", how bad does not matter
    Z = np.sqrt(np.minimum(np.nan_to_num(d["cost"], nan=1.0, posinf=1.0), 1.0))
    out = {f"{RANK}{k}": v for k, v in fit(d["x"][tr], Z[tr], sc.aim_guide_hidden, sc.aim_guide_epochs, seed,
                                             batch=512, shared_y_scale=True).items()}
    out.update({f"{INVERSE}{k}": v for k, v in fit(d["x"][tr], d["action"][tr], sc.aim_guide_hidden, sc.aim_guide_epochs,
                                                     seed + 1, batch=512).items()})
    planner.guide = SearchGuide(out, len(planner.features) + 2, len(planner.coarse), len(ACTIONS))
    planner._guide_rows = max(1, min(sc.aim_guide_rows or 16, len(planner.coarse)))
    guided = np.full(n_te, np.inf)
    for j, i in enumerate(te):
        g = planner.guided(d["ctx"][i], d["target"][i])
        if g is not None:
            guided[j] = planner._cost(d["ctx"][i], g[0][None, :], d["target"][i])[0][0]
    e_g = np.sqrt(np.minimum(guided, 1.0))
    e_f = np.sqrt(np.minimum(d["best_cost"][te, 0], 1.0))
    entry = {
        "model": f"ranker MLP {d['x'].shape[1]} -> {sc.aim_guide_hidden} tanh -> {sc.aim_guide_hidden} tanh -> "
                 f"{len(planner.coarse)} (each candidate's search cost, its square root clipped at 1 m) and inverse MLP of "
                 f"the same hidden shape -> {len(ACTIONS)} (the full search's refined action)",
        "inputs": list(planner.features) + ["target_x_m", "target_y_m"],
        "contexts": int(n), "train": int(len(tr)), "test": int(n_te), "seed": seed,
        "launchers": ["whole_table", "ranges"] if cfg.launcher.mode == "whole_table" else [cfg.launcher.mode],
        "training": {"hidden": sc.aim_guide_hidden, "epochs": sc.aim_guide_epochs,
                     "optimizer": "Adam, lr 2e-3 cosine to 0, minibatches of 512"},
        "metrics_rows": int(planner._guide_rows),
        # the search's own cost (squared landing error + the net's and the spread's terms) as a distance, m
        "metrics": {"guided_sqrt_cost_median_m": float(np.median(e_g)), "full_sqrt_cost_median_m": float(np.median(e_f)),
                    "guided_sqrt_cost_mean_m": float(np.mean(e_g)), "full_sqrt_cost_mean_m": float(np.mean(e_f)),
                    "share_worse_by_1cm": float(np.mean(e_g > e_f + 0.01)),
                    "share_better_by_1cm": float(np.mean(e_g < e_f - 0.01)),
                    "share_unguided": float(np.mean(~np.isfinite(guided)))},
        "label_s": label_s, "fit_s": time.perf_counter() - t0 - label_s,
    }
    return out, entry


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
        "version": __version__,
        "created_utc": created_utc(),
    }
    if sc.aim_guide_contexts > 0:  # the search's guide, learnt from this planner's own full search
        guide, card["guide"] = fit_guide(cfg, tensors, card, seed)
        tensors.update(guide)
    out.mkdir(parents=True, exist_ok=True)
    with atomic_path(out / WEIGHTS_FILE) as tmp:
        save_file(tensors, str(tmp))
    card["files"] = card_files(out, [WEIGHTS_FILE])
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
    g = card.get("guide")
    if g:
        gm = g["metrics"]
        print(f"  the search's guide, on {g['test']} held-out balls ({g['contexts']} labelled in {g['label_s']:.1f} s, fitted in "
              f"{g['fit_s']:.1f} s): the guided search's cost {100 * gm['guided_sqrt_cost_median_m']:.1f} cm at the median "
              f"(the full search's {100 * gm['full_sqrt_cost_median_m']:.1f}); {100 * gm['share_worse_by_1cm']:.1f}% of balls "
              f"worse by 1 cm or more, {100 * gm['share_better_by_1cm']:.1f}% better")
    return 0
