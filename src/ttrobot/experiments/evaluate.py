"""`ttrobot evaluate`: N complete episodes of the agent, in parallel workers, summarised (paper IV-E).

Every episode draws from its own seed (``throw_seeds(seed, N)``), so the summary is the same with
one worker or many, apart from the wall-clock timings.
"""

from __future__ import annotations

import argparse
import json
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ttrobot.config import Config
from ttrobot.data.parallel import run_tasks
from ttrobot.files import write_text
from ttrobot.rng import throw_seeds

TIMING_KEYS = ("estimate", "plan", "strike_velocity", "decision_total")


@dataclass(frozen=True)
class EvalContext:
    cfg: Config
    models_dir: Path
    use_residual: bool


_WORKER: dict[str, Any] = {}


def _worker_player(ctx: EvalContext) -> Any:
    """One world and one agent per process, built on first use (and rebuilt for another context)."""
    key = (ctx.cfg.hash(), str(ctx.models_dir), ctx.use_residual)
    if _WORKER.get("key") != key:
        from ttrobot.agent import Player  # noqa: PLC0415

        if "player" in _WORKER:
            _WORKER["player"].close()
        _WORKER["player"] = Player(ctx.cfg, ctx.models_dir, use_residual=ctx.use_residual)
        _WORKER["key"] = key
    return _WORKER["player"]


def _episodes(ctx: EvalContext, seeds: Sequence[int]) -> list[dict[str, Any]]:
    player = _worker_player(ctx)
    return [player.play(s).to_json() for s in seeds]


def run(cfg: Config, seed: int, throws: int, *, models_dir: Path, use_residual: bool = True, workers: int = 1,
        show_progress: bool = True) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """Play ``throws`` episodes; return the summary (the JSON of the issue) and every episode's record."""
    ctx = EvalContext(cfg, Path(models_dir), use_residual)
    # fail early, with the message that says which command makes a missing model
    from ttrobot.agent import check_models  # noqa: PLC0415

    check_models(cfg, ctx.models_dir, use_residual=use_residual)
    seeds = throw_seeds(seed, throws)
    label = "episodes" + ("" if use_residual else " (physics prior only)")
    episodes = run_tasks(_episodes, ctx, seeds, workers=workers, description=label, chunk=20,
                         show_progress=show_progress)
    return summarise(episodes), episodes


def _pct(values: list[float]) -> dict[str, float | None]:
    if not values:
        return {"p50": None, "p99": None}
    a = np.asarray(values, float)
    return {"p50": float(np.percentile(a, 50)), "p99": float(np.percentile(a, 99))}


def summarise(episodes: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The evaluation summary with exactly the keys of the issue."""
    n = len(episodes)
    inter = sum(1 for e in episodes if e["intercepted"])
    ret = sum(1 for e in episodes if e["returned"])
    errs = [e["landing_error_m"] for e in episodes if e["landing_error_m"] is not None]
    failures = Counter(e["outcome"] for e in episodes if e["outcome"] != "returned")
    timing = {k: _pct([e["agent"]["timings_ms"][k] for e in episodes if e["agent"]["timings_ms"].get(k) is not None])
              for k in TIMING_KEYS}
    return {
        "throws": n,
        "intercepted": inter,
        "interception_rate": inter / n if n else 0.0,
        "returned": ret,
        "return_rate": ret / n if n else 0.0,
        "landing_error_m": {
            "median": float(np.median(errs)) if errs else None,
            "p90": float(np.percentile(errs, 90)) if errs else None,
        },
        "failures": dict(sorted(failures.items())),
        "timing_ms": timing,
        "collisions": sum(len(e["collisions"]) for e in episodes),
        "limit_violations": sum(int(e["limit_violations"]) for e in episodes),
    }


def summary_text(summary: dict[str, Any], *, title: str = "evaluation") -> str:
    from rich.console import Console  # noqa: PLC0415
    from rich.table import Table  # noqa: PLC0415

    t = Table(title=title, show_header=True)
    t.add_column("figure")
    t.add_column("value", justify="right")
    n = summary["throws"]
    t.add_row("throws", str(n))
    t.add_row("intercepted", f"{summary['intercepted']} ({100 * summary['interception_rate']:.1f}%)")
    t.add_row("returned to the opponent's half", f"{summary['returned']} ({100 * summary['return_rate']:.1f}%)")
    le = summary["landing_error_m"]
    if le["median"] is not None:
        t.add_row("landing error median / p90", f"{100 * le['median']:.1f} / {100 * le['p90']:.1f} cm")
    for k, v in summary["timing_ms"].items():
        if v["p50"] is not None:
            t.add_row(f"{k} p50 / p99", f"{v['p50']:.3f} / {v['p99']:.3f} ms")
    t.add_row("arm collisions", str(summary["collisions"]))
    t.add_row("limit violations", str(summary["limit_violations"]))
    for reason, count in summary["failures"].items():
        t.add_row(f"  not returned: {reason}", str(count))
    con = Console(width=100, record=True)
    with con.capture() as cap:
        con.print(t)
    return cap.get()


def without_wall_times(summary: dict[str, Any]) -> dict[str, Any]:
    """The summary less the wall-clock timings (what must not depend on the number of workers)."""
    return {k: v for k, v in summary.items() if k != "timing_ms"}


def cli(args: argparse.Namespace, cfg: Config) -> int:
    summary, _ = run(cfg, args.seed, args.throws, models_dir=args.models, use_residual=not args.no_residual,
                     workers=args.workers)
    print(summary_text(summary, title="ttrobot evaluate" + (" --no-residual" if args.no_residual else "")))
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        write_text(args.json, json.dumps(summary, indent=2) + "\n")
        print(f"wrote {args.json}")
    return 0
