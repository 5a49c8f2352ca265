"""Fig. 7 of the paper: paddle speed over one episode, stages A (estimate, plan), B (move), C (strike velocity, wait), D (strike).

A thin plot over the lead's full episode (:class:`ttrobot.agent.Player`, :func:`ttrobot.episode.run_episode`
with ``record_trace``): the agent names its stage at every physics step, the arm handle gives the
blade centre's speed. The episode of ``--seed`` is drawn; if its ball is not struck, the next seeds
are tried (up to ``MAX_TRIES``) so that the figure shows all four stages, and the seed used is printed.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from ttrobot.config import Config
from ttrobot.files import atomic_path, write_text

MAX_TRIES = 20
STAGE_COLOURS = {"wait": "#eeeeee", "A": "#ffe0b2", "B": "#c8e6c9", "C": "#bbdefb", "D": "#f8bbd0",
                 "return": "#e1bee7", "safe": "#ffcdd2"}


def run(cfg: Config, seed: int, models_dir: Path, *, after_landing_s: float = 0.0) -> tuple[Any, int]:
    """Play episodes from ``seed`` on until one is struck; returns (EpisodeResult with trace, seed)."""
    from ttrobot.agent import Player

    player = Player(cfg, models_dir, estimator="paper")  # the paper's figure: the paper's stages A-D
    try:
        res = None
        for s in range(seed, seed + MAX_TRIES):
            res = player.play(s, record_trace=True, after_landing_s=after_landing_s)
            if res.intercepted:
                return res, s
        return res, seed + MAX_TRIES - 1
    finally:
        player.close()


def stage_spans(t: np.ndarray, stages: list[str]) -> list[tuple[str, float, float]]:
    """Consecutive runs of the same stage as ``(stage, t_start, t_end)``."""
    spans: list[tuple[str, float, float]] = []
    start = 0
    for i in range(1, len(stages) + 1):
        if i == len(stages) or stages[i] != stages[start]:
            spans.append((stages[start], float(t[start]), float(t[i - 1])))
            start = i
    return spans


def plot(res: Any, seed: int, path: Path) -> list[tuple[str, float, float]]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tr = res.trace
    t = np.asarray(tr["t_s"])
    v = np.asarray(tr["paddle_speed_m_s"])
    spans = stage_spans(t, list(tr["stage"]))
    fig, ax = plt.subplots(figsize=(8, 3.8))
    for st, a, b in spans:
        ax.axvspan(a, b, color=STAGE_COLOURS.get(st, "#ffffff"), alpha=0.9, lw=0)
        if st in ("A", "B", "C", "D") and b - a > 0.0:
            ax.text((a + b) / 2, 1.02, st, transform=ax.get_xaxis_transform(), ha="center", fontsize=11, weight="bold")
    ax.plot(t, v, color="k", lw=1.2)
    if res.t_contact_s is not None:
        ax.axvline(res.t_contact_s, color="r", ls="--", lw=1, label="ball-paddle contact")
        ax.legend(loc="upper left", fontsize=8)
    ax.set_xlabel("time since the launch (s)")
    ax.set_ylabel("paddle speed (m/s)")
    ax.set_xlim(t[0], t[-1])
    ax.set_title(f"Fig. 7: paddle speed over episode {seed} ({res.outcome})", pad=18)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=130)
    plt.close(fig)
    return spans


def cli(args: argparse.Namespace, cfg: Config) -> int:
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    res, seed = run(cfg, args.seed, Path(args.models))
    spans = plot(res, seed, out / "fig7_paddle_speed.png")
    summary = {"seed": seed, "outcome": res.outcome, "t_contact_s": res.t_contact_s, "landing_m": res.landing_m,
               "target_pL_m": res.target_pL_m, "landing_error_m": res.landing_error_m,
               "peak_paddle_speed_m_s": float(np.max(res.trace["paddle_speed_m_s"])),
               "stages": [{"stage": s, "t_start_s": a, "t_end_s": b} for s, a, b in spans]}
    write_text(out / "fig7.json", json.dumps(summary, indent=2) + "\n")
    for s, a, b in spans:
        print(f"  {s:6s} {a:7.3f} - {b:7.3f} s")
    print(f"episode {seed}: {res.outcome}; wrote {out}/fig7_paddle_speed.png and fig7.json")
    return 0
