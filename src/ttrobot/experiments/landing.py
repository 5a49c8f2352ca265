"""Fig. 6 of the paper and the landing accuracy behind it: strikes aimed by the planner at targets on the opponent's half.

Each throw draws a target p_L over the opponent's half, ``[strike] target_margin_m`` inside its
edges and the net; the robot estimates p_s from its first two camera samples, waits at the
contact-ready pose, asks the striking velocity planner for omega4..6 and strikes
(:func:`ttrobot.data.strike.strike_episode`, the loop the data were collected with). Outputs:

* ``fig6_landing.png`` -- targets (red x) and landings (green dots), like the paper's Fig. 6;
* ``landing_error_hist.png`` and ``landing.csv`` (one row per throw), ``landing_summary.json`` / ``.md``.

The landing error is the distance from the target to where the ball came down (its first table
contact after the paddle, or where it fell through z = r off the table); balls that touched the
net or were not met have none and count as failures of the "on the opponent's half" share.
Three velocities map to a two-dimensional landing point, so many omega land in the same place:
this error, not R^2 on omega (Table II), says whether the planner works.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ttrobot.config import Config
from ttrobot.files import atomic_open, atomic_path, write_text
from ttrobot.rng import IndexedSeeds, throw_seeds


@dataclass(frozen=True)
class LandingJob:
    cfg: Config
    strike_dir: Path
    source_choice: str
    estimator_dir: Path


def landing_batch(job: LandingJob, batch: Sequence[tuple[int, int]]) -> list[dict[str, Any]]:
    """Aimed strikes ``(index, seed)`` of one batch in a fresh world (runs in a worker process)."""
    from ttrobot.data.strike import outcome_row, resolve_source, strike_episode, strike_streams
    from ttrobot.planning.contact_ready import ContactReadyPlanner
    from ttrobot.sim.world import World
    from ttrobot.strike.planner import StrikeVelocityPlanner
    from ttrobot.strike.targets import target_region

    cfg = job.cfg
    planner = StrikeVelocityPlanner.load(job.strike_dir, cfg)
    source = resolve_source(job.source_choice, job.estimator_dir, cfg)
    crp = ContactReadyPlanner(cfg)
    region = target_region(cfg)
    rows = []
    with World(cfg, with_arm=True) as world:
        for i, s in batch:
            target = region.sample(strike_streams(s)[2], 1)[0]
            wall: list[float] = []

            def rule(v0: np.ndarray, p_s: np.ndarray, target: np.ndarray = target, wall: list[float] = wall) -> Any:
                t0 = time.perf_counter()
                w = planner.try_plan(v0, p_s, target)
                wall.append(time.perf_counter() - t0)
                return w if isinstance(w, np.ndarray) else None

            o = strike_episode(cfg, world, s, rule, source, contact_ready=crp)
            row = outcome_row(i, s, o)
            row["target_x_m"], row["target_y_m"] = float(target[0]), float(target[1])
            landed = o.landing_kind in ("table", "off_table") and not o.net
            row["landing_error_m"] = (float(math.hypot(o.p_landing_m[0] - target[0], o.p_landing_m[1] - target[1]))
                                      if landed else math.nan)
            row["plan_wall_s"] = wall[0] if wall else math.nan
            rows.append(row)
    return rows


@dataclass
class LandingResult:
    rows: list[dict[str, Any]]
    summary: dict[str, Any]


def _pct(a: np.ndarray, q: float) -> float:
    a = a[np.isfinite(a)]
    return float(np.percentile(a, q)) if len(a) else math.nan


def summarise(cfg: Config, rows: list[dict[str, Any]], envelope: dict[str, list[float]] | None) -> dict[str, Any]:
    """Median / p90 landing error, the share on the opponent's half, tracking error at contact, limits."""
    R = {k: np.array([r[k] for r in rows]) for k in rows[0]}
    n = len(rows)
    err = R["landing_error_m"].astype(float)
    opp = R["on_opponent_half"].astype(bool) & ~R["net"].astype(bool)
    contact = R["contact"].astype(bool)
    track = np.column_stack([R[f"qd{j}_contact_rad_s"] - R[f"omega{j}_rad_s"] for j in (4, 5, 6)]).astype(float)
    s: dict[str, Any] = {
        "throws": n,
        "contact_share": float(contact.mean()),
        "on_opponent_half_share": float(opp.mean()),
        "on_opponent_half_share_of_struck": float(opp[contact].mean()) if contact.any() else math.nan,
        "net_share": float(R["net"].astype(bool).mean()),
        "off_table_share": float((R["landing_kind"] == "off_table").mean()),
        "own_half_share": float(((R["landing_kind"] == "table") & ~opp & ~R["net"].astype(bool)).mean()),
        "landing_error_median_m": _pct(err, 50),
        "landing_error_p90_m": _pct(err, 90),
        "landing_error_mean_m": float(np.nanmean(err)) if np.isfinite(err).any() else math.nan,
        "within_10cm_share": float(np.mean(err[np.isfinite(err)] <= 0.10)) if np.isfinite(err).any() else math.nan,
        "within_20cm_share": float(np.mean(err[np.isfinite(err)] <= 0.20)) if np.isfinite(err).any() else math.nan,
        "landing_error_opponent_half_median_m": _pct(err[opp], 50),
        "landing_error_opponent_half_p90_m": _pct(err[opp], 90),
        "tracking_error_at_contact_median_abs_rad_s": [_pct(np.abs(track[contact, i]), 50) for i in range(3)],
        "tracking_error_at_contact_p95_abs_rad_s": [_pct(np.abs(track[contact, i]), 95) for i in range(3)],
        "limit_violations": int(R["violations"].sum()),
        "guard_tripped": int(R["guard_tripped"].astype(bool).sum()),
        "omega_limited": int(R["omega_limited"].astype(bool).sum()),
        "status_counts": {k: int(v) for k, v in zip(*np.unique(R["status"], return_counts=True))},
        "contact_minus_ts_ms_p5_p50_p95": [1000 * _pct(R["contact_minus_ts_s"].astype(float), q) for q in (5, 50, 95)],
        "plan_wall_us_median": 1e6 * _pct(R["plan_wall_s"].astype(float), 50),
    }
    if envelope is not None:
        tx, ty = R["target_x_m"].astype(float), R["target_y_m"].astype(float)
        inside = ((tx >= envelope["x"][0]) & (tx <= envelope["x"][1]) & (ty >= envelope["y"][0]) & (ty <= envelope["y"][1]))
        s["reachable_envelope_m"] = envelope
        s["targets_inside_envelope_share"] = float(inside.mean())
        s["inside_landing_error_median_m"] = _pct(err[inside], 50)
        s["inside_landing_error_p90_m"] = _pct(err[inside], 90)
        s["inside_on_opponent_half_share"] = float(opp[inside].mean()) if inside.any() else math.nan
    del cfg
    return s


def run(cfg: Config, throws: int, seed: int, strike_dir: Path, *, workers: int = 1, source: str = "auto",
        estimator_dir: Path = Path("models/residual"), show_progress: bool = True,
        backend: str = "local", ray_address: str | None = None) -> LandingResult:
    """``throws`` aimed strikes for run ``seed`` with the planner in ``strike_dir``."""
    from ttrobot.data.parallel import run_tasks
    from ttrobot.data.strike import resolve_source
    from ttrobot.strike.planner import StrikeVelocityPlanner

    planner = StrikeVelocityPlanner.load(strike_dir, cfg)  # refuse a bad model before starting workers
    resolved = resolve_source(source, estimator_dir, cfg)
    job = LandingJob(cfg, strike_dir, resolved.name, estimator_dir)
    items = IndexedSeeds(throw_seeds(seed, throws))  # lazy: no list of every seed up front
    t0 = time.perf_counter()
    rows = run_tasks(landing_batch, job, items, workers=workers, description="aimed strikes",
                     chunk=cfg.strike.collect_batch_throws, show_progress=show_progress, backend=backend,
                     ray_address=ray_address)
    wall = time.perf_counter() - t0
    summary = summarise(cfg, rows, planner.card.get("landing_envelope_m"))
    summary.update({"seed": seed, "strike_point_source": resolved.name, "workers": workers, "wall_s": wall,
                    "strikes_per_s": throws / wall, "planner": str(strike_dir),
                    "target_region_m": vars_region(cfg)})
    return LandingResult(rows, summary)


def vars_region(cfg: Config) -> dict[str, float]:
    from ttrobot.strike.targets import target_region

    r = target_region(cfg)
    return {"x_min": r.x_min_m, "x_max": r.x_max_m, "y_min": r.y_min_m, "y_max": r.y_max_m}


def plot_fig6(cfg: Config, rows: list[dict[str, Any]], path: Path) -> None:
    """Targets and landings over the table, like the paper's Fig. 6."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = cfg.table
    fig, ax = plt.subplots(figsize=(9, 5.2))
    ax.add_patch(plt.Rectangle((0, 0), t.length_m, t.width_m, fc="#1f4e79", ec="white", lw=2, alpha=0.25))
    ax.plot([t.length_m / 2] * 2, [0, t.width_m], color="k", lw=2, label="net")
    tx = np.array([r["target_x_m"] for r in rows])
    ty = np.array([r["target_y_m"] for r in rows])
    lx = np.array([r["pL_x_m"] for r in rows], float)
    ly = np.array([r["pL_y_m"] for r in rows], float)
    ok = np.isfinite(lx) & ~np.array([r["net"] for r in rows], bool)
    for a, b, c, d in zip(tx[ok], ty[ok], lx[ok], ly[ok]):
        ax.plot([a, c], [b, d], color="0.6", lw=0.4, alpha=0.5, zorder=1)
    ax.scatter(tx, ty, marker="x", color="red", s=14, lw=0.8, label="target p_L", zorder=2)
    ax.scatter(lx[ok], ly[ok], marker="o", color="green", s=8, alpha=0.7, label="landing", zorder=3)
    ax.set_xlim(-0.1, t.length_m + 0.3)
    ax.set_ylim(-0.2, t.width_m + 0.2)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m), toward the opponent")
    ax.set_ylabel("y (m)")
    ax.set_title(f"Fig. 6: {len(rows)} strikes aimed by the striking velocity planner")
    ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=130)
    plt.close(fig)


def plot_hist(rows: list[dict[str, Any]], summary: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    err = np.array([r["landing_error_m"] for r in rows], float)
    err = err[np.isfinite(err)]
    fig, ax = plt.subplots(figsize=(6.5, 4))
    ax.hist(100 * err, bins=40, color="#2e7d32", alpha=0.8)
    for q, name in ((summary["landing_error_median_m"], "median"), (summary["landing_error_p90_m"], "p90")):
        if math.isfinite(q):
            ax.axvline(100 * q, color="k", ls="--" if name == "median" else ":", label=f"{name} {100 * q:.1f} cm")
    ax.set_xlabel("landing error (cm)")
    ax.set_ylabel("strikes")
    ax.set_title("Distance from target to landing")
    ax.legend()
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=130)
    plt.close(fig)


def summary_markdown(s: dict[str, Any]) -> str:
    def cm(v: float) -> str:
        return "n/a" if not math.isfinite(v) else f"{100 * v:.1f} cm"

    lines = [
        "# Landing accuracy (Fig. 6)",
        "",
        f"{s['throws']} throws, targets uniform over x in [{s['target_region_m']['x_min']:.2f}, {s['target_region_m']['x_max']:.2f}], "
        f"y in [{s['target_region_m']['y_min']:.2f}, {s['target_region_m']['y_max']:.2f}] m; p_s from {s['strike_point_source']}.",
        "",
        "| measure | value |",
        "|---|---|",
        f"| ball met by the paddle | {s['contact_share']:.1%} |",
        f"| landed on the opponent's half, over the net | {s['on_opponent_half_share']:.1%} "
        f"(of struck balls: {s['on_opponent_half_share_of_struck']:.1%}) |",
        f"| touched the net / off the table / own half | {s['net_share']:.1%} / {s['off_table_share']:.1%} / {s['own_half_share']:.1%} |",
        f"| landing error median / p90 / mean | {cm(s['landing_error_median_m'])} / {cm(s['landing_error_p90_m'])} / "
        f"{cm(s['landing_error_mean_m'])} |",
        f"| within 10 cm / 20 cm | {s['within_10cm_share']:.1%} / {s['within_20cm_share']:.1%} |",
        f"| error of balls on the opponent's half, median / p90 | {cm(s['landing_error_opponent_half_median_m'])} / "
        f"{cm(s['landing_error_opponent_half_p90_m'])} |",
    ]
    if "reachable_envelope_m" in s:
        e = s["reachable_envelope_m"]
        lines.append(
            f"| targets inside the training landings' envelope (x {e['x'][0]:.2f}-{e['x'][1]:.2f}, y {e['y'][0]:.2f}-{e['y'][1]:.2f}): "
            f"{s['targets_inside_envelope_share']:.1%} of targets | median {cm(s['inside_landing_error_median_m'])}, "
            f"p90 {cm(s['inside_landing_error_p90_m'])}, on the opponent's half {s['inside_on_opponent_half_share']:.1%} |"
        )
    tm, tp = s["tracking_error_at_contact_median_abs_rad_s"], s["tracking_error_at_contact_p95_abs_rad_s"]
    lines += [
        f"| PID velocity error at contact, J4/J5/J6, median (p95) | {tm[0]:.3f} ({tp[0]:.3f}) / {tm[1]:.3f} ({tp[1]:.3f}) / "
        f"{tm[2]:.3f} ({tp[2]:.3f}) rad/s |",
        f"| joint limit violations / range-guard brakes / velocities cut by the range check | {s['limit_violations']} / "
        f"{s['guard_tripped']} / {s['omega_limited']} |",
        "| contact time - predicted t_s, p5 / p50 / p95 | "
        + " / ".join(f"{v:.1f}" for v in s["contact_minus_ts_ms_p5_p50_p95"]) + " ms |",
        f"| planner call (ONNX), median wall time | {s['plan_wall_us_median']:.0f} us |",
        f"| throughput | {s['strikes_per_s']:.1f} strikes/s with {s['workers']} worker(s) |",
        "",
    ]
    return "\n".join(lines)


def write(cfg: Config, res: LandingResult, out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    keys = list(res.rows[0])
    with atomic_open(out / "landing.csv", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows(res.rows)
    write_text(out / "landing_summary.json", json.dumps(res.summary, indent=2) + "\n")
    write_text(out / "landing_summary.md", summary_markdown(res.summary))
    plot_fig6(cfg, res.rows, out / "fig6_landing.png")
    plot_hist(res.rows, res.summary, out / "landing_error_hist.png")


def cli(args: argparse.Namespace, cfg: Config) -> int:
    models = Path(args.models)
    from ttrobot.data.parallel import pool_options  # noqa: PLC0415

    res = run(cfg, args.throws, args.seed, models / "strike", source=getattr(args, "strike_point", "auto"),
              estimator_dir=models / "residual", **pool_options(args))
    write(cfg, res, Path(args.out))
    print(summary_markdown(res.summary))
    print(f"wrote {args.out}/fig6_landing.png, landing_error_hist.png, landing.csv, landing_summary.json/.md")
    return 0
