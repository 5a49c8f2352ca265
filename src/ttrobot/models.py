"""The one models location (``models/``) and `ttrobot models`: what is trained there, read from the model cards.

``make run``, ``ttrobot reproduce`` and ``ttrobot train`` write into it, and every command that
needs a model reads it by default (``--models DIR`` overrides). Each model is a folder with a
``card.json``; this module only reads the cards (no weights are loaded, no code is run).
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
from pathlib import Path
from typing import Any

from ttrobot.config import Config

DEFAULT_MODELS_DIR = Path("models")
RESIDUAL_DIR = "residual"
STRIKE_DIR = "strike"
AIM_DIR = "aim"
CARD_FILE = "card.json"


def model_dir(args: argparse.Namespace, what: str) -> Path:
    """``--out`` when given, else ``--models``/``what`` (the folder `ttrobot train WHAT` writes)."""
    out = getattr(args, "out", None)
    return Path(out) if out is not None else Path(getattr(args, "models", DEFAULT_MODELS_DIR)) / what


def created_utc() -> str:
    """Now, as the card's ``created_utc`` (ISO 8601, seconds)."""
    return _dt.datetime.now(_dt.UTC).replace(microsecond=0).isoformat()


def _summary(card: dict[str, Any]) -> tuple[str, str, str]:
    """(kind, data, metrics) of a card, as one line each."""
    fmt = str(card.get("format", ""))
    ds = card.get("dataset") or {}
    if "residual" in fmt or "metrics_test" in card:
        rows = ds.get("rows")
        data = f"{ds.get('path', '?')} ({rows} throws, seed {ds.get('seed')})"
        a = (card.get("metrics_test") or {}).get("all") or {}
        metrics = (f"test MAE z {1e3 * a['mae_delta_z_m']:.2f} mm, t {1e3 * a['mae_delta_t_s']:.2f} ms, R2 z {a['r2_delta_z_m']:.4f}"
                   if {"mae_delta_z_m", "mae_delta_t_s", "r2_delta_z_m"} <= set(a) else "—")
        return f"residual MLP (hidden {card.get('hidden_width')})", data, metrics
    data = f"{ds.get('path', '?')} ({ds.get('throws')} strikes, seed {ds.get('seed')}, p_s from {ds.get('strike_point_source')})"
    m = card.get("metrics") or {}
    if "aim" in fmt:
        te = m.get("test") or {}
        metrics = (f"held-out landing prediction error median {100 * te['median_m']:.1f} cm, p90 {100 * te['p90_m']:.1f} cm"
                   if {"median_m", "p90_m"} <= set(te) else "—")
        return str(card.get("model", fmt)), data, metrics
    outputs = card.get("outputs") or []

    def per_output(key: str) -> str:
        v = m.get(key)
        if not isinstance(v, list):
            return str(v)
        # an output held constant in the data (J6 in the default sampling) has no R2: shown as —
        return ", ".join(f"{n} {x:.3f}" if isinstance(x, int | float) else f"{n} —"
                         for n, x in zip(outputs or [f"#{i}" for i in range(len(v))], v))

    return (str(card.get("model", fmt or "model")), data,
            f"test R2 {per_output('test_r2')}; MAE (rad/s) {per_output('test_mae_rad_s')}")


def list_models(models_dir: Path, cfg: Config | None = None) -> list[dict[str, Any]]:
    """Every model folder under ``models_dir`` (one level down) with what its card says.

    Each entry: ``name``, ``path``, ``kind``, ``world_hash`` (and ``world_matches`` when ``cfg`` is
    given), ``data``, ``metrics``, ``created_utc`` (the card's, else the card file's time), ``version``.
    A card that cannot be read is listed with its ``error``.
    """
    out: list[dict[str, Any]] = []
    d = Path(models_dir)
    if not d.is_dir():
        return out
    for sub in sorted(p for p in d.iterdir() if p.is_dir()):
        cpath = sub / CARD_FILE
        if not cpath.is_file():
            continue
        entry: dict[str, Any] = {"name": sub.name, "path": str(sub)}
        try:
            card = json.loads(cpath.read_text(encoding="utf-8"))
            if not isinstance(card, dict):
                raise ValueError("not a JSON object")
        except (OSError, ValueError) as exc:
            entry["error"] = f"unreadable card ({exc})"
            out.append(entry)
            continue
        kind, data, metrics = _summary(card)
        stamp = card.get("created_utc") or _dt.datetime.fromtimestamp(cpath.stat().st_mtime, _dt.UTC).replace(
            microsecond=0).isoformat()
        entry.update(kind=kind, world_hash=card.get("world_hash"), data=data, metrics=metrics, created_utc=stamp,
                     version=card.get("package_version", card.get("version")))
        if cfg is not None:
            entry["world_matches"] = card.get("world_hash") == cfg.world_hash()
        out.append(entry)
    return out


def listing_text(models_dir: Path, entries: list[dict[str, Any]]) -> str:
    if not entries:
        return (f"no trained models in {models_dir}/; make them with `make run` (a few minutes) or "
                "`ttrobot reproduce`, or point --models at a folder that holds them")
    lines = [f"models in {models_dir}/:"]
    for e in entries:
        lines.append(f"  {e['name']}/")
        if "error" in e:
            lines.append(f"    {e['error']}")
            continue
        world = e["world_hash"]
        if "world_matches" in e:
            world = f"{world} ({'this config' if e['world_matches'] else 'another world: refused with this config'})"
        lines += [f"    model:   {e['kind']}", f"    world:   {world}", f"    data:    {e['data']}",
                  f"    metrics: {e['metrics']}", f"    date:    {e['created_utc']} (ttrobot {e['version']})"]
    return "\n".join(lines)


def cli(args: argparse.Namespace, cfg: Config) -> int:
    entries = list_models(Path(args.models), cfg)
    if args.json:
        print(json.dumps(entries, indent=2))
    else:
        print(listing_text(Path(args.models), entries))
    return 0
