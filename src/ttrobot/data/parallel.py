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


def pool_options(args: Any) -> dict[str, Any]:
    """The parallelism a command was asked for (``--workers``, ``--backend``, ``--ray-address``) as keyword arguments."""
    return {"workers": int(getattr(args, "workers", 1)), "backend": str(getattr(args, "backend", "local")),
            "ray_address": getattr(args, "ray_address", None)}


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
    backend: str = "local",
    ray_address: str | None = None,
) -> list[T]:
    """``fn(context, batch) -> results`` over ``items`` in batches; results flattened in item order.

    ``context`` (e.g. the config) is sent to every worker; ``fn`` must be a module-level function.
    ``backend="ray"`` runs the batches as Ray tasks (:mod:`ttrobot.data.ray_backend`; a local Ray
    with ``workers`` CPUs, or the cluster at ``ray_address``): the same results in the same order.
    """
    batches = [items[i : i + chunk] for i in range(0, len(items), chunk)]
    out: list[list[T]] = [[] for _ in batches]
    with progress_bar(description) as bar:
        task = bar.add_task(description, total=len(items), visible=show_progress)
        if backend == "ray":
            from ttrobot.data.ray_backend import map_batches  # noqa: PLC0415

            out = map_batches(fn, context, batches, workers=workers, address=ray_address,
                              on_done=lambda i: bar.advance(task, len(batches[i])))
        elif workers <= 1:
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
