"""Datasets as Parquet: the schema and metadata of every data set, an atomic writer and one checked reader."""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from ttrobot import __version__
from ttrobot.config import Config
from ttrobot.errors import DataError
from ttrobot.files import atomic_path


def dataset_metadata(columns: Mapping[str, str], cfg: Config, *, kind: str, seed: int, throws: int,
                     extra: dict[str, str] | None = None) -> dict[str, str]:
    """The ``ttrobot.*`` file metadata of a data set: what made it (config, seed, throws) and its columns."""
    return {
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


def dataset_schema(types: Mapping[str, Any], columns: Mapping[str, str], cfg: Config, *, kind: str, seed: int,
                   throws: int, extra: dict[str, str] | None = None) -> Any:
    """The pyarrow schema of a data set: ``columns`` (name -> meaning) typed by ``types`` (name -> pyarrow type)."""
    import pyarrow as pa  # noqa: PLC0415

    meta = dataset_metadata(columns, cfg, kind=kind, seed=seed, throws=throws, extra=extra)
    return pa.schema([pa.field(c, types[c]) for c in columns], metadata=meta)


def table_with_metadata(arrays: Sequence[Any], columns: Mapping[str, str], cfg: Config, *, kind: str, seed: int,
                        throws: int, extra: dict[str, str] | None = None) -> Any:
    """A pyarrow table of ``arrays`` named by ``columns`` (name -> unit and meaning) carrying what made it."""
    import pyarrow as pa  # noqa: PLC0415

    meta = dataset_metadata(columns, cfg, kind=kind, seed=seed, throws=throws, extra=extra)
    schema = pa.schema([pa.field(c, a.type) for c, a in zip(columns, arrays)], metadata=meta)
    return pa.Table.from_arrays(list(arrays), schema=schema)


def write_table(table: Any, out: Path) -> None:
    """Write the pyarrow ``table`` to ``out`` (a .parquet path; parents are made), atomically and uniquely."""
    import pyarrow.parquet as pq  # noqa: PLC0415

    if Path(out).suffix != ".parquet":
        raise DataError(f"--out {out} must end in .parquet")
    with atomic_path(out) as tmp:
        pq.write_table(table, str(tmp))


def read_dataset(path: str | Path, cfg: Config, *, kind: str, what: str, columns: Sequence[str],
                 command: str) -> tuple[Any, dict[str, str]]:
    """The Parquet table at ``path`` and its ``ttrobot.*`` metadata, checked against ``cfg``.

    DataError, naming ``what`` (e.g. "strike data set") and the ``command`` that makes one, when
    the file is missing, damaged, of another kind, lacks one of ``columns``, or was collected in
    another world (its ``world_hash`` differs from ``cfg``'s).
    """
    import pyarrow as pa  # noqa: PLC0415
    import pyarrow.parquet as pq  # noqa: PLC0415

    p = Path(path)
    if p.is_dir():
        raise DataError(f"{what} {p} is a directory; pass the .parquet file made by `{command} --out FILE.parquet`")
    if not p.is_file():
        raise DataError(f"{what} {p} does not exist; make it with `{command} --throws N --out {p}`")
    try:
        # one open file for the whole read: by name, pyarrow opens the path more than once (footer, then pages), and a
        # writer's atomic replace between the two opens mixed two files (seen under load in tests/test_files.py)
        with pa.memory_map(str(p)) as src:
            table = pq.read_table(src)
    except Exception as exc:  # pyarrow raises several types for damaged files
        raise DataError(f"{what} {p} is not a readable Parquet file ({exc}); collect it again") from None
    raw = table.schema.metadata or {}
    meta = {k.decode(): v.decode() for k, v in raw.items() if k.startswith(b"ttrobot.")}
    if meta.get("ttrobot.kind") != kind:
        raise DataError(f"{p} is not a {what} (ttrobot.kind = {meta.get('ttrobot.kind')!r}, expected {kind!r}); "
                        f"make one with `{command}`")
    missing = [c for c in columns if c not in table.column_names]
    if missing:
        raise DataError(f"{p} lacks columns {missing[:5]}; collect it again with `{command}` and this version")
    if meta.get("ttrobot.world_hash") != cfg.world_hash():
        raise DataError(
            f"{p} was collected in another world (world hash {meta.get('ttrobot.world_hash')}, this config's is "
            f"{cfg.world_hash()}); collect it again with this config (or pass the config it was made with)"
        )
    return table, meta
