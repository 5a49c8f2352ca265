"""Streamed, resumable collections (data/collection.py): same bytes after --resume, one writer per output, lazy seeds."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

import ttrobot.data.residual as residual
from ttrobot.config import Config
from ttrobot.data.collection import ROW_GROUP_THROWS, _locked
from ttrobot.errors import DataError
from ttrobot.rng import throw_seed, throw_seeds


@pytest.fixture(scope="module")
def small(cfg: Config) -> Config:
    # batches of 2 throws: 10 throws are 5 batches, so an interrupt can fall between them
    return dataclasses.replace(cfg, estimation=dataclasses.replace(cfg.estimation, collect_batch_throws=2))


def test_lazy_seeds_equal_the_spawned_ones() -> None:
    spawned = [int(c.generate_state(1, dtype=np.uint32)[0]) for c in np.random.SeedSequence(7).spawn(50)]
    assert list(throw_seeds(7, 50)) == spawned
    assert throw_seeds(7, 10**12)[49] == spawned[49] == throw_seed(7, 49)  # 10^12 throws cost nothing up front
    assert throw_seeds(7, 50)[10:13] == spawned[10:13]


def _interrupt_after(monkeypatch: pytest.MonkeyPatch, n_batches: int) -> None:
    real = residual.collect_batch
    calls = {"n": 0}

    def flaky(cfg: Config, batch: list[tuple[int, int]]) -> list[dict]:
        if calls["n"] == n_batches:
            raise KeyboardInterrupt  # Ctrl-C while the next batch runs
        calls["n"] += 1
        return real(cfg, batch)

    monkeypatch.setattr(residual, "collect_batch", flaky)


def test_resume_gives_the_same_bytes_as_an_uninterrupted_run(small: Config, tmp_path: Path,
                                                             monkeypatch: pytest.MonkeyPatch) -> None:
    whole = tmp_path / "whole.parquet"
    residual.collect_file(small, 10, 4, whole, show_progress=False)
    out = tmp_path / "resumed.parquet"
    with monkeypatch.context() as m:
        _interrupt_after(m, 3)
        with pytest.raises(KeyboardInterrupt):
            residual.collect_file(small, 10, 4, out, show_progress=False)
    assert not out.exists()  # nothing under the final name
    partial = out.with_name(out.name + ".partial")
    assert len(list(partial.glob("batch-*.arrow"))) == 3  # the finished batches are kept
    with pytest.raises(DataError, match="--resume"):  # not silently thrown away, not silently mixed in
        residual.collect_file(small, 10, 4, out, show_progress=False)
    with pytest.raises(DataError, match="throws = 10 \\(now 12\\)"):
        residual.collect_file(small, 12, 4, out, resume=True, show_progress=False)
    residual.collect_file(small, 10, 4, out, resume=True, show_progress=False)
    assert out.read_bytes() == whole.read_bytes()
    assert not partial.exists()


def test_row_groups_are_whole_batches_and_memory_sized(small: Config, tmp_path: Path) -> None:
    big = dataclasses.replace(small, estimation=dataclasses.replace(small.estimation, collect_batch_throws=1))
    out = tmp_path / "g.parquet"
    residual.collect_file(big, 3, 0, out, show_progress=False)
    f = pq.ParquetFile(out)
    assert f.metadata.num_rows == 3 and f.metadata.num_row_groups == 1  # 3 < ROW_GROUP_THROWS: one group
    assert ROW_GROUP_THROWS % 100 == 0  # whole batches of the default 100 throws


def test_a_second_collection_to_the_same_output_is_refused_while_the_first_runs(small: Config, tmp_path: Path) -> None:
    out = tmp_path / "r.parquet"
    spec = residual.spec(small, 4, 0, out)
    with _locked(spec), pytest.raises(DataError, match="another collection is writing"):
        residual.collect_file(small, 4, 0, out, show_progress=False)
    residual.collect_file(small, 4, 0, out, show_progress=False)  # free again once the first is done
    assert pq.read_table(out).num_rows == 4


def test_a_run_stopped_before_any_batch_leaves_nothing_to_resume(small: Config, tmp_path: Path,
                                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / "r.parquet"
    with monkeypatch.context() as m:
        _interrupt_after(m, 0)
        with pytest.raises(KeyboardInterrupt):
            residual.collect_file(small, 4, 0, out, show_progress=False)
    residual.collect_file(small, 4, 0, out, show_progress=False)  # no --resume needed: nothing was finished
    assert pq.read_table(out).num_rows == 4
