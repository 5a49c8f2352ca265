"""Atomic unique writes, fail-fast output checks and model cards' file lists (ttrobot.files)."""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import stat
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from ttrobot.data.parquet import write_table
from ttrobot.errors import InputError, ModelError
from ttrobot.files import (
    atomic_path,
    card_files,
    check_card_files,
    check_output_dir,
    check_output_file,
    write_json,
    write_text,
)


def test_a_failed_write_leaves_the_old_file_and_no_temp(tmp_path: Path) -> None:
    p = tmp_path / "a.json"
    write_json(p, {"good": 1})
    with pytest.raises(RuntimeError), atomic_path(p) as tmp:
        tmp.write_text("half")
        raise RuntimeError("crash mid-write")
    assert json.loads(p.read_text()) == {"good": 1}
    assert sorted(x.name for x in tmp_path.iterdir()) == ["a.json"]


def test_temp_keeps_the_suffix_and_the_file_gets_plain_permissions(tmp_path: Path) -> None:
    p = tmp_path / "fig.png"
    with atomic_path(p) as tmp:
        assert tmp.parent == tmp_path and tmp.suffix == ".png" and tmp.name != p.name
        tmp.write_bytes(b"x")
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(p.stat().st_mode) == 0o666 & ~umask  # what open(path, "w") gives, not mkstemp's 0600


def _writer(path: str, value: int, rows: int) -> None:
    table = pa.table({"v": pa.array([value] * rows, pa.int64())})
    write_table(table, Path(path))


def test_many_paired_writers_never_corrupt_each_other_or_the_old_file(tmp_path: Path) -> None:
    """25 pairs of processes write different data to one path; a reader checks the file between every pair."""
    out = tmp_path / "d.parquet"
    _writer(str(out), -1, 10)
    ctx = mp.get_context("fork")
    seen = set()
    for k in range(25):
        pair = [ctx.Process(target=_writer, args=(str(out), 2 * k + j, 20000)) for j in (0, 1)]
        for p in pair:
            p.start()
        while any(p.is_alive() for p in pair):
            with pa.memory_map(str(out)) as src:  # one open file (by name pyarrow opens the path twice: footer, pages)
                v = set(pq.read_table(src).column("v").to_pylist())  # readable at every moment, one writer's data
            assert len(v) == 1
            seen |= v
        for p in pair:
            p.join()
            assert p.exitcode == 0
        final = set(pq.read_table(out).column("v").to_pylist())
        assert final in ({2 * k}, {2 * k + 1})
    assert sorted(x.name for x in tmp_path.iterdir()) == ["d.parquet"]  # no temp file left behind
    assert len(seen) > 1


@pytest.mark.parametrize("bad", ["dir", "proc", "parent_is_file", "suffix"])
def test_output_file_checks(tmp_path: Path, bad: str) -> None:
    (tmp_path / "f").write_text("x")
    path, match = {
        "dir": (tmp_path, "is a directory"),
        "proc": (Path("/proc/nonexistent/x.parquet"), "cannot write"),
        "parent_is_file": (tmp_path / "f" / "x.parquet", "is a file, not a folder"),
        "suffix": (tmp_path / "x.csv", "must end in .parquet"),
    }[bad]
    with pytest.raises(InputError, match=match):
        check_output_file(path, suffix=".parquet")


def test_output_checks_accept_new_paths_and_make_nothing(tmp_path: Path) -> None:
    assert check_output_file(tmp_path / "new" / "deeper" / "x.parquet", suffix=".parquet")
    assert check_output_dir(tmp_path / "results" / "run")
    assert list(tmp_path.iterdir()) == []  # the probe file is removed, no folder made
    write_text(tmp_path / "f", "x")
    with pytest.raises(InputError, match="is a file"):
        check_output_dir(tmp_path / "f")


def test_card_must_list_every_file_with_its_hash(tmp_path: Path) -> None:
    (tmp_path / "w.bin").write_bytes(b"weights")
    (tmp_path / "x.bin").write_bytes(b"more")
    good = {"files": card_files(tmp_path, ["w.bin", "x.bin"])}
    check_card_files(good, tmp_path, ["w.bin"], retrain="train")
    for card, match in (
        ({}, "does not list the model's files"),
        ({"files": []}, "does not list the model's files"),
        ({"files": {"w.bin": "abc"}}, "malformed"),
        ({"files": {"x.bin": good["files"]["x.bin"]}}, "does not list w.bin"),
        ({"files": {**good["files"], "../w.bin": good["files"]["w.bin"]}}, "malformed"),
    ):
        with pytest.raises(ModelError, match=match):
            check_card_files(card, tmp_path, ["w.bin"], retrain="train")
    (tmp_path / "x.bin").write_bytes(b"foreign")  # a file the loader does not read is checked too
    with pytest.raises(ModelError, match="damaged or foreign"):
        check_card_files(good, tmp_path, ["w.bin"], retrain="train")
