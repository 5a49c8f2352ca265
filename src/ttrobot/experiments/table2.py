"""Table II of the paper: the striking velocity planner (random forests) against a decision tree, KNN and SVR; and the aim planner.

Every model learns (v0, p_s, p_L) -> omega4..6 on the same training split of the strike data set's
base-pose strikes (the paper's fixed θ_d: what these models can learn from) and is scored on the
same held-out split (``[strike] test_fraction``): R^2, MAE (rad/s) and MSE (rad^2/s^2) for the roll
(J4), pitch (J5) and yaw (J6) velocities. The paper's numbers are printed beside ours. A J4-J6
velocity that the data set holds constant (``[strike] omega_sampling``) has no variance to explain:
its metrics are reported as NaN ("n/a").

The aim planner (:mod:`ttrobot.strike.aim`) chooses orientation and omega from a *forward* landing
model, so R^2 on omega does not apply to it; beside the table goes its landing model's held-out
prediction error (from its card, ``--aim-model``). Which lands better in play is Fig. 6
(``ttrobot experiment landing --strike-planner aim|forest``).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ttrobot.config import Config
from ttrobot.files import atomic_open, write_text
from ttrobot.strike.baselines import per_output_metrics, split_indices, table2_models
from ttrobot.strike.features import OUTPUT_LABELS

# The paper's Table II (R^2, MAE, MSE for roll, pitch, yaw), for comparison only.
PAPER_TABLE2: dict[str, tuple[float, ...]] = {
    "Decision Tree": (0.6809, 2.4894, 20.3232, 0.7019, 4.2688, 38.5453, 0.1687, 2.1318, 8.0570),
    "KNN": (0.7955, 2.3220, 13.0225, 0.6523, 4.3267, 44.9649, 0.6624, 1.3665, 3.2724),
    "SVR": (0.7998, 2.7016, 12.7478, 0.6652, 4.1480, 43.2922, 0.5958, 1.5183, 3.9179),
    "Random Forest (20 estimators)": (0.8700, 1.7800, 8.2792, 0.7135, 4.2880, 37.0549, 0.6473, 1.4500, 3.4180),
    "Random Forest (40 estimators)": (0.8864, 1.4956, 7.2346, 0.6988, 4.2282, 38.9459, 0.6760, 1.3445, 3.1404),
    "Random Forest (80 estimators)": (0.8805, 1.5479, 7.6102, 0.6736, 4.3819, 42.2076, 0.6857, 1.3619, 3.0461),
    "Random Forest (160 estimators)": (0.8868, 1.5371, 7.2075, 0.6891, 4.3337, 40.2061, 0.6867, 1.3539, 3.0360),
}


@dataclass
class Table2Result:
    rows: list[dict[str, Any]]
    """One per model: name, r2/mae/mse (3 each), fit_s."""
    n_train: int
    n_test: int
    data: str
    meta: dict[str, str]
    aim_card: dict[str, Any] | None = None
    """The aim planner's card, when one was given."""


def run(cfg: Config, data: Path, seed: int = 0, aim_model: Path | None = None) -> Table2Result:
    """Fit and score every model of Table II on the strike data set ``data`` (and read the aim planner's card)."""
    from ttrobot.strike.train import load_training_data

    X, Y, meta = load_training_data(cfg, data)
    tr, te = split_indices(len(X), cfg.strike.test_fraction, seed)
    constant = np.ptp(Y[tr], axis=0) == 0.0
    rows = []
    for name, make in table2_models(cfg, seed):
        t0 = time.perf_counter()
        model = make().fit(X[tr], Y[tr])
        fit_s = time.perf_counter() - t0
        m = per_output_metrics(Y[te], np.asarray(model.predict(X[te])).reshape(len(te), -1))
        for k in ("r2", "mae", "mse"):
            m[k] = [math.nan if c else v for v, c in zip(m[k], constant)]
        rows.append({"model": name, **m, "fit_s": fit_s})
    aim_card = None
    if aim_model is not None:
        from ttrobot.strike.aim import read_card  # noqa: PLC0415

        aim_card = read_card(aim_model)
    return Table2Result(rows, len(tr), len(te), str(data), meta, aim_card)


def _fmt(v: float, digits: int = 4) -> str:
    return "n/a" if not math.isfinite(v) else f"{v:.{digits}f}"


def markdown(res: Table2Result) -> str:
    head = ("| Model | roll R² | roll MAE | roll MSE | pitch R² | pitch MAE | pitch MSE | yaw R² | yaw MAE | yaw MSE |\n"
            "|---|---|---|---|---|---|---|---|---|---|\n")
    ours, paper = [], []
    for r in res.rows:
        vals = [v for i in range(3) for v in (r["r2"][i], r["mae"][i], r["mse"][i])]
        ours.append(f"| {r['model']} | " + " | ".join(_fmt(v) for v in vals) + " |")
        p = PAPER_TABLE2.get(r["model"])
        if p is not None:
            paper.append(f"| {r['model']} | " + " | ".join(_fmt(v) for v in p) + " |")
    src = res.meta.get("ttrobot.strike_point_source", "?")
    sampling = res.meta.get("ttrobot.omega_sampling", "?")
    return (
        "# Table II: striking velocity planner against baselines\n\n"
        f"Ours: {res.n_train} training / {res.n_test} held-out strikes from `{res.data}` "
        f"(p_s from {src}; random velocities {sampling}). Velocities in rad/s; MAE in rad/s, MSE in rad²/s².\n\n"
        + head + "\n".join(ours) + "\n\nThe paper's Table II:\n\n" + head + "\n".join(paper) + "\n" + _aim_text(res)
    )


def _aim_text(res: Table2Result) -> str:
    c = res.aim_card
    if not c:
        return ""
    te, tr = c["metrics"]["test"], c["metrics"]["train"]
    return ("\n**The aim planner** (issue 13: the paddle's orientation offset and omega, from a forward landing model "
            "searched per target): "
            f"{c['model']}, trained on {c['split']['train']} strikes of every orientation. Landing prediction error on "
            f"{c['split']['test']} held-out strikes: median {100 * te['median_m']:.1f} cm, p90 {100 * te['p90_m']:.1f} cm "
            f"(training: median {100 * tr['median_m']:.1f} cm). R² on omega does not apply (many actions land alike; it "
            "chooses one); how both planners land in play is Fig. 6.\n")


def write(res: Table2Result, out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    with atomic_open(out / "table2.csv", newline="") as f:
        w = csv.writer(f)
        w.writerow(["source", "model"] + [f"{lab}_{m}" for lab in OUTPUT_LABELS for m in ("r2", "mae_rad_s", "mse_rad2_s2")] + ["fit_s"])
        for r in res.rows:
            w.writerow(["ours", r["model"]] + [r[m][i] for i in range(3) for m in ("r2", "mae", "mse")] + [r["fit_s"]])
        for name, vals in PAPER_TABLE2.items():
            w.writerow(["paper", name, *vals, ""])
    write_text(out / "table2.md", markdown(res))
    write_text(out / "table2.json", json.dumps({"rows": res.rows, "n_train": res.n_train, "n_test": res.n_test,
                                                 "data": res.data}, indent=2) + "\n")


def cli(args: argparse.Namespace, cfg: Config) -> int:
    aim = getattr(args, "aim_model", None)
    res = run(cfg, Path(args.data), args.seed, None if aim is None else Path(aim))
    write(res, Path(args.out))
    print(markdown(res))
    print(f"wrote {args.out}/table2.csv, table2.md, table2.json")
    return 0
