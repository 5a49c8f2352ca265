"""Writing datasets: one Parquet writer for every collection command (atomic: a crash leaves no half file)."""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from ttrobot import __version__
from ttrobot.config import Config
from ttrobot.errors import DataError


def table_with_metadata(arrays: Sequence[Any], columns: Mapping[str, str], cfg: Config, *, kind: str, seed: int,
                        throws: int, extra: dict[str, str] | None = None) -> Any:
    """A pyarrow table of ``arrays`` named by ``columns`` (name -> unit and meaning) carrying what made it."""
    import pyarrow as pa  # noqa: PLC0415

    meta = {
        "ttrobot.kind": kind,
        "ttrobot.seed": str(seed),
        "ttrobot.throws": str(throws),
        **(extra or {}),
        "ttrobot.world_hash": cfg.world_hash(),
        "ttrobot.config_hash": cfg.hash(),
        "ttrobot.config": json.dumps(cfg.to_dict(), sort_keys=True),
        "ttrobot.columns": json.dumps(dict(columns)),
        "ttrobot.version": __version__,
    }
    schema = pa.schema([pa.field(c, a.type) for c, a in zip(columns, arrays)], metadata=meta)
    return pa.Table.from_arrays(list(arrays), schema=schema)


def write_table(table: Any, out: Path) -> None:
    """Write the pyarrow ``table`` to ``out`` (a .parquet path; parents are made), atomically."""
    import pyarrow.parquet as pq  # noqa: PLC0415

    if out.suffix != ".parquet":
        raise DataError(f"--out {out} must end in .parquet")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".parquet.tmp")
    pq.write_table(table, tmp)
    tmp.replace(out)
