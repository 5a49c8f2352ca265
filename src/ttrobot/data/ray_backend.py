"""The Ray backend of :func:`ttrobot.data.parallel.run_tasks`: batches of throws as Ray tasks, results in batch order.

Narrow on purpose: :func:`map_batches` is ``[fn(context, b) for b in batches]`` computed by Ray
tasks, local or on a cluster. Each batch's throws carry their own seeds, so the results, and the
files and JSON made from them, are those of the local pool, byte for byte.

Without an address a local Ray is started (``workers`` CPUs) and shut down afterwards; with one
(``auto``, ``HOST:6379`` or ``ray://HOST:10001``) the driver joins that cluster, whose nodes must
have the same ttrobot installed (see the README).
"""

from __future__ import annotations

from collections.abc import Callable, Generator, Iterable, Iterator, Sequence
from contextlib import contextmanager
from typing import Any, TypeVar

from ttrobot.errors import InputError, TTRobotError

T = TypeVar("T")

# a local Ray's object store: the context (a config) and each batch's rows are small
LOCAL_OBJECT_STORE_BYTES = 256 * 1024**2


def _check_reachable(address: str, timeout_s: float = 3.0) -> None:
    """InputError unless ``HOST:PORT`` (or ``ray://HOST:PORT``) accepts a TCP connection: Ray itself would retry for minutes."""
    if address == "auto":
        return
    hostport = address.removeprefix("ray://")
    host, _, port = hostport.rpartition(":")
    if not host or not port.isdigit():
        raise InputError(f"--ray-address {address!r} is not auto, HOST:PORT or ray://HOST:PORT")
    import socket  # noqa: PLC0415

    try:
        socket.create_connection((host, int(port)), timeout=timeout_s).close()
    except OSError as exc:
        raise InputError(f"no Ray cluster answers at --ray-address {address} ({exc}); start one with `ray start --head` "
                         "on the head node, or leave --ray-address out to run a local Ray") from None


def _call(fn: Callable[[Any, Any], list[Any]], context: Any, batch: Any) -> list[Any]:
    return fn(context, batch)


def _ray() -> Any:
    try:
        import ray  # noqa: PLC0415
    except ImportError:
        raise InputError("--backend ray needs Ray: pip install 'ttrobot[ray]' (or use --backend local)") from None
    return ray


def _start(ray: Any, workers: int, address: str | None) -> None:
    try:
        if address is None:
            ray.init(num_cpus=workers, include_dashboard=False, object_store_memory=LOCAL_OBJECT_STORE_BYTES,
                     log_to_driver=False, configure_logging=False)
        else:
            _check_reachable(address)
            ray.init(address=address, log_to_driver=False, configure_logging=False)
    except (ConnectionError, RuntimeError, ValueError) as exc:
        if isinstance(exc, TTRobotError):
            raise
        raise InputError(f"could not start or reach Ray at {address or 'a new local instance'} ({exc}); "
                         "check --ray-address (e.g. auto on a cluster node, or ray://HEAD:10001)") from None


@contextmanager
def session(workers: int = 1, address: str | None = None) -> Iterator[None]:
    """One Ray for several commands (``reproduce``): started here unless one is running, shut down after."""
    ray = _ray()
    started = not ray.is_initialized()
    if started:
        _start(ray, workers, address)
    try:
        yield
    finally:
        if started:
            ray.shutdown()


def map_batches(fn: Callable[[Any, Any], list[T]], context: Any, batches: Sequence[Any], *, workers: int = 1,
                address: str | None = None, on_done: Callable[[int], None] | None = None) -> list[list[T]]:
    """``[fn(context, b) for b in batches]`` as Ray tasks; ``on_done(i)`` as batch ``i`` finishes.

    Raises InputError when Ray is not installed or the cluster at ``address`` cannot be reached;
    an error of the package's own raised in a task is raised here as it was (its message intact).
    """
    out: list[list[T]] = [[] for _ in batches]
    for i, res in RayBackend(workers, address).imap(fn, context, enumerate(batches)):
        out[i] = res
        if on_done is not None:
            on_done(i)
    return out


class RayBackend:
    """:class:`ttrobot.data.parallel.Backend` over Ray tasks: ``imap`` with at most ``2 × workers`` batches in flight.

    Batches are consumed lazily, so memory stays flat however many throws; stopping early (an
    interrupt, an error) cancels the tasks still in flight, and a Ray started here is shut down.
    """

    def __init__(self, workers: int = 1, address: str | None = None) -> None:
        self.workers = max(1, int(workers))
        self.address = address

    def imap(self, fn: Callable[[Any, Any], Any], context: Any,
             batches: Iterable[tuple[int, Any]]) -> Generator[tuple[int, Any], None, None]:
        ray = _ray()
        started = not ray.is_initialized()
        if started:
            _start(ray, self.workers, self.address)
        pending: dict[Any, int] = {}
        try:
            task = ray.remote(num_cpus=1)(_call)
            ctx_ref = ray.put(context)
            source = iter(batches)
            in_flight = 2 * self.workers
            for i, b in source:
                pending[task.remote(fn, ctx_ref, b)] = i
                if len(pending) >= in_flight:
                    break
            while pending:
                ready, _ = ray.wait(list(pending), num_returns=1)
                for r in ready:
                    i = pending.pop(r)
                    try:
                        result = ray.get(r)
                    except ray.exceptions.RayTaskError as exc:
                        cause = getattr(exc, "cause", None)
                        if isinstance(cause, TTRobotError):
                            raise cause from None
                        raise
                    for j, b in source:
                        pending[task.remote(fn, ctx_ref, b)] = j
                        break
                    yield i, result
        finally:
            for r in pending:
                try:
                    ray.cancel(r, force=True)
                except Exception:  # noqa: BLE001 (a task that has finished meanwhile cannot be cancelled)
                    pass
            if started:
                ray.shutdown()
