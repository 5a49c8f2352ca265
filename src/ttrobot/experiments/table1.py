"""Table I of the paper: the residual MLP against scikit-learn regressors and the prior alone, on delta (y, z).

Every model sees the same split (:func:`ttrobot.estimation.dataset.split_data`), the same
normalised inputs (p0, v0, d, p_k) and normalised targets, the same training rows, and is scored
on the same held-out test throws (``estimation.test_throws``, 1000 as in the paper) with MSE, MAE
and R^2 on delta = p_s - p_k in y and z. The baselines use scikit-learn's defaults (the paper
names no settings), except the forests' sizes (20, 40, 80 trees, as in the paper) and fixed seeds.
The physics prior alone (delta-hat = 0) is a row too. The paper's numbers stand beside ours.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ttrobot.config import Config
from ttrobot.errors import ModelError
from ttrobot.estimation.dataset import ResidualData, Split, load_residual_data, split_data
from ttrobot.estimation.model import Normaliser, ResidualMLP, load_mlp
from ttrobot.estimation.train import evaluate_test, metrics, train_residual, training_rows
from ttrobot.files import write_text
from ttrobot.rng import make_rng

# Table I of the paper (MSE in m^2, MAE in m): name -> (MSE y, MAE y, R2 y, MSE z, MAE z, R2 z).
PAPER_TABLE_I: dict[str, tuple[float, float, float, float, float, float]] = {
    "SVR": (0.0011, 0.0274, -4.2884, 0.0069, 0.0683, 0.7753),
    "Decision Tree": (0.0004, 0.0074, -0.9394, 0.0069, 0.0483, 0.7773),
    "Random Forest (20)": (0.00023, 0.00688, -0.0511, 0.00409, 0.03870, 0.86868),
    "Random Forest (40)": (0.0002, 0.0065, 0.0077, 0.0040, 0.0385, 0.8702),
    "Random Forest (80)": (0.0002, 0.0063, 0.0217, 0.0039, 0.0380, 0.8729),
    "KNN": (0.0002, 0.0061, -0.3281, 0.0051, 0.0475, 0.8352),
    "Residual MLP (ours)": (0.0001, 0.0053, 0.1991, 0.0041, 0.0346, 0.8879),
}
METRIC_KEYS = ("mse_y", "mae_y", "r2_y", "mse_z", "mae_z", "r2_z")


@dataclass(frozen=True)
class Table1Result:
    rows: list[dict[str, Any]]
    """One per model: name, our six metrics, the paper's six (None for the prior row), fit seconds."""
    hidden_width: int
    test_throws: int
    test_net_hits: int
    mlp_test: dict[str, Any]
    """The MLP's full test metrics (y, z and t; all throws and clean ones)."""
    train_rows: int
    notes: list[str]


def _baselines(rng: np.random.Generator) -> list[tuple[str, Any]]:
    from sklearn.ensemble import RandomForestRegressor
    from sklearn.multioutput import MultiOutputRegressor
    from sklearn.neighbors import KNeighborsRegressor
    from sklearn.svm import SVR
    from sklearn.tree import DecisionTreeRegressor

    def seed() -> int:
        return int(rng.integers(2**31 - 1))

    return [
        ("SVR", MultiOutputRegressor(SVR())),
        ("Decision Tree", DecisionTreeRegressor(random_state=seed())),
        ("Random Forest (20)", RandomForestRegressor(n_estimators=20, random_state=seed(), n_jobs=1)),
        ("Random Forest (40)", RandomForestRegressor(n_estimators=40, random_state=seed(), n_jobs=1)),
        ("Random Forest (80)", RandomForestRegressor(n_estimators=80, random_state=seed(), n_jobs=1)),
        ("KNN", KNeighborsRegressor()),
    ]


def _row(name: str, y_true: np.ndarray, y_pred: np.ndarray, seconds: float, cfg: Config, clean: np.ndarray) -> dict[str, Any]:
    m = metrics(y_true, y_pred)
    row: dict[str, Any] = {"model": name}
    floor = cfg.estimation.r2_min_std_m
    for ax, tgt in (("y", "delta_y_m"), ("z", "delta_z_m")):
        row[f"mse_{ax}"] = m[f"mse_{tgt}"]
        row[f"mae_{ax}"] = m[f"mae_{tgt}"]
        col = y_true[:, 0 if ax == "y" else 1]
        row[f"r2_{ax}"] = m[f"r2_{tgt}"] if float(np.std(col)) >= floor else None
    row["fit_s"] = round(seconds, 2)
    mc = metrics(y_true[clean], y_pred[clean])
    row["clean_mae_z"] = mc["mae_delta_z_m"]
    row["clean_max_abs_z"] = mc["max_abs_delta_z_m"]
    row["clean_r2_z"] = mc["r2_delta_z_m"]
    paper = PAPER_TABLE_I.get(name)
    for k, v in zip(METRIC_KEYS, paper or (None,) * 6):
        row[f"paper_{k}"] = v
    return row


def _matching_model(model_dir: Path, cfg: Config, data: ResidualData, split: Split) -> tuple[ResidualMLP, float]:
    mlp, card = load_mlp(model_dir, cfg.world_hash())
    want = split.to_json(data)["test_rows_sha256"]
    got = card.get("split", {}).get("test_rows_sha256")
    if got != want or card.get("dataset", {}).get("rows") != data.rows:
        raise ModelError(
            f"the model in {model_dir} was tested on other throws (dataset {card.get('dataset', {}).get('path')}, "
            f"split {got}) than this Table I ({data.path}, split {want}); train it on this dataset with the same "
            "--seed, or leave out --model to train here"
        )
    return mlp, float(card.get("training", {}).get("seconds", math.nan))


def run(cfg: Config, data: ResidualData | str | Path, rng: np.random.Generator, *, model_dir: Path | None = None,
        log: Any = None) -> Table1Result:
    """Fit every model on the same split of ``data`` and score it on the test throws.

    ``rng`` draws the split first (as ``ttrobot train residual`` does from the same seed), then
    the MLP's torch seed, then the baselines' seeds. With ``model_dir`` the MLP is loaded from
    there instead of trained (it must have been trained on the same throws and split).
    """
    if not isinstance(data, ResidualData):
        data = load_residual_data(data, cfg)
    split = split_data(len(data.row_index), cfg, rng)
    say = log or (lambda _msg: None)
    t0 = time.perf_counter()
    if model_dir is not None:
        rng.integers(2**31 - 1)  # the draw training makes, so that the baselines' seeds are the same either way
        mlp, train_s = _matching_model(model_dir, cfg, data, split)
        say(f"residual MLP: loaded from {model_dir} (hidden width {mlp.hidden_width})")
    else:
        say("residual MLP: choosing the hidden width on the validation split")
        mlp = train_residual(cfg, data, split, rng, log=say).model
    mlp_seconds = time.perf_counter() - t0 if model_dir is None else train_s
    tr = training_rows(data, split.train, cfg)
    te = split.test
    Y_te = data.Y[te][:, :2]
    norm = Normaliser.fit(data.X[tr], data.Y[tr][:, :2], cfg.estimation.output_margin, cfg.estimation.target_scale_floor[:2])
    Xn_tr, Yn_tr, Xn_te = norm.x_to_n(data.X[tr]), norm.y_to_n(data.Y[tr][:, :2]), norm.x_to_n(data.X[te])
    clean = data.clean[te]
    rows = [_row("Physics prior alone (delta = 0)", Y_te, np.zeros_like(Y_te), 0.0, cfg, clean)]
    for name, est in _baselines(rng):
        t = time.perf_counter()
        est.fit(Xn_tr, Yn_tr)
        pred = norm.y_from_n(np.asarray(est.predict(Xn_te)).reshape(-1, 2))
        secs = time.perf_counter() - t
        say(f"{name}: fitted and tested in {secs:.1f} s")
        rows.append(_row(name, Y_te, pred, secs, cfg, clean))
    mlp_pred = mlp.predict(data.X[te])[:, :2]
    rows.append(_row("Residual MLP (ours)", Y_te, mlp_pred, mlp_seconds, cfg, clean))
    rows[-1]["model"] = f"Residual MLP (ours, width {mlp.hidden_width})"
    test = evaluate_test(mlp, data, split)
    net_hits = int((~data.clean[te]).sum())
    notes = _notes(cfg, data, rows, test, net_hits, len(tr), norm)
    return Table1Result(rows, mlp.hidden_width, int(len(te)), net_hits, test, int(len(tr)), notes)


def _notes(cfg: Config, data: ResidualData, rows: list[dict[str, Any]], test: dict[str, Any], net_hits: int,
           train_rows: int, norm: Normaliser) -> list[str]:
    """What the table shows, in words, from the numbers (no claim here is fixed text about our data)."""
    notes = []
    ours = rows[-1]
    tie = cfg.estimation.r2_min_std_m
    for ax in ("y", "z"):
        better = [r["model"] for r in rows[1:-1] if r[f"mae_{ax}"] < ours[f"mae_{ax}"]]
        spread = max(r[f"mae_{ax}"] for r in rows) - min(r[f"mae_{ax}"] for r in rows)
        if spread < tie:
            notes.append(f"On {ax} every model, the prior alone included, has the same MAE to within {spread:.1e} m "
                         f"(< {tie:g} m): a tie.")
        elif better:
            notes.append(f"On our data {', '.join(better)} beat{'s' if len(better) == 1 else ''} the residual MLP on MAE ({ax}).")
        else:
            notes.append(f"The residual MLP has the lowest MAE ({ax}) of the models.")
    y_std = float(np.std(data.Y[:, 0][data.clean])) if data.clean.any() else math.nan
    if y_std < tie:
        notes.append(
            f"delta_y is zero up to rounding (std {y_std:.1e} m over the throws that touch no net): with no spin, the "
            "table's friction and the linear drag both act along the ball's horizontal velocity, so the flight's "
            "track over the table is the prior's straight line, and only a net hit moves y. R2 (y) is n/a where "
            f"the test targets' spread is below {tie:g} m (R2 is then a ratio of rounding errors)."
        )
    trained = "trained on too" if cfg.estimation.train_on_net_hits else "scored but not trained on"
    notes.append(
        f"{net_hits} of the {ours_count(test)} test throws touched the net before the plane; such throws are {trained} "
        f"(training rows: {train_rows}). The table's second part leaves them out."
    )
    a, c = test["all"], test["clean"]
    notes.append(
        f"Arrival time (our addition): the MLP's t_s - t_k has MAE {a['mae_delta_t_s'] * 1e3:.3f} ms, "
        f"max {a['max_abs_delta_t_s'] * 1e3:.2f} ms, R2 {a['r2_delta_t_s']:.4f} on all test throws; "
        f"MAE {c['mae_delta_t_s'] * 1e3:.3f} ms, max {c['max_abs_delta_t_s'] * 1e3:.2f} ms without net hits."
    )
    notes.append(
        "What limits z (measured on the default world): the MLP's remaining error is a sawtooth in the phase of "
        "the bounce within the physics step (the rebound starts at a step, not at the instant of touch), which "
        "no smooth function of (p0, v0) follows."
    )
    eps_mm = 0.1 * float(norm.y_scale[1]) * 1e3
    notes.append(f"Baselines: scikit-learn defaults on the normalised inputs and targets (SVR: RBF kernel, C = 1, "
                 f"epsilon = 0.1 in normalised units, i.e. {eps_mm:.0f} mm in z). fit s: fit time; for the MLP, "
                 f"training every candidate width ({', '.join(str(w) for w in cfg.estimation.hidden_widths)}).")
    return notes


def ours_count(test: dict[str, Any]) -> int:
    return int(test["all"]["throws"])


def _fmt(v: Any, r2: bool = False) -> str:
    if v is None:
        return "n/a"
    if r2:
        return f"{v:.4f}" if math.isfinite(v) else str(v)
    return f"{v:.3g}"


def to_csv(res: Table1Result) -> str:
    buf = io.StringIO()
    keys = ["model", *METRIC_KEYS, "fit_s", "clean_mae_z", "clean_max_abs_z", "clean_r2_z", *(f"paper_{k}" for k in METRIC_KEYS)]
    w = csv.DictWriter(buf, fieldnames=keys, lineterminator="\n")
    w.writeheader()
    for r in res.rows:
        w.writerow({k: ("" if r.get(k) is None else r[k]) for k in keys})
    return buf.getvalue()


def to_markdown(res: Table1Result) -> str:
    lines = [
        "# Table I: striking-point residual predictor against baselines",
        "",
        f"{res.test_throws} held-out test throws; delta = p_s - p_k on the plane x = a; MSE in m^2, MAE in m. "
        "Each cell: ours / paper.",
        "",
        "| Model | MSE (y) | MAE (y) | R2 (y) | MSE (z) | MAE (z) | R2 (z) | fit s |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in res.rows:
        cells = []
        for k in METRIC_KEYS:
            is_r2 = k.startswith("r2")
            ours = _fmt(r[k], is_r2)
            paper = r.get(f"paper_{k}")
            cells.append(f"{ours} / {_fmt(paper, is_r2) if paper is not None else '-'}")
        lines.append(f"| {r['model']} | " + " | ".join(cells) + f" | {r['fit_s']:.1f} |")
    n_clean = res.test_throws - res.test_net_hits
    lines += [
        "",
        f"The {n_clean} test throws that touched no net (the flights the prior describes), delta z in m:",
        "",
        "| Model | MAE (z) | max abs error (z) | R2 (z) |",
        "|---|---|---|---|",
    ]
    for r in res.rows:
        lines.append(f"| {r['model']} | {_fmt(r['clean_mae_z'])} | {_fmt(r['clean_max_abs_z'])} | {_fmt(r['clean_r2_z'], True)} |")
    lines += ["", "Notes:", ""] + [f"- {n}" for n in res.notes]
    return "\n".join(lines) + "\n"


def cli(args: argparse.Namespace, cfg: Config) -> int:
    out = Path(args.out)
    model_dir = getattr(args, "model", None)
    res = run(cfg, args.data, make_rng(args.seed), model_dir=model_dir, log=print)
    out.mkdir(parents=True, exist_ok=True)
    write_text(out / "table1.csv", to_csv(res))
    md = to_markdown(res)
    write_text(out / "table1.md", md)
    write_text(out / "table1.json", json.dumps({
        "rows": res.rows, "hidden_width": res.hidden_width, "test_throws": res.test_throws,
        "test_net_hits": res.test_net_hits, "train_rows": res.train_rows, "mlp_test": res.mlp_test,
        "notes": res.notes, "seed": args.seed, "data": str(args.data), "world_hash": cfg.world_hash(),
    }, indent=2) + "\n")
    print(md)
    print(f"wrote {out}/table1.csv, table1.md, table1.json")
    return 0
