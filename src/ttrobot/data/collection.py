"""Long collections streamed to Parquet row groups, resumable after an interrupt, byte for byte.

A collection of N throws is cut into fixed batches (the config's ``collect_batch_throws``). Each
finished batch is written at once, atomically, as an Arrow IPC file in ``<out>.partial/`` beside
the output; only a few batches are ever in memory. When every batch is there, they are merged in
order into ``<out>`` (row groups of whole batches, about :data:`ROW_GROUP_THROWS` throws each),
through a unique temp file and ``os.replace``, and the ``.partial`` folder is removed.

An interrupted run (Ctrl-C, SIGTERM, a crash) leaves its finished batches in ``<out>.partial/``
and nothing under ``<out>``; ``--resume`` runs only the missing batches. Every run, interrupted
or not, ends in the same merge of the same batches, so a resumed file is the same bytes as an
uninterrupted one. ``<out>.partial/lock`` (an ``flock``) keeps a second collection to the same
output from mixing its batches in: it is refused while the first runs.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import re
import shutil
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ttrobot.data.parallel import Backend, BatchFn, batched, make_backend, progress_bar
from ttrobot.errors import DataError
from ttrobot.files import atomic_path, write_json
from ttrobot.rng import IndexedSeeds, ThrowSeeds

ROW_GROUP_THROWS = 2000
"""Throws per Parquet row group, rounded to whole batches (fixes the file's bytes with the batch size)."""

_BATCH = re.compile(r"^batch-(\d{9})\.arrow$")


@dataclass(frozen=True)
class CollectionSpec:
    """What a collection writes and what must match for ``--resume`` to continue it."""

    out: Path
    schema: Any
    """pyarrow schema of the rows, with the file's metadata (config, seed, throws, ...)."""
    throws: int
    seed: int
    batch_throws: int
    command: str
    """The command that makes it, e.g. ``ttrobot collect residual`` (for messages)."""

    @property
    def partial(self) -> Path:
        return self.out.with_name(self.out.name + ".partial")

    def identity(self) -> dict[str, Any]:
        meta = {k.decode(): v.decode() for k, v in (self.schema.metadata or {}).items()}
        return {"schema": str(self.schema.remove_metadata()), "metadata": meta, "throws": self.throws,
                "seed": self.seed, "batch_throws": self.batch_throws}

    @property
    def n_batches(self) -> int:
        return -(-self.throws // self.batch_throws)


@contextlib.contextmanager
def _locked(spec: CollectionSpec) -> Iterator[int]:
    """Hold ``<out>.partial/lock`` or refuse: another collection to the same output is running."""
    if spec.partial.exists() and not spec.partial.is_dir():
        raise DataError(f"{spec.partial} is a file, but a collection to {spec.out} keeps its work there; "
                        "move it away or choose another --out")
    for _ in range(20):  # the folder may be removed by a run finishing just now: take the lock anew
        spec.partial.mkdir(parents=True, exist_ok=True)
        lock = spec.partial / "lock"
        try:
            fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
        except FileNotFoundError:
            continue
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise DataError(f"another collection is writing {spec.out} now (its work is in {spec.partial}); "
                            "wait for it to finish or choose another --out") from None
        try:
            same = os.stat(lock).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if not same:
            os.close(fd)
            continue
        try:
            yield fd
        finally:
            os.close(fd)
        return
    raise DataError(f"could not take the lock {spec.partial / 'lock'}; another process keeps replacing it")


def _done_batches(spec: CollectionSpec) -> set[int]:
    done = set()
    for p in spec.partial.iterdir():
        m = _BATCH.match(p.name)
        if m and int(m.group(1)) < spec.n_batches:
            done.add(int(m.group(1)))
    return done


def _batch_path(spec: CollectionSpec, k: int) -> Path:
    return spec.partial / f"batch-{k:09d}.arrow"


def _prepare(spec: CollectionSpec, resume: bool) -> set[int]:
    """Check (or write) ``run.json`` in the partial folder; the batches already done."""
    run = spec.partial / "run.json"
    ident = spec.identity()
    if run.is_file():
        try:
            old = json.loads(run.read_text(encoding="utf-8"))
        except (json.JSONDecodeError, OSError, UnicodeDecodeError):
            old = None
        done = _done_batches(spec)
        if not resume and not done:  # a run that stopped before finishing any batch: nothing to keep
            run.unlink()
            return _prepare(spec, resume)
        if not resume:
            raise DataError(
                f"{spec.partial} holds an interrupted collection ({len(done)} of {spec.n_batches} batches done); "
                f"continue it by running the same `{spec.command}` again with --resume, or delete {spec.partial} to start over"
            )
        if old != ident:
            what = "damaged" if old is None else _difference(old, ident)
            raise DataError(f"cannot resume {spec.partial}: it was started {what}; resume with the arguments and "
                            f"config it was started with, or delete {spec.partial} to start over")
        return done
    if resume:
        print(f"--resume: no interrupted collection at {spec.partial}; starting from the first throw")
    for p in spec.partial.iterdir():  # batches without a run.json are of no known run
        if _BATCH.match(p.name):
            p.unlink()
    write_json(run, ident)
    return set()


def _difference(old: dict[str, Any], new: dict[str, Any]) -> str:
    for key in ("throws", "seed", "batch_throws"):
        if old.get(key) != new.get(key):
            return f"with {key} = {old.get(key)} (now {new.get(key)})"
    om, nm = old.get("metadata", {}), new.get("metadata", {})
    for key in sorted(set(om) | set(nm)):
        if key != "ttrobot.config" and om.get(key) != nm.get(key):
            return f"with {key} = {str(om.get(key))[:60]!r} (now {str(nm.get(key))[:60]!r})"
    return "with another config"


def _write_batch(spec: CollectionSpec, k: int, rows: list[dict[str, Any]]) -> int:
    import pyarrow as pa  # noqa: PLC0415

    table = pa.Table.from_pylist(rows, schema=spec.schema.remove_metadata())
    with atomic_path(_batch_path(spec, k)) as tmp, pa.OSFile(str(tmp), "wb") as sink, \
            pa.ipc.new_file(sink, table.schema) as w:
        w.write_table(table)
    return table.num_rows


def _read_batch(spec: CollectionSpec, k: int) -> Any:
    import pyarrow as pa  # noqa: PLC0415

    path = _batch_path(spec, k)
    try:
        with pa.memory_map(str(path)) as src:
            return pa.ipc.open_file(src).read_all()
    except (OSError, pa.ArrowInvalid) as exc:
        raise DataError(f"{path} is damaged ({exc}); delete {spec.partial} and collect again") from None


def _merge(spec: CollectionSpec) -> None:
    """All batches, in order, into ``spec.out`` (row groups of whole batches), atomically."""
    import pyarrow as pa  # noqa: PLC0415
    import pyarrow.parquet as pq  # noqa: PLC0415

    per_group = max(1, ROW_GROUP_THROWS // spec.batch_throws)
    with atomic_path(spec.out) as tmp, pq.ParquetWriter(str(tmp), spec.schema) as w:
        for start in range(0, spec.n_batches, per_group):
            parts = [_read_batch(spec, k) for k in range(start, min(start + per_group, spec.n_batches))]
            group = pa.concat_tables(parts).replace_schema_metadata(spec.schema.metadata)
            if not group.schema.equals(spec.schema, check_metadata=False):
                raise DataError(f"batches in {spec.partial} have another schema; delete it and collect again")
            w.write_table(group, row_group_size=group.num_rows)


def collect_to_parquet(
    spec: CollectionSpec,
    fn: BatchFn,
    context: Any,
    *,
    workers: int = 1,
    resume: bool = False,
    description: str = "throws",
    show_progress: bool = True,
    on_interrupt: Callable[[int, int], None] | None = None,
    backend: Backend | str | None = None,
    ray_address: str | None = None,
) -> int:
    """Run ``fn(context, [(index, seed), ...]) -> rows`` over every batch and write ``spec.out``; its rows.

    Batches finished earlier (``resume``) are not run again. On an interrupt the finished batches
    stay in ``spec.partial`` and the KeyboardInterrupt goes on (after ``on_interrupt(done, total)``).
    ``backend`` runs the batches (:func:`~ttrobot.data.parallel.make_backend`: a Backend, ``"local"`` or
    ``"ray"`` with ``ray_address``; default the local pool of ``workers``).
    """
    spec.out.parent.mkdir(parents=True, exist_ok=True)
    with _locked(spec):
        done = _prepare(spec, resume)
        seeds = ThrowSeeds(spec.seed, spec.throws)
        items = IndexedSeeds(seeds)
        todo = ((k, b) for k, b in batched(items, spec.batch_throws) if k not in done)
        n_done = sum(min(spec.batch_throws, spec.throws - k * spec.batch_throws) for k in done)
        be = make_backend(workers, backend, ray_address)
        try:
            with progress_bar(description) as bar:
                task = bar.add_task(description, total=spec.throws, completed=n_done, visible=show_progress)
                with contextlib.closing(be.imap(fn, context, todo)) as results:
                    for k, rows in results:
                        n_done += _write_batch(spec, k, rows)
                        bar.advance(task, len(rows))
        except KeyboardInterrupt:
            if on_interrupt is not None:
                on_interrupt(n_done, spec.throws)
            raise
        _merge(spec)
        shutil.rmtree(spec.partial, ignore_errors=True)
    return spec.throws


def column_counts(path: Path, column: str) -> dict[Any, int]:
    """How often each value occurs in ``column`` of the Parquet file, read one row group at a time."""
    import pyarrow.parquet as pq  # noqa: PLC0415

    counts: dict[Any, int] = {}
    f = pq.ParquetFile(str(path))
    for i in range(f.num_row_groups):
        for v in f.read_row_group(i, columns=[column]).column(0).to_pylist():
            counts[v] = counts.get(v, 0) + 1
    return counts
