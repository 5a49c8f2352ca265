"""Episodes kept by `evaluate --episodes-out` are read by Fig. 6 and the noise rows only where they are the same episodes."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

from ttrobot.config import load_config, replace
from ttrobot.experiments import episodes, evaluate, landing, noise


def _same(a: dict, b: dict, skip: set[str]) -> bool:
    def eq(x: object, y: object) -> bool:
        return (isinstance(x, float) and isinstance(y, float) and math.isnan(x) and math.isnan(y)) or x == y

    return all(eq(a[k], b[k]) for k in a if k not in skip) and a.keys() == b.keys()


def test_fig6_and_noise_read_the_evaluation_s_episodes_only_when_they_are_the_same(
        small_models: tuple[Path, Path], tmp_path: Path) -> None:
    cfg_path, models = small_models
    cfg = load_config(cfg_path)
    kept = tmp_path / "ev.episodes.jsonl"
    summary, _ = evaluate.run(cfg, 5, 2, models_dir=models, show_progress=False, episodes_out=kept)
    # Fig. 6 of the same seed: its rows are the evaluation's episodes, equal to playing them (less the wall time)
    read = landing.run(cfg, 2, 5, models, show_progress=False, episodes_from=[kept])
    played = landing.run(cfg, 2, 5, models, show_progress=False)
    assert read.summary["episodes_from"] == str(kept) and played.summary["episodes_from"] is None
    assert all(_same(a, b, {"plan_wall_s"}) for a, b in zip(read.rows, played.rows, strict=True))
    # another seed, another config, another estimator are other episodes: played, not read
    ctx, need, _ = evaluate.prepare(cfg, models)
    assert episodes.load([kept], evaluate.episodes_key(ctx, need, 6), 1) is None
    other = replace(cfg, camera=dataclasses.replace(cfg.camera, noise_std_m=0.001))
    octx, oneed, _ = evaluate.prepare(other, models)
    assert episodes.load([kept], evaluate.episodes_key(octx, oneed, 5), 1) is None
    assert episodes.load([kept], {**evaluate.episodes_key(ctx, need, 5), "estimator": "x"}, 1) is None
    # more episodes than kept: played
    assert episodes.load([kept], evaluate.episodes_key(ctx, need, 5), 3) is None
    assert episodes.load([kept], evaluate.episodes_key(ctx, need, 5), 2) is not None
    # the noise row of the evaluation's camera (σ = 0 here) is read; its rates are the evaluation's
    rows = noise.run(cfg, throws=2, seed=5, models_dir=models, workers=1, sigmas_mm=(0.0,),
                     estimators=(cfg.agent.estimator,), episodes_from=[kept])
    assert rows[0]["episodes_from"] == str(kept)
    assert rows[0]["interception_rate"] == summary["interception_rate"] and rows[0]["throws"] == 2
    assert "read, not played again" in noise.markdown(rows, cfg)
