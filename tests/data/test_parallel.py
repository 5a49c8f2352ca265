"""The local pool: results in order whatever the workers, a dead worker is a clear error, workers capped to the cores."""

from __future__ import annotations

import os

import pytest

from ttrobot.data.parallel import LocalPool, available_cores, capped_workers, run_tasks
from ttrobot.errors import WorkerError
from ttrobot.rng import throw_seeds


def _square(_ctx: object, batch: list[int]) -> list[int]:
    return [x * x for x in batch]


def _die(_ctx: object, batch: list[int]) -> list[int]:
    if 3 in batch:
        os._exit(1)  # as the OOM killer would end it
    return list(batch)


def test_results_come_back_in_item_order_with_lazy_items() -> None:
    seeds = throw_seeds(0, 37)
    want = [s * s for s in seeds]
    assert run_tasks(_square, None, seeds, workers=1, chunk=5, show_progress=False) == want
    assert run_tasks(_square, None, seeds, workers=2, chunk=5, show_progress=False) == want


@pytest.mark.skipif(available_cores() < 2, reason="needs two cores for a worker process")
def test_a_dead_worker_is_a_clear_error() -> None:
    with pytest.raises(WorkerError, match="worker process died"):
        run_tasks(_die, None, list(range(10)), workers=2, chunk=2, show_progress=False, backend=LocalPool(2))


def test_workers_beyond_the_cores_are_capped_with_a_warning(capsys: pytest.CaptureFixture[str]) -> None:
    n = available_cores()
    assert capped_workers(n) == n and capsys.readouterr().err == ""
    assert capped_workers(n + 5) == n
    assert f"--workers {n + 5} is more than the {n} core(s) available; using {n}" in capsys.readouterr().err
