"""Runs one function over batches of throws, in this process or in worker processes, with a progress bar.

The parallel map sits behind one small interface, :class:`Backend` (``imap`` over numbered
batches, results in completion order), so another backend (e.g. Ray) can slot in beside
:class:`LocalPool`. Each task carries its own seeds (:func:`ttrobot.rng.throw_seeds`), so results do
not depend on the number of workers or on the order in which they finish.

:class:`LocalPool` is ``concurrent.futures.ProcessPoolExecutor`` plus what it lacks for long runs:
a bounded number of batches in flight (memory stays flat however many throws), workers that ignore
Ctrl-C and die with their parent, and on an interrupt (Ctrl-C, SIGTERM) the queued batches
cancelled and the workers terminated at once rather than waited for.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
from collections.abc import Callable, Generator, Iterable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any, Protocol, TypeVar

from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

from ttrobot.errors import WorkerError

T = TypeVar("T")
BatchFn = Callable[[Any, Any], Any]
"""``fn(context, batch) -> result``: a module-level function (it is sent to worker processes)."""


def pool_options(args: Any) -> dict[str, Any]:
    """The parallelism a command was asked for (``--workers``, ``--backend``, ``--ray-address``) as keyword arguments."""
    return {"workers": int(getattr(args, "workers", 1)), "backend": str(getattr(args, "backend", "local")),
            "ray_address": getattr(args, "ray_address", None)}


def progress_bar(description: str) -> Progress:
    return Progress(
        TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
        TimeElapsedColumn(), TimeRemainingColumn(), transient=False,
    )


def available_cores() -> int:
    """Cores this process may run on (its CPU affinity, not the machine's count)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


def capped_workers(workers: int) -> int:
    """``workers``, or the number of cores with a warning on stderr when more were asked for.

    More processes than cores only share the same cores (and memory: each worker holds a world);
    results do not depend on the number of workers, so capping changes nothing but the wall time.
    """
    cores = available_cores()
    if workers > cores:
        print(f"ttrobot: warning: --workers {workers} is more than the {cores} core(s) available; using {cores}",
              file=sys.stderr)
        return cores
    return max(1, workers)


class Backend(Protocol):
    """A parallel map over numbered batches."""

    workers: int

    def imap(self, fn: BatchFn, context: Any, batches: Iterable[tuple[int, Any]]) -> Generator[tuple[int, Any], None, None]:
        """``(index, fn(context, batch))`` for every ``(index, batch)``, in completion order.

        ``batches`` is consumed lazily. If the caller stops early or an exception (including
        KeyboardInterrupt) passes through, queued work is cancelled and running work stopped.
        """
        ...


_STOP_SIGNALS = {signal.SIGINT, signal.SIGTERM}


def _worker_init() -> None:
    """In each worker: Ctrl-C is the parent's to handle; SIGTERM kills; die when the parent dies.

    The worker was forked with SIGINT and SIGTERM blocked (see :meth:`LocalPool._imap_processes`);
    they are unblocked once its own handlers are set, so a signal sent meanwhile acts now.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    with contextlib.suppress(Exception):  # Linux only: PR_SET_PDEATHSIG, so a killed parent leaves no orphan
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, _STOP_SIGNALS)


@contextlib.contextmanager
def _stop_signals_held() -> Iterator[None]:
    """Hold Ctrl-C and SIGTERM while workers are forked; act on them once the block ends.

    An exception raised by a signal handler inside ``fork``'s at-fork hooks is swallowed ("Exception
    ignored in _releaseLock") and leaves logging's lock held: the signal is lost and the run goes on.
    Python runs handlers in the main thread, but the kernel may hand the signal to any thread (the
    progress bar's), so blocking it in this thread alone is not enough: the handlers only note it
    here. The mask is blocked too, so the forked workers start with both signals pending until
    :func:`_worker_init` has set their own handlers.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[signal.Signals] = []

    def note(signum: int, _frame: object) -> None:
        caught.append(signal.Signals(signum))

    old = {s: signal.signal(s, note) for s in _STOP_SIGNALS}
    mask = signal.pthread_sigmask(signal.SIG_BLOCK, _STOP_SIGNALS)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)
        for s, h in old.items():
            signal.signal(s, h)
        if caught:
            handler = old[caught[0]]
            if callable(handler):
                handler(caught[0], None)  # KeyboardInterrupt, or the CLI's Terminated
            elif handler == signal.SIG_DFL:
                os.kill(os.getpid(), caught[0])


class LocalPool:
    """Batches in this process (``workers == 1``) or in ``workers`` processes of this machine."""

    def __init__(self, workers: int = 1) -> None:
        self.workers = capped_workers(workers)

    def imap(self, fn: BatchFn, context: Any, batches: Iterable[tuple[int, Any]]) -> Generator[tuple[int, Any], None, None]:
        if self.workers <= 1:
            for i, b in batches:
                yield i, fn(context, b)
            return
        yield from self._imap_processes(fn, context, batches)

    def _imap_processes(self, fn: BatchFn, context: Any, batches: Iterable[tuple[int, Any]]) -> Generator[tuple[int, Any], None, None]:
        pending: dict[Future[Any], int] = {}
        source = iter(batches)
        in_flight = 2 * self.workers  # enough to keep every worker busy; bounded, so memory is flat
        finished = False
        pool: ProcessPoolExecutor | None = None
        try:
            with _stop_signals_held():  # the workers are forked at the first submit
                pool = ProcessPoolExecutor(max_workers=self.workers, initializer=_worker_init)
                for i, b in source:
                    pending[pool.submit(fn, context, b)] = i
                    if len(pending) >= in_flight:
                        break
            while pending:
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for f in done:
                    i = pending.pop(f)
                    result = f.result()
                    for j, b in source:
                        pending[pool.submit(fn, context, b)] = j
                        break
                    yield i, result
            finished = True
        except BrokenProcessPool as exc:  # from a result or from the next submit, whichever comes first
            raise WorkerError(f"a worker process died ({exc}); this is often the kernel ending it for want "
                              "of memory: try fewer --workers (a collection keeps its finished batches: "
                              "run it again with --resume)") from None
        finally:
            if pool is not None:
                if finished:
                    pool.shutdown(wait=True)
                else:
                    _terminate(pool)


def _terminate(pool: ProcessPoolExecutor) -> None:
    """Cancel queued batches and end the workers now (Python 3.14 has ``terminate_workers``; 3.11 does not)."""
    procs = list(getattr(pool, "_processes", {}).values())
    # taken before the shutdown, which drops the pool's reference to its manager thread (``shutdown(wait=False)``)
    manager = getattr(pool, "_executor_manager_thread", None)
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        with contextlib.suppress(Exception):
            p.terminate()
    for p in procs:
        with contextlib.suppress(Exception):
            p.join(timeout=2.0)
            if p.is_alive():
                p.kill()
                p.join(timeout=1.0)
    # and its manager thread ended too: Python 3.11's exit hook (concurrent.futures.process._python_exit) wakes every
    # pool's manager thread without its lock, and a thread still closing its wake-up pipe then made the exit print
    # "OSError: Bad file descriptor" with a traceback after an interrupted run (seen under load; read after the shutdown,
    # the thread was always None: the join never ran, and the test still failed 1 run in 8 under load)
    if manager is not None:
        with contextlib.suppress(Exception):
            manager.join(timeout=5.0)


def make_backend(workers: int = 1, backend: Backend | str | None = None, ray_address: str | None = None) -> Backend:
    """The backend asked for: a :class:`Backend` as given; ``"ray"`` (:class:`ttrobot.data.ray_backend.RayBackend`,
    a local Ray or the cluster at ``ray_address``); else the local pool of ``workers`` processes."""
    if backend is not None and not isinstance(backend, str):
        return backend
    if backend == "ray":
        from ttrobot.data.ray_backend import RayBackend  # noqa: PLC0415 (Ray is an optional extra)

        return RayBackend(workers, ray_address)
    return LocalPool(workers)


def batched(items: Sequence[Any], chunk: int) -> Iterator[tuple[int, Sequence[Any]]]:
    """``(index, items[index * chunk : (index + 1) * chunk])``, made lazily (``items`` may be lazy too)."""
    for k, start in enumerate(range(0, len(items), chunk)):
        yield k, items[start : start + chunk]


def run_tasks(
    fn: Callable[[Any, Any], list[T]],
    context: Any,
    items: Sequence[Any],
    *,
    workers: int = 1,
    description: str = "working",
    chunk: int = 25,
    show_progress: bool = True,
    backend: Backend | str | None = None,
    ray_address: str | None = None,
) -> list[T]:
    """``fn(context, batch) -> results`` over ``items`` in batches; results flattened in item order.

    ``context`` (e.g. the config) is sent to every worker; ``fn`` must be a module-level function.
    ``backend="ray"`` runs the batches as Ray tasks (:mod:`ttrobot.data.ray_backend`; a local Ray
    with ``workers`` CPUs, or the cluster at ``ray_address``): the same results in the same order.
    ``items`` may be a lazy sequence (e.g. :class:`ttrobot.rng.ThrowSeeds`): batches are cut as the
    workers take them.
    """
    be = make_backend(workers, backend, ray_address)
    out: dict[int, list[T]] = {}
    with progress_bar(description) as bar:
        task = bar.add_task(description, total=len(items), visible=show_progress)
        with contextlib.closing(be.imap(fn, context, batched(items, chunk))) as results:
            for i, res in results:
                out[i] = res
                bar.advance(task, len(res))
    return [r for i in sorted(out) for r in out[i]]
