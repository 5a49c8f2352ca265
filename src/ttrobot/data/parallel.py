"""Runs one function over many throw indices in worker processes, with a progress bar.

Each task gets its own seed from :func:`ttrobot.rng.throw_seeds`, so results do not depend on the
number of workers or on the order in which they finish; results come back in task order.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import Any, TypeVar

from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

T = TypeVar("T")


def progress_bar(description: str) -> Progress:
    return Progress(
        TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
        TimeElapsedColumn(), TimeRemainingColumn(), transient=False,
    )


def run_tasks(
    fn: Callable[[Any, Any], list[T]],
    context: Any,
    items: Sequence[Any],
    *,
    workers: int = 1,
    description: str = "working",
    chunk: int = 25,
    show_progress: bool = True,
) -> list[T]:
    """``fn(context, batch) -> results`` over ``items`` in batches; results flattened in item order.

    ``context`` (e.g. the config) is sent to every worker; ``fn`` must be a module-level function.
    """
    batches = [items[i : i + chunk] for i in range(0, len(items), chunk)]
    out: list[list[T]] = [[] for _ in batches]
    with progress_bar(description) as bar:
        task = bar.add_task(description, total=len(items), visible=show_progress)
        if workers <= 1:
            for i, b in enumerate(batches):
                out[i] = fn(context, b)
                bar.advance(task, len(b))
        else:
            with ProcessPoolExecutor(max_workers=workers) as pool:
                futures = {pool.submit(fn, context, b): i for i, b in enumerate(batches)}
                from concurrent.futures import as_completed

                for f in as_completed(futures):
                    i = futures[f]
                    out[i] = f.result()
                    bar.advance(task, len(batches[i]))
    return [r for b in out for r in b]
