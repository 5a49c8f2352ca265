"""`ttrobot collect residual`: ball-only throws, their first two camera samples and the true plane crossing.

One row per throw in a Parquet file (schema in :mod:`ttrobot.estimation.dataset`), with the config,
the run seed and the column descriptions in the file's metadata. Throws run in fixed batches of
``estimation.collect_batch_throws``, each batch in a fresh ball-only world, and every throw draws
from its own seed (:func:`ttrobot.rng.throw_seeds`): the file is the same with any number of
workers, byte for byte.
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ttrobot.config import Config
from ttrobot.data.parallel import pool_options, run_tasks
from ttrobot.data.parquet import table_with_metadata, write_table
from ttrobot.errors import DataError
from ttrobot.estimation.dataset import COLUMNS, KIND
from ttrobot.rng import make_rng, throw_seeds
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


def collect(cfg: Config, throws: int, seed: int, *, workers: int = 1, show_progress: bool = True,
            backend: str = "local", ray_address: str | None = None) -> Any:
    """``throws`` launcher throws for run ``seed`` as a pyarrow Table with the file metadata attached."""
    import pyarrow as pa

    items = list(enumerate(throw_seeds(seed, throws)))
    rows = run_tasks(
        collect_batch, cfg, items, workers=workers, description="residual throws",
        chunk=cfg.estimation.collect_batch_throws, show_progress=show_progress, backend=backend, ray_address=ray_address,
    )
    types = {"throw": pa.int64(), "throw_seed": pa.int64(), "crossed": pa.bool_(), "table_bounces": pa.int64(),
             "net_contacts": pa.int64(), "end_reason": pa.string()}
    arrays = [pa.array([r[c] for r in rows], type=types.get(c, pa.float64())) for c in COLUMNS]
    return table_with_metadata(arrays, COLUMNS, cfg, kind=KIND, seed=seed, throws=throws)


def cli_collect(args: argparse.Namespace, cfg: Config) -> int:
    out = Path(args.out)
    if out.suffix != ".parquet":
        raise DataError(f"--out {out} must end in .parquet")
    t_start = time.perf_counter()
    table = collect(cfg, args.throws, args.seed, **pool_options(args))
    wall = time.perf_counter() - t_start
    write_table(table, out)
    crossed = np.asarray(table.column("crossed").to_numpy(zero_copy_only=False), dtype=bool)
    print(
        f"wrote {out}: {table.num_rows} throws (seed {args.seed}), {int(crossed.sum())} crossed x = "
        f"{cfg.strike_window.plane_x_m} m, {int((~crossed).sum())} did not (kept, crossed = false)"
    )
    print(f"collection: {wall:.1f} s with {args.workers} worker(s), {table.num_rows / wall:.1f} throws/s")
    return 0
