"""Writing datasets: one Parquet writer for every collection command (atomic: a crash leaves no half file)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from ttrobot.errors import DataError


def write_table(table: Any, out: Path) -> None:
    """Write the pyarrow ``table`` to ``out`` (a .parquet path; parents are made), atomically."""
    import pyarrow.parquet as pq  # noqa: PLC0415

    if out.suffix != ".parquet":
        raise DataError(f"--out {out} must end in .parquet")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".parquet.tmp")
    pq.write_table(table, tmp)
    tmp.replace(out)
