"""Our own: the reproduction's steps run as a dependency graph, side by side where their inputs allow (issue 10).

A step starts once every step whose output it reads (``Step.needs``) is done, and it takes as many of the run's
``--workers`` slots as it runs processes: a step with ``--workers k`` takes k, every other step (a training, a table,
Fig. 7 and 8) takes one. So with two workers two one-process steps run beside each other, a two-worker step runs
alone, and never more processes compute than there are slots (the evaluations' decision budgets and Fig. 5's time
limit are CPU and wall time: an oversubscribed core would change what they measure). Among the steps that could
start, the one with the longest estimated chain of work after it goes first (the critical path: :func:`priorities`);
the estimates order the steps only, the results do not depend on them.

Each step runs in a process of its own, forked from this one (its modules already imported), with its output in
``OUT/logs/NN-name.log``; it writes its own marker, as :func:`ttrobot.experiments.reproduce.run_step` does when the
steps run one after another in this process. A step's result is a function of its arguments and its inputs'
files, so it is the same made either way (the same seeds, the same data). Ctrl-C or SIGTERM stop every running
step (each stops its workers and leaves nothing half-written under an output's name).
"""

from __future__ import annotations

import contextlib
import importlib
import multiprocessing as mp
import os
import re
import signal
import sys
import time
import traceback
from collections.abc import Callable, Sequence
from multiprocessing.connection import Connection, wait
from pathlib import Path
from typing import Any

from ttrobot.config import Config
from ttrobot.errors import TTRobotError
from ttrobot.experiments.reproduce import Step, is_done, run_step

COST_CPU_S: dict[str, float] = {
    "collect residual data": 70, "train residual predictor": 35, "Table I": 8, "Fig. 5 planners": 115,
    "collect strike data": 129, "train strike planner": 3, "train aim planner": 15, "Table II": 1,
    "Fig. 7 paddle speed": 1, "Fig. 8 inference times": 15, "evaluate with the residual": 69,
    "evaluate, physics prior only": 48, "evaluate, tracking estimator": 85, "Fig. 6 landing": 1,
    "Fig. 6 landing, the paper's forest": 47, "camera noise": 77, "collect strike data, whole table": 217,
    "train strike planner, whole table": 1, "train aim planner, whole table": 23, "evaluate, whole table": 91,
    "evaluate, tracking estimator, noise-free camera": 85,
}
"""Each step's CPU seconds in a full run (``reproduce --throws 1000``, measured), for the order of the steps only."""


def width(step: Step, slots: int) -> int:
    """The slots a step takes: its ``--workers`` (at most ``slots``), else one process."""
    a = step.argv
    if "--workers" in a:
        return max(1, min(slots, int(a[a.index("--workers") + 1])))
    return 1


def priorities(steps: Sequence[Step], slots: int, cost: dict[str, float] | None = None) -> dict[str, float]:
    """For each step, the estimated wall time of the longest chain of steps from its start to the end of the run
    (its own CPU seconds over its width, plus the longest such chain among the steps that read its output)."""
    cost = COST_CPU_S if cost is None else cost
    after: dict[str, list[str]] = {s.name: [] for s in steps}
    for s in steps:
        for n in s.needs:
            after[n].append(s.name)
    prio: dict[str, float] = {}
    for s in reversed(steps):  # a step reads only earlier steps' outputs
        prio[s.name] = cost.get(s.name, 10.0) / width(s, slots) + max((prio[n] for n in after[s.name]), default=0.0)
    return prio


def pick(ready: Sequence[Step], free: int, slots: int, prio: dict[str, float]) -> Step | None:
    """The ready step to start now: of those that fit in the ``free`` slots, the one of highest priority (the
    earlier in the list on a tie); None when none fits."""
    fits = [s for s in ready if width(s, slots) <= free]
    return max(fits, key=lambda s: prio[s.name]) if fits else None


def critical_path_s(steps: Sequence[Step]) -> tuple[float, list[str]]:
    """The longest chain of steps by their measured wall times (a skipped step counts 0) and its steps: the wall time
    of the run with unlimited cores."""
    best: dict[str, tuple[float, list[str]]] = {}
    for s in steps:
        before = max((best[n] for n in s.needs), key=lambda x: x[0], default=(0.0, []))
        best[s.name] = (before[0] + (s.seconds or 0.0), [*before[1], s.name])
    return max(best.values(), key=lambda x: x[0], default=(0.0, []))


def _slug(i: int, name: str) -> str:
    return f"{i:02d}-" + re.sub(r"[^a-z0-9]+", "-", name.lower()).strip("-") + ".log"


def _child(step: Step, cfg: Config, force: bool, log: Path, conn: Connection) -> None:
    """In the step's process: its output into ``log``, the step run, its times sent back."""
    with contextlib.suppress(Exception):  # Linux only: die with the reproduction (PR_SET_PDEATHSIG)
        import ctypes  # noqa: PLC0415

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)
    sys.stdout.flush()
    sys.stderr.flush()
    fd = os.open(log, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    os.dup2(fd, 1)
    os.dup2(fd, 2)
    os.close(fd)
    sys.stdout = open(1, "w", buffering=1, encoding="utf-8", errors="replace", closefd=False)  # noqa: SIM115
    sys.stderr = open(2, "w", buffering=1, encoding="utf-8", errors="replace", closefd=False)  # noqa: SIM115
    code = 0
    try:
        run_step(step, cfg, force)
        conn.send(("ok", step.seconds, step.cpu_seconds, step.skipped, step.made_s, step.made_cpu_s))
    except KeyboardInterrupt:
        conn.send(("stopped", "interrupted"))
        code = 130
    except TTRobotError as exc:
        print(f"ttrobot: {exc}", file=sys.stderr)
        conn.send(("failed", str(exc)))
        code = 2
    except BaseException as exc:  # noqa: BLE001 (the step's own bug: its traceback goes to its log)
        traceback.print_exc()
        conn.send(("failed", f"{type(exc).__name__}: {exc}"))
        code = 1
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
    os._exit(code)


def _tail(log: Path, n: int = 15) -> str:
    try:
        lines = log.read_text(errors="replace").splitlines()
    except OSError:
        return ""
    return "\n".join("      " + x for x in lines[-n:])


def run_graph(steps: Sequence[Step], cfg: Config, *, slots: int, force: bool, logs: Path,
              say: Callable[[str], None] = print, warm_up: bool = True) -> None:
    """Run ``steps`` as their dependency graph, at most ``slots`` worker slots busy at once (see the module).

    Sets each step's times (and ``start_s``/``end_s``: seconds from this call's start); a step whose marker says it is
    done is skipped, unless forced or a step it reads was made again in this run. Raises :class:`TTRobotError` when a
    step fails, after the steps running beside it have ended (each keeps its marker when it finished). ``warm_up``:
    import the steps' modules and load the kernels here (:func:`warm`) once the first steps run.
    """
    logs.mkdir(parents=True, exist_ok=True)
    warmed = not warm_up
    index = {s.name: i for i, s in enumerate(steps, 1)}
    prio = priorities(steps, slots)
    pending = list(steps)
    done: set[str] = set()
    ran: set[str] = set()
    running: dict[Connection, tuple[Step, Any, float]] = {}
    failed: list[str] = []
    t0 = time.perf_counter()
    ctx = mp.get_context("fork")

    def busy() -> int:
        return sum(width(s, slots) for s, _, _ in running.values())

    try:
        while pending or running:
            while pending and not failed:
                ready = [s for s in pending if all(n in done for n in s.needs)]
                nxt = pick(ready, slots - busy(), slots, prio)
                if nxt is None:
                    break
                pending.remove(nxt)
                forced = force or any(n in ran for n in nxt.needs)
                nxt.start_s = time.perf_counter() - t0
                if is_done(nxt, cfg, forced):
                    nxt.end_s = nxt.start_s
                    done.add(nxt.name)
                    say(f"[{index[nxt.name]}/{len(steps)}] {nxt.name}: done before, skipped")
                    continue
                log = logs / _slug(index[nxt.name], nxt.name)
                here, there = ctx.Pipe(duplex=False)
                proc = ctx.Process(target=_child, args=(nxt, cfg, forced, log, there), name=nxt.name)
                proc.start()
                there.close()
                running[here] = (nxt, proc, nxt.start_s)
                say(f"[{index[nxt.name]}/{len(steps)}] {nxt.name}: started at {nxt.start_s:.0f} s "
                    f"({width(nxt, slots)} of {slots} slots; output in {log})")
            if not warmed:  # once the first steps run (they need none of it): for every step forked from now on
                warm(cfg, sorted({_target_module(s) for s in steps}))
                warmed = True
                continue
            if not running:
                break
            for ended in wait(list(running)):
                conn = _as_conn(ended)
                step, proc, _ = running.pop(conn)
                try:
                    msg = conn.recv()
                except EOFError:
                    msg = ("failed", "its process ended without a word")
                conn.close()
                proc.join()
                step.end_s = time.perf_counter() - t0
                log = logs / _slug(index[step.name], step.name)
                if msg[0] == "ok":
                    step.seconds, step.cpu_seconds, step.skipped, step.made_s, step.made_cpu_s = msg[1:]
                    done.add(step.name)
                    if not step.skipped:
                        ran.add(step.name)
                    say(f"[{index[step.name]}/{len(steps)}] {step.name}: {step.seconds:.1f} s (CPU {step.cpu_seconds:.1f} s), "
                        f"ended at {step.end_s:.0f} s")
                else:
                    failed.append(f"step '{step.name}' (ttrobot {' '.join(step.argv)}) {msg[0]}: {msg[1]}; "
                                  f"its output: {log}")
                    say(f"[{index[step.name]}/{len(steps)}] {step.name}: {msg[0]} ({msg[1]}); the end of {log}:\n"
                        f"{_tail(log)}")
                    if running:
                        say(f"    waiting for {', '.join(s.name for s, _, _ in running.values())} to end")
    finally:
        for _s, proc, _t in running.values():  # interrupted: stop what runs, each cleans up
            if proc.is_alive():
                proc.terminate()
        for conn, (_s, proc, _t) in list(running.items()):
            proc.join(timeout=30)
            if proc.is_alive():
                proc.kill()
                proc.join()
            conn.close()
    if failed:
        raise TTRobotError(failed[0] + ("" if len(failed) == 1 else f" (and {len(failed) - 1} more)"))


def _as_conn(x: Any) -> Connection:
    """What :func:`multiprocessing.connection.wait` returned, as the connection it is (it was given connections only)."""
    assert isinstance(x, Connection)
    return x


HEAVY_MODULES = ("torch", "torch._dynamo", "sympy", "sklearn.ensemble", "skl2onnx", "skops.io", "onnxruntime",
                 "pyarrow.parquet", "safetensors.numpy", "matplotlib.pyplot", "ttrobot.agent", "ttrobot.episode", "ttrobot.estimation.ekf",
                 "ttrobot.planning.contact_ready")
"""Imported here once, before the later steps are forked (measured, CPU: torch 1.4 s, torch._dynamo 1.3 s, scikit-learn
1.1 s, skl2onnx 0.9 s, skops 0.7 s, sympy 0.3 s): when the steps ran in one process each was imported once, and every
step's worker processes (forked from it) inherited them; a forked step imports only what is still missing."""


def warm(cfg: Config, modules: Sequence[str]) -> None:
    """Import the steps' modules and :data:`HEAVY_MODULES`, and load the numba kernels every episode's world and agent
    use (collision, IK, timing, the tracking filter's) from numba's cache, as a process that had played or planned once
    would have them: the steps forked from here and their workers do not load them again. Nothing is computed that
    any step reads."""
    import matplotlib  # noqa: PLC0415
    import numpy as np  # noqa: PLC0415

    matplotlib.use("Agg")  # what every figure step sets
    for m in (*HEAVY_MODULES, *modules):
        with contextlib.suppress(ImportError):
            importlib.import_module(m)
    with contextlib.suppress(Exception):  # a world the kernels cannot serve: each step loads them itself as before
        from ttrobot.estimation.ekf import SpinEKF  # noqa: PLC0415
        from ttrobot.planning.contact_ready import ContactReadyPlanner  # noqa: PLC0415
        from ttrobot.planning.hands import Hand  # noqa: PLC0415

        SpinEKF(cfg)
        crp = ContactReadyPlanner(cfg)
        sw = cfg.strike_window
        q = np.asarray(cfg.agent.ready_q_rad, float).copy()
        q.flags.writeable = False  # as the encoders hand it out (numba loads another kernel for read-only arrays)
        p = np.array([sw.plane_x_m, 0.5 * (sw.y_min_m + sw.y_max_m), 0.5 * (sw.z_min_m + sw.z_max_m)])
        for hand in Hand:
            crp.ik(p, q, hand=hand)
            crp.plan(q, p, 1.0, hand=hand)
        crp.duration_bounds(np.vstack([q, q + 0.1]))
        # the control laws' kernels (the tracker's, the hitting controller's, the arm's compiled model's)
        from ttrobot import _tick_kernel  # noqa: PLC0415
        from ttrobot.control import _tracking_kernel, hitting  # noqa: PLC0415
        from ttrobot.planning import dynamics  # noqa: PLC0415

        _tracking_kernel.warm_up()
        _tick_kernel.warm_up()  # the episode loop's quiet tick
        hitting.warm_up()
        dynamics.warm_up()


def _target_module(step: Step) -> str:
    from ttrobot.cli import build_parser  # noqa: PLC0415

    return str(build_parser().parse_args(step.argv).target.split(":")[0])
