"""Fig. 6 of the paper and the landing accuracy behind it: full episodes of the agent, aimed at targets on the opponent's half.

Each throw draws a target p_L over the opponent's half, ``[strike] target_margin_m`` inside its
edges and the net (the target ``evaluate`` draws for that throw seed), and the real agent plays the
whole episode (:meth:`ttrobot.agent.Player.play`, so :func:`ttrobot.episode.run_episode`): it
estimates p_s, moves from the ready pose to the contact-ready pose by its motors, asks the
striking velocity planner for omega4..6 and strikes, exactly as in ``evaluate``. Outputs:

* ``fig6_landing.png`` -- targets (red x) and landings (green dots), like the paper's Fig. 6;
* ``landing_error_hist.png`` and ``landing.csv`` (one row per throw), ``landing_summary.json`` / ``.md``.

Scoring is the episode's (:meth:`ttrobot.episode.EpisodeRunner.result`, the one definition): the
landing is the first table contact after the paddle; a ball is on the opponent's half when it is
*returned*; the landing error is that landing's distance from the target, for returned balls (a
ball off the table, into the net or back onto the robot's half has none). Three velocities map to
a two-dimensional landing point, so many omega land in the same place: this error, not R^2 on
omega (Table II), says whether the planner works.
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
    models_dir: Path


class _ContactWatch:
    """Per step of an episode: the encoders the controller saw on the step of the paddle contact, and |q|'s peaks."""

    def __init__(self) -> None:
        nan6 = np.full(6, math.nan)
        self.qd_before, self.qd_contact, self.paddle_speed_contact = nan6, nan6, math.nan
        self.max_abs_q: np.ndarray | None = None
        self._met = False

    def __call__(self, runner: Any) -> None:
        st = runner.arm.state()
        aq = np.abs(st.q_rad)
        self.max_abs_q = aq if self.max_abs_q is None else np.maximum(self.max_abs_q, aq)
        if runner.contact is None:
            self.qd_before = np.array(st.qd_rad_s)  # what the controller reads on the next step
        elif not self._met:
            self._met = True
            self.qd_contact = self.qd_before
            self.paddle_speed_contact = float(np.linalg.norm(runner.arm.paddle_velocity()))


def episode_row(index: int, seed: int, e: Any, hitting: Any, watch: _ContactWatch) -> dict[str, Any]:
    """One ``landing.csv`` row from the agent's episode ``e`` (a :class:`ttrobot.episode.EpisodeResult`)."""
    nan = math.nan
    rec = e.agent
    struck = rec.get("omega_rad_s") is not None  # the hitting controller was given this episode's schedule
    sched = hitting.schedule_ if struck else None
    omega = np.asarray(rec["omega_rad_s"], float) if struck else np.full(3, nan)
    p_s = rec.get("p_s_est_m") or [nan] * 3
    t_s = rec.get("t_s_est_s")
    t_s = nan if t_s is None else float(t_s)
    row: dict[str, Any] = {"throw": index, "throw_seed": seed, "status": "ok" if not rec.get("failure") else str(rec["failure"]),
                           "outcome": e.outcome}
    target = e.target_pL_m
    row["target_x_m"], row["target_y_m"] = float(target[0]), float(target[1])
    for a, x in zip("xyz", p_s):
        row[f"ps_{a}_m"] = float(x)
    row["ts_s"] = t_s
    for i, j in enumerate((4, 5, 6)):
        row[f"omega{j}_rad_s"] = float(omega[i])
        row[f"qd{j}_contact_rad_s"] = float(watch.qd_contact[3 + i])
    row["omega_limited"] = bool(sched is not None and sched.limited.any())
    row["contact"] = bool(e.intercepted)
    row["t_contact_s"] = nan if e.t_contact_s is None else float(e.t_contact_s)
    row["contact_minus_ts_s"] = row["t_contact_s"] - t_s
    row["paddle_speed_contact_m_s"] = watch.paddle_speed_contact
    row["landing_kind"] = "table" if e.landing_m is not None else ("off_table" if e.outcome == "off_table" else "none")
    row["pL_x_m"], row["pL_y_m"] = (float(e.landing_m[0]), float(e.landing_m[1])) if e.landing_m is not None else (nan, nan)
    row["net"] = e.outcome == "net"
    row["on_opponent_half"] = bool(e.returned)
    row["landing_error_m"] = nan if e.landing_error_m is None else float(e.landing_error_m)
    row["end_reason"] = e.end_reason
    row["violations"] = int(e.limit_violations)
    row["collisions"] = len(e.collisions)
    row["guard_tripped"] = bool(sched is not None and hitting.guard_tripped.any())
    mq = watch.max_abs_q if watch.max_abs_q is not None else np.full(6, nan)
    row["max_abs_q5_rad"], row["max_abs_q6_rad"] = float(mq[4]), float(mq[5])
    sv = rec.get("timings_ms", {}).get("strike_velocity")
    row["plan_wall_s"] = nan if sv is None else 1e-3 * float(sv)
    return row


def landing_batch(job: LandingJob, batch: Sequence[tuple[int, int]]) -> list[dict[str, Any]]:
    """Full agent episodes ``(index, seed)`` of one batch in one player's world (runs in a worker process)."""
    from ttrobot.agent import Player

    player = Player(job.cfg, job.models_dir)
    rows = []
    try:
        for i, s in batch:
            watch = _ContactWatch()
            e = player.play(s, on_runner_step=watch)
            rows.append(episode_row(i, s, e, player.agent.hitting, watch))
    finally:
        player.close()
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


def run(cfg: Config, throws: int, seed: int, models_dir: Path, *, workers: int = 1, show_progress: bool = True,
        backend: str = "local", ray_address: str | None = None,
        episodes_from: Sequence[Path] | None = None) -> LandingResult:
    """``throws`` full agent episodes for run ``seed`` with the models in ``models_dir`` (residual and strike).

    ``episodes_from``: ``evaluate --episodes-out`` files; the first whose episodes are these (same config, models,
    estimator, seed; :mod:`ttrobot.experiments.episodes`) gives the rows, and nothing is played.
    """
    from ttrobot.agent import AIM_DIR, STRIKE_DIR, check_models
    from ttrobot.data.parallel import run_tasks
    from ttrobot.strike.aim import AimPlanner
    from ttrobot.strike.planner import StrikeVelocityPlanner

    # refuse a missing or bad model before starting workers (the residual only if the agent's estimator uses it)
    check_models(cfg, Path(models_dir), use_residual=cfg.agent.estimator == "paper" or cfg.agent.tracking_residual)
    planner: Any
    if cfg.strike.planner == "aim":
        planner, where = AimPlanner.load(Path(models_dir) / AIM_DIR, cfg), Path(models_dir) / AIM_DIR
    else:
        planner, where = StrikeVelocityPlanner.load(Path(models_dir) / STRIKE_DIR, cfg), Path(models_dir) / STRIKE_DIR
    job = LandingJob(cfg, Path(models_dir))
    t0 = time.perf_counter()
    found = None
    if episodes_from:
        from ttrobot.experiments.episodes import load, play_key  # noqa: PLC0415

        name = cfg.agent.estimator
        key = play_key(cfg, Path(models_dir), estimator=name, use_residual=name == "paper" or cfg.agent.tracking_residual,
                       seed=seed)
        found = load(episodes_from, key, throws)
        if found is not None and not all("landing_row" in e for e in found[0]):
            found = None
    if found is not None:
        rows = [e["landing_row"] for e in found[0]]
        print(f"the {throws} episodes of {found[1]} (the same config, models, estimator and seed): read, not played again")
    else:
        items = IndexedSeeds(throw_seeds(seed, throws))  # lazy: no list of every seed up front
        rows = run_tasks(landing_batch, job, items, workers=workers, description="agent episodes",
                         chunk=cfg.strike.collect_batch_throws, show_progress=show_progress, backend=backend,
                         ray_address=ray_address)
    wall = time.perf_counter() - t0
    summary = summarise(cfg, rows, planner.card.get("landing_envelope_m"))
    summary.update({"seed": seed, "strike_point_source": f"the agent's estimator ({cfg.agent.estimator})",
                    "workers": workers, "wall_s": wall, "strikes_per_s": throws / wall, "planner": str(where),
                    "episodes_from": None if found is None else str(found[1]),
                    "strike_planner": cfg.strike.planner,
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
    planner = {"aim": "the aim planner (orientation and omega)", "forest": "the paper's RF over omega"}[cfg.strike.planner]
    ax.set_title(f"Fig. 6: {len(rows)} episodes of the agent, aimed by {planner}", fontsize=10)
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
        f"{s['throws']} full agent episodes, targets uniform over x in "
        f"[{s['target_region_m']['x_min']:.2f}, {s['target_region_m']['x_max']:.2f}], "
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
        f"| strike planner ({s.get('strike_planner', 'forest')}), stage C call, median wall time | {s['plan_wall_us_median']:.0f} us |",
        (f"| episodes | those of `{s['episodes_from']}` (the same config, models, estimator and seed), read |"
         if s.get("episodes_from") else f"| throughput | {s['strikes_per_s']:.1f} episodes/s with {s['workers']} worker(s) |"),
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
    if getattr(args, "strike_planner", None):
        import dataclasses  # noqa: PLC0415

        cfg = dataclasses.replace(cfg, strike=dataclasses.replace(cfg.strike, planner=args.strike_planner))
    from ttrobot.data.parallel import pool_options  # noqa: PLC0415

    res = run(cfg, args.throws, args.seed, models, episodes_from=getattr(args, "episodes_from", None), **pool_options(args))
    write(cfg, res, Path(args.out))
    print(summary_markdown(res.summary))
    print(f"wrote {args.out}/fig6_landing.png, landing_error_hist.png, landing.csv, landing_summary.json/.md")
    return 0
