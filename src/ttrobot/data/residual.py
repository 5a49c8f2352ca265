"""`ttrobot collect residual`: ball-only throws, their first two camera samples and the true plane crossing.

One row per throw in a Parquet file (schema in :mod:`ttrobot.estimation.dataset`), with the config,
the run seed and the column descriptions in the file's metadata. Throws run in fixed batches of
``estimation.collect_batch_throws``, each batch in a fresh ball-only world, and every throw draws
from its own seed (:func:`ttrobot.rng.throw_seeds`): the file is the same with any number of
workers, byte for byte, and after ``--resume`` (streamed in row groups: :mod:`ttrobot.data.collection`).
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ttrobot.config import Config
from ttrobot.data.collection import CollectionSpec, collect_to_parquet, column_counts
from ttrobot.data.parallel import available_cores, pool_options
from ttrobot.data.parquet import dataset_schema, write_table  # noqa: F401  (callers write tables through here)
from ttrobot.estimation.dataset import COLUMNS, KIND
from ttrobot.rng import make_rng
from ttrobot.sim.throw import run_throw
from ttrobot.sim.world import World

_NAN = float("nan")


def _row(cfg: Config, index: int, seed: int, world: World) -> dict[str, Any]:
    res = run_throw(cfg, make_rng(seed), world, stop_after_crossing=True)
    row: dict[str, Any] = {"throw": index, "throw_seed": seed}
    for k in (0, 1):
        if len(res.samples) > k:
            s = res.samples[k]
            row[f"t{k}_s"] = float(s.t_s)
            row[f"p{k}_x_m"], row[f"p{k}_y_m"], row[f"p{k}_z_m"] = (float(x) for x in s.p_m)
        else:
            row[f"t{k}_s"] = row[f"p{k}_x_m"] = row[f"p{k}_y_m"] = row[f"p{k}_z_m"] = _NAN
    c = res.plane_crossing
    row["crossed"] = c is not None
    p = c.p_m if c is not None else (_NAN,) * 3
    v = c.v_m_s if c is not None and c.v_m_s is not None else (_NAN,) * 3
    row["ps_x_m"], row["ps_y_m"], row["ps_z_m"] = (float(x) for x in p)
    row["ts_s"] = float(c.t_s) if c is not None else _NAN
    row["vs_x_m_s"], row["vs_y_m_s"], row["vs_z_m_s"] = (float(x) for x in v)
    t_end = float(c.t_s) if c is not None else math.inf
    row["table_bounces"] = sum(1 for e in res.contacts if e.kind == "ball-table" and e.t_s <= t_end)
    row["net_contacts"] = sum(1 for e in res.contacts if e.kind == "ball-net" and e.t_s <= t_end)
    row["end_reason"] = res.end_reason
    row["true_p0_x_m"], row["true_p0_y_m"], row["true_p0_z_m"] = (float(x) for x in res.p0)
    row["true_v0_x_m_s"], row["true_v0_y_m_s"], row["true_v0_z_m_s"] = (float(x) for x in res.v0)
    return row


def collect_batch(cfg: Config, batch: Sequence[tuple[int, int]]) -> list[dict[str, Any]]:
    """Throws ``(index, seed)`` of one batch in a fresh ball-only world (run in a worker process)."""
    with World(cfg, with_arm=False) as world:
        return [_row(cfg, i, s, world) for i, s in batch]


_TYPES_SPECIAL = {"throw": "int64", "throw_seed": "int64", "crossed": "bool_", "table_bounces": "int64",
                  "net_contacts": "int64", "end_reason": "string"}


def schema(cfg: Config, throws: int, seed: int) -> Any:
    """The data set's pyarrow schema with its file metadata."""
    import pyarrow as pa

    types = {c: getattr(pa, _TYPES_SPECIAL.get(c, "float64"))() for c in COLUMNS}
    return dataset_schema(types, COLUMNS, cfg, kind=KIND, seed=seed, throws=throws)


def spec(cfg: Config, throws: int, seed: int, out: Path) -> CollectionSpec:
    """What ``ttrobot collect residual --throws throws --seed seed --out out`` writes."""
    return CollectionSpec(out=Path(out), schema=schema(cfg, throws, seed), throws=throws, seed=seed,
                          batch_throws=cfg.estimation.collect_batch_throws, command="ttrobot collect residual")


def collect_file(cfg: Config, throws: int, seed: int, out: Path, *, workers: int = 1, resume: bool = False,
                 show_progress: bool = True, backend: str = "local", ray_address: str | None = None) -> None:
    """Collect ``throws`` throws of run ``seed`` into the Parquet file ``out``, streamed and resumable."""
    s = spec(cfg, throws, seed, out)

    def interrupted(done: int, total: int) -> None:
        print(f"interrupted: {done} of {total} throws are kept in {s.partial}; continue by running the same "
              f"`ttrobot collect residual` again with --resume", file=sys.stderr)

    collect_to_parquet(s, collect_batch, cfg, workers=workers, resume=resume, description="residual throws",
                       show_progress=show_progress, on_interrupt=interrupted, backend=backend, ray_address=ray_address)


def collect(cfg: Config, throws: int, seed: int, *, workers: int = 1, show_progress: bool = True,
            backend: str = "local", ray_address: str | None = None) -> Any:
    """``throws`` launcher throws for run ``seed`` as a pyarrow Table (the file :func:`collect_file` writes, read back)."""
    import pyarrow.parquet as pq

    with tempfile.TemporaryDirectory(prefix="ttrobot_collect_") as d:
        out = Path(d) / "residual.parquet"
        collect_file(cfg, throws, seed, out, workers=workers, show_progress=show_progress, backend=backend,
                     ray_address=ray_address)
        return pq.read_table(str(out))


def cli_collect(args: argparse.Namespace, cfg: Config) -> int:
    out = Path(args.out)
    t_start = time.perf_counter()
    collect_file(cfg, args.throws, args.seed, out, resume=getattr(args, "resume", False), **pool_options(args))
    wall = time.perf_counter() - t_start
    crossed = column_counts(out, "crossed")
    n = sum(crossed.values())
    print(
        f"wrote {out}: {n} throws (seed {args.seed}), {crossed.get(True, 0)} crossed x = "
        f"{cfg.strike_window.plane_x_m} m, {crossed.get(False, 0)} did not (kept, crossed = false)"
    )
    print(f"collection: {wall:.1f} s with {min(args.workers, available_cores())} worker(s), {n / wall:.1f} throws/s")
    return 0
