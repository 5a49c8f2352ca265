"""`ttrobot experiment noise`: the paper's estimator against the tracking one, over camera noise σ (issue 12).

For each estimator and each σ (per axis), ``ttrobot evaluate``'s episodes under the config's camera
with its noise replaced by σ: interception, return, landing error, and the hitting-point error
(the estimate's p_s against the true crossing) at the decision and at the strike. The models are
used under camera conditions other than their own, which is what a robustness study is; the
output says so. Writes ``noise.csv``, ``noise.png`` and ``noise.md`` (a section of the report).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ttrobot.config import Config, replace
from ttrobot.data.parallel import pool_options
from ttrobot.experiments import evaluate
from ttrobot.experiments.stats import ci_text

SIGMAS_MM: tuple[float, ...] = (0.0, 0.5, 1.0, 2.0, 3.0)
ESTIMATORS: tuple[str, ...] = ("paper", "tracking")
COLUMNS = ("estimator", "sigma_mm", "throws", "interception_rate", "return_rate", "landing_error_median_m",
           "hit_error_decision_median_mm", "hit_error_decision_p95_mm", "hit_error_strike_median_mm",
           "hit_error_strike_p95_mm", "decision_p99_ms", "correction_p99_ms", "collisions", "limit_violations",
           "playable", "intercepted", "returned", "episodes_from")


def run(cfg: Config, *, throws: int, seed: int, models_dir: Path, workers: int, sigmas_mm: tuple[float, ...] = SIGMAS_MM,
        estimators: tuple[str, ...] = ESTIMATORS, backend: str = "local", ray_address: str | None = None,
        episodes_from: Sequence[Path] | None = None, truth_from: Sequence[Path] | None = None) -> list[dict[str, Any]]:
    """One row per estimator and σ: ``throws`` episodes of run ``seed`` each, every row's episodes in one parallel map.

    ``episodes_from``: ``evaluate --episodes-out`` files; a row whose episodes one of them holds (the same config,
    models, estimator and seed: at σ = 0 in a noise-free world, the evaluations') is read from it, not played.
    ``truth_from``: such files too; the played rows' true crossings (the same balls in every row: only the camera
    differs) are read from the first that holds them (:func:`ttrobot.experiments.evaluate.play_many`).
    """
    from ttrobot.experiments.episodes import load  # noqa: PLC0415

    specs = [(name, s) for name in estimators for s in sigmas_mm]
    prepared = [evaluate.prepare(replace(cfg, camera=dataclasses.replace(cfg.camera, noise_std_m=s / 1000.0)), models_dir,
                                 estimator=name) for name, s in specs]
    for n in sorted({n for _, _, notes in prepared for n in notes}):
        print(f"note: {n}")
    found = [load(episodes_from, evaluate.episodes_key(ctx, need, seed), throws) if episodes_from else None
             for ctx, need, _ in prepared]
    to_play = [k for k, f in enumerate(found) if f is None]
    played = evaluate.play_many([prepared[k][0] for k in to_play], seed, throws, workers=workers, show_progress=False,
                                backend=backend, ray_address=ray_address, truth_from=truth_from) if to_play else []
    episodes: dict[int, list[dict[str, Any]]] = dict(zip(to_play, played))
    rows = []
    for k, (name, s) in enumerate(specs):
        f = found[k]
        summ = evaluate.summarise(f[0] if f is not None else episodes[k])
        hp = summ["hitting_point_error_m"]

        def mm(x: float | None) -> float | None:
            return None if x is None else 1e3 * x

        rows.append({
            "estimator": name, "sigma_mm": s, "throws": summ["throws"],
            "interception_rate": summ["interception_rate"], "return_rate": summ["return_rate"],
            "landing_error_median_m": summ["landing_error_m"]["median"],
            "hit_error_decision_median_mm": mm(hp["at_decision"]["median"]),
            "hit_error_decision_p95_mm": mm(hp["at_decision"]["p95"]),
            "hit_error_strike_median_mm": mm(hp["at_strike"]["median"]),
            "hit_error_strike_p95_mm": mm(hp["at_strike"]["p95"]),
            "decision_p99_ms": summ["timing_ms"]["decision_total"]["p99"],
            "correction_p99_ms": summ["timing_ms_extra"]["correction"]["p99"],
            "collisions": summ["collisions"], "limit_violations": summ["limit_violations"],
            "playable": summ["playable"], "intercepted": summ["intercepted"], "returned": summ["returned"],
            "episodes_from": None if f is None else str(f[1]),
        })
        r = rows[-1]
        hit = r["hit_error_strike_median_mm"]
        print(f"{name:8s} sigma {s:.1f} mm: intercepted {100 * r['interception_rate']:.1f}%, returned "
              f"{100 * r['return_rate']:.1f}%, hit error at strike median "
              + ("n/a" if hit is None else f"{hit:.1f} mm") + ("" if f is None else f" (episodes read from {f[1]})"))
    return rows


def _fmt(x: Any, f: str) -> str:
    return "n/a" if x is None else format(x, f)


def _rate(r: dict[str, Any], key: str, count: str) -> str:
    """A row's rate with its exact 95% interval over the row's playable throws (rows of old files have no counts)."""
    n = r.get("playable")
    return f"{100 * r[key]:.1f}%" + (f" {ci_text(int(r[count]), int(n))}" if n else "")


def markdown(rows: list[dict[str, Any]], cfg: Config) -> str:
    cam = cfg.camera
    lines = [
        f"Camera: σ per axis as below, latency {1e3 * cam.latency_s:.0f} ms, drops {100 * cam.drop_probability:.1f}%, "
        f"outliers {100 * cam.outlier_probability:.1f}%; {rows[0]['throws'] if rows else 0} throws per row; the rates "
        "are of the playable throws, each with its exact 95% interval (Clopper-Pearson).",
        "",
        "| estimator | σ (mm) | interception | return | landing error median | hit error at decision median / p95 | "
        "at strike median / p95 | decision p99 | correction p99 | collisions | limit violations |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    read = sorted({r["episodes_from"] for r in rows if r.get("episodes_from")})
    for r in rows:
        lines.append(
            f"| {r['estimator']} | {r['sigma_mm']:.1f} | {_rate(r, 'interception_rate', 'intercepted')} | "
            f"{_rate(r, 'return_rate', 'returned')} | "
            f"{_fmt(None if r['landing_error_median_m'] is None else 100 * r['landing_error_median_m'], '.1f')} cm | "
            f"{_fmt(r['hit_error_decision_median_mm'], '.1f')} / {_fmt(r['hit_error_decision_p95_mm'], '.1f')} mm | "
            f"{_fmt(r['hit_error_strike_median_mm'], '.1f')} / {_fmt(r['hit_error_strike_p95_mm'], '.1f')} mm | "
            f"{_fmt(r['decision_p99_ms'], '.2f')} ms | {_fmt(r['correction_p99_ms'], '.2f')} ms | "
            f"{r['collisions']} | {r['limit_violations']} |")
    if read:
        lines += ["", "Rows of episodes already played by the evaluations (same config, models, estimator and seed; "
                  "read, not played again): " + "; ".join(
                      f"{r['estimator']} σ {r['sigma_mm']:.1f} mm from `{r['episodes_from']}`" for r in rows
                      if r.get("episodes_from")) + "."]
    return "\n".join(lines) + "\n"


def plot(rows: list[dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    for name, style in (("paper", "o--"), ("tracking", "s-")):
        rs = [r for r in rows if r["estimator"] == name]
        if not rs:
            continue
        s = [r["sigma_mm"] for r in rs]
        ax[0].plot(s, [100 * r["interception_rate"] for r in rs], style, label=f"{name}: intercepted")
        ax[0].plot(s, [100 * r["return_rate"] for r in rs], style, alpha=0.5, label=f"{name}: returned")
        ax[1].semilogy(s, [max(r["hit_error_strike_median_mm"] or 0.01, 0.01) for r in rs], style, label=f"{name}: at strike")
        ax[1].semilogy(s, [max(r["hit_error_decision_median_mm"] or 0.01, 0.01) for r in rs], style, alpha=0.5,
                       label=f"{name}: at decision")
    ax[0].set_xlabel("camera noise σ per axis (mm)")
    ax[0].set_ylabel("%")
    ax[0].set_ylim(0, 101)
    ax[0].legend(fontsize=8)
    ax[1].set_xlabel("camera noise σ per axis (mm)")
    ax[1].set_ylabel("hitting-point error, median (mm)")
    ax[1].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def cli(args: argparse.Namespace, cfg: Config) -> int:
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = run(cfg, throws=args.throws, seed=args.seed, models_dir=args.models,
               episodes_from=getattr(args, "episodes_from", None), truth_from=getattr(args, "truth_from", None),
               **pool_options(args))
    with (out / "noise.csv").open("w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=list(COLUMNS))
        w.writeheader()
        w.writerows(rows)
    plot(rows, out / "noise.png")
    (out / "noise.md").write_text(markdown(rows, cfg), encoding="utf-8")
    (out / "noise.json").write_text(json.dumps(rows, indent=2) + "\n", encoding="utf-8")
    print("Camera noise: the paper's estimator against tracking (issue 12)\n")
    print(markdown(rows, cfg))
    print(f"wrote {out}/noise.csv, noise.png, noise.md")
    return 0
