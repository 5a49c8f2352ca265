"""Our own: an evaluation's episodes kept beside its summary, so a later step that plays the same episodes reads them.

Two steps of the reproduction play the same episodes of the same agent: Fig. 6 plays the tracking evaluation's
throws again (same config, models, estimator, throw seeds), and the camera-noise rows at σ = 0 are the two
evaluations' first throws. ``ttrobot evaluate --episodes-out FILE`` writes every episode's record (and its Fig. 6
row) under a key of what made them; ``--episodes-from FILE`` (``experiment landing``, ``experiment noise``) takes
the first N episodes of a file whose key is the one the command would play under, and plays the episodes itself
otherwise. An episode is a function of its key and its throw seed (the throw seeds of a run are a prefix-stable
sequence: :func:`ttrobot.rng.throw_seeds`), so what is read is what would have been played.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from ttrobot.config import Config
from ttrobot.files import write_text

FORMAT = "ttrobot-episodes/1"
_MODEL_FOLDERS = ("residual", "strike", "aim")


def models_fingerprint(models_dir: Path) -> str:
    """A hash of every model file under ``models_dir``'s model folders (a retrained model is another key)."""
    h = hashlib.sha256()
    for sub in _MODEL_FOLDERS:
        d = Path(models_dir) / sub
        if not d.is_dir():
            continue
        for f in sorted(p for p in d.iterdir() if p.is_file() and not p.name.startswith(".")):
            h.update(f"{sub}/{f.name}\0".encode())
            h.update(f.read_bytes())
    return h.hexdigest()[:16]


def play_key(cfg: Config, models_dir: Path, *, estimator: str, use_residual: bool, seed: int) -> dict[str, Any]:
    """What an episode of ``Player(cfg, models_dir, estimator=..., use_residual=...).play(throw_seed(seed, i))``
    depends on (``use_residual``: whether the residual is used at all, as ``Player`` decides it)."""
    return {"config_hash": cfg.hash(), "models": models_fingerprint(models_dir), "estimator": estimator,
            "use_residual": bool(use_residual), "seed": int(seed)}


def save(path: Path, key: dict[str, Any], episodes: Sequence[dict[str, Any]], *,
         truth_key: dict[str, Any] | None = None) -> None:
    """JSON lines: a header (format, key, number of episodes; ``truth_key``: what the balls' true crossings kept in
    the records fly by, :func:`ttrobot.experiments.evaluate.flight_key`), then one episode record a line, in throw order."""
    head = json.dumps({"format": FORMAT, "key": key, "episodes": len(episodes),
                       **({} if truth_key is None else {"truth_key": truth_key})})
    write_text(path, "\n".join([head, *(json.dumps(e) for e in episodes)]) + "\n")


def read(path: Path, wanted: Callable[[dict[str, Any]], bool], n: int) -> list[dict[str, Any]] | None:
    """The first ``n`` records of ``path`` when its header is ``wanted`` and it holds at least ``n``, else None
    (a file missing, unreadable, unwanted or too short)."""
    try:
        with Path(path).open(encoding="utf-8") as f:
            head = json.loads(f.readline())
            if head.get("format") != FORMAT or not wanted(head) or int(head.get("episodes", 0)) < n:
                return None
            return [json.loads(f.readline()) for _ in range(n)]
    except (OSError, ValueError, AttributeError, TypeError):
        return None


def load(paths: Sequence[Path], key: dict[str, Any], n: int) -> tuple[list[dict[str, Any]], Path] | None:
    """The first ``n`` episodes of the first file in ``paths`` made under ``key`` with at least ``n`` of them (and
    that file), or None: a file missing, unreadable, of another key or too short is passed over."""
    for p in paths:
        got = read(p, lambda head: head.get("key") == key, n)
        if got is not None:
            return got, Path(p)
    return None
