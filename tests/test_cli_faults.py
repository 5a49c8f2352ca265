"""Issue 15 through the real command line: bad output paths, signals, paired writers, huge runs, too many workers.

Each case runs ``ttrobot`` as a subprocess, as a user would, and checks its exit code, its message
(one line, no traceback) and what it left on disk and in the process table.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from ttrobot.config import DEFAULT_CONFIG_PATH

TTROBOT = [sys.executable, "-m", "ttrobot.cli"]


def _small_config(tmp: Path, batch: int) -> Path:
    """The paper's config with residual batches of ``batch`` throws (interrupts fall between batches)."""
    text = re.sub(r"(?m)^collect_batch_throws = 100\b", f"collect_batch_throws = {batch}", DEFAULT_CONFIG_PATH.read_text(), count=1)
    p = tmp / f"small{batch}.toml"
    p.write_text(text)
    return p


def _run(*args: str, cwd: Path, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*TTROBOT, *args], cwd=cwd, capture_output=True, text=True, timeout=timeout)


def _refused(r: subprocess.CompletedProcess[str], match: str) -> None:
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr
    assert re.search(match, r.stderr), r.stderr


@pytest.mark.parametrize("case", ["proc", "directory", "json_proc", "results_dir_is_file"])
def test_unwritable_outputs_are_refused_before_any_work(tmp_path: Path, case: str) -> None:
    (tmp_path / "afile").write_text("x")
    args, match = {
        # 10^9 throws: had the work started first, this would not return
        "proc": (["collect", "residual", "--throws", "1000000000", "--out", "/proc/nope/r.parquet"], "cannot write"),
        "directory": (["collect", "strike", "--throws", "1000000000", "--out", str(tmp_path)], "is a directory"),
        "json_proc": (["evaluate", "--throws", "1000000000", "--json", "/proc/nope/e.json"], "cannot write"),
        "results_dir_is_file": (["experiment", "landing", "--throws", "1000000000", "--out", str(tmp_path / "afile")],
                                "is a file"),
    }[case]
    r = _run(*args, cwd=tmp_path, timeout=60)
    _refused(r, match)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"]  # no temp or partial file left


@pytest.mark.parametrize("flag", ["--config", "--data"])
def test_a_directory_as_input_is_called_a_directory(tmp_path: Path, flag: str) -> None:
    args = ["train", "residual", "--out", str(tmp_path / "m")]
    args += [flag, str(tmp_path)] + ([] if flag == "--data" else ["--data", str(tmp_path / "d.parquet")])
    _refused(_run(*args, cwd=tmp_path), r"is a directory")


def test_a_camera_too_slow_for_two_samples_is_refused(tmp_path: Path) -> None:
    bad = tmp_path / "slow.toml"
    bad.write_text(re.sub(r"(?m)^rate_hz = 240\.0", "rate_hz = 1.0", DEFAULT_CONFIG_PATH.read_text()))
    r = _run("collect", "residual", "--throws", "10", "--out", str(tmp_path / "r.parquet"), "--config", str(bad), cwd=tmp_path)
    _refused(r, r"raise camera\.rate_hz above")


def test_too_many_workers_are_capped_with_a_warning(tmp_path: Path) -> None:
    cfg = _small_config(tmp_path, 2)
    r = _run("collect", "residual", "--throws", "4", "--workers", "4096", "--config", str(cfg),
             "--out", str(tmp_path / "r.parquet"), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert re.search(r"--workers 4096 is more than the \d+ core\(s\) available; using \d+", r.stderr)


def _as_a_foreground_job() -> None:
    """In the child before exec: Ctrl-C and SIGTERM at their defaults, as a shell leaves a foreground job.

    A test run started in the background by a non-interactive shell (``cmd &``, as CI scripts may) inherits SIGINT
    ignored, and so would the CLI, which then rightly goes on through a Ctrl-C (POSIX: a background job ignores it).
    """
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT, signal.SIGTERM})


def _session_processes(sid: int) -> list[int]:
    """Live processes (not zombies) of session ``sid``, from /proc."""
    pids = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2 :].split()
        if fields[0] != "Z" and int(fields[3]) == sid:  # state, ppid, pgrp, session
            pids.append(int(d.name))
    return pids


@pytest.mark.parametrize("how", ["SIGTERM to the main process", "Ctrl-C to the process group"])
def test_a_signal_stops_the_workers_keeps_finished_work_and_resume_gives_the_same_bytes(tmp_path: Path, how: str) -> None:
    cfg = _small_config(tmp_path, 8)
    out = tmp_path / "r.parquet"
    partial = tmp_path / "r.parquet.partial"
    args = ["collect", "residual", "--throws", "160", "--seed", "3", "--workers", "2", "--config", str(cfg), "--out", str(out)]
    p = subprocess.Popen([*TTROBOT, *args], cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                         start_new_session=True, preexec_fn=_as_a_foreground_job)
    deadline = time.monotonic() + 120
    while not list(partial.glob("batch-*.arrow")) and p.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    assert p.poll() is None, "finished before the signal: make the run longer"
    assert len(_session_processes(p.pid)) >= 3  # main and its two workers
    if how.startswith("SIGTERM"):
        p.send_signal(signal.SIGTERM)
    else:
        os.killpg(p.pid, signal.SIGINT)
    _, err = p.communicate(timeout=30)
    assert p.returncode == (143 if how.startswith("SIGTERM") else 130), err
    assert "Traceback" not in err and "--resume" in err
    left = _session_processes(p.pid)
    for _ in range(50):  # the workers were terminated and joined before the main process exited; allow reaping
        if not left:
            break
        time.sleep(0.02)
        left = _session_processes(p.pid)
    assert left == []
    assert not out.exists()  # no partial output under the final name
    assert list(partial.glob("batch-*.arrow"))  # finished batches kept
    r = _run(*args, "--resume", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert pq.read_table(out).num_rows == 160  # 20 batches: on a fast machine the signal still lands with most of them queued
    if not how.startswith("SIGTERM"):
        return  # one uninterrupted reference run is enough to show the bytes are the same
    whole = tmp_path / "whole.parquet"
    r = _run(*args[:-1], str(whole), "--workers", "1", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert out.read_bytes() == whole.read_bytes()


def test_a_huge_collection_starts_at_once_with_little_memory(tmp_path: Path) -> None:
    """10^9 throws: seeds are derived lazily, so the first batch is written with the memory of a small run."""
    cfg = _small_config(tmp_path, 2)
    out = tmp_path / "huge.parquet"
    p = subprocess.Popen([*TTROBOT, "collect", "residual", "--throws", "1000000000", "--config", str(cfg), "--out", str(out)],
                         cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, start_new_session=True,
                         preexec_fn=_as_a_foreground_job)
    try:
        partial = tmp_path / "huge.parquet.partial"
        deadline = time.monotonic() + 120
        while len(list(partial.glob("batch-*.arrow"))) < 3 and p.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert p.poll() is None, p.stderr.read() if p.stderr else ""
        rss_kb = int(re.search(r"VmRSS:\s+(\d+)", Path(f"/proc/{p.pid}/status").read_text()).group(1))  # type: ignore[union-attr]
        # a small run's process holds about 150-250 MB (pybullet, pyarrow, numpy); spawning 10^9 seeds took ~24 GB
        assert rss_kb < 600_000
    finally:
        p.send_signal(signal.SIGTERM)
        p.communicate(timeout=30)
    assert p.returncode == 143


def test_paired_collections_to_one_output_never_corrupt_it(tmp_path: Path) -> None:
    """Three pairs of identical collections race to one output each, over a good file already there (25 pairs of
    writer processes: tests/test_files.py)."""
    cfg = _small_config(tmp_path, 2)
    ref = tmp_path / "ref.parquet"
    base = ["collect", "residual", "--throws", "6", "--seed", "5", "--config", str(cfg)]
    assert _run(*base, "--out", str(ref), cwd=tmp_path).returncode == 0
    procs = []
    for k in range(3):
        out = tmp_path / f"pair{k}" / "r.parquet"
        out.parent.mkdir()
        out.write_bytes(ref.read_bytes())
        procs += [(out, subprocess.Popen([*TTROBOT, *base, "--out", str(out)], cwd=tmp_path, stdout=subprocess.DEVNULL,
                                         stderr=subprocess.PIPE, text=True)) for _ in range(2)]
    codes = []
    for _out, p in procs:
        _, err = p.communicate(timeout=300)
        codes.append(p.returncode)
        assert "Traceback" not in err
        assert p.returncode == 0 or (p.returncode == 2 and "another collection is writing" in err), err
    for k in range(3):
        out = tmp_path / f"pair{k}" / "r.parquet"
        assert out.read_bytes() == ref.read_bytes()  # whoever won, the file is whole and right
        assert sorted(x.name for x in out.parent.iterdir()) == ["r.parquet"]
    assert codes.count(0) >= 3  # at least one of each pair wrote it
    assert pq.read_table(ref).num_rows == 6


def test_sigterm_stops_the_workers_of_an_experiment_too(tmp_path: Path) -> None:
    """`experiment planners` shares the pool with `evaluate` and `experiment landing` (which need trained models)."""
    p = subprocess.Popen([*TTROBOT, "experiment", "planners", "--targets", "300", "--workers", "2", "--executions", "20",
                          "--out", str(tmp_path / "fig5")], cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                         text=True, start_new_session=True, preexec_fn=_as_a_foreground_job)
    deadline = time.monotonic() + 120
    while len(_session_processes(p.pid)) < 3 and p.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    assert p.poll() is None
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=30)
    assert p.returncode == 143 and "Traceback" not in err, err
    for _ in range(50):
        if not _session_processes(p.pid):
            break
        time.sleep(0.02)
    assert _session_processes(p.pid) == []
    assert not (tmp_path / "fig5").exists() or not any((tmp_path / "fig5").iterdir())


def test_a_killed_main_process_leaves_no_workers_and_its_work_resumes(tmp_path: Path) -> None:
    """SIGKILL cannot be handled: the workers go with their parent (PR_SET_PDEATHSIG), finished batches stay."""
    cfg = _small_config(tmp_path, 8)
    out = tmp_path / "r.parquet"
    args = ["collect", "residual", "--throws", "160", "--workers", "2", "--config", str(cfg), "--out", str(out)]
    p = subprocess.Popen([*TTROBOT, *args], cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                         start_new_session=True, preexec_fn=_as_a_foreground_job)
    partial = tmp_path / "r.parquet.partial"
    deadline = time.monotonic() + 120
    while not list(partial.glob("batch-*.arrow")) and p.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    assert p.poll() is None and len(_session_processes(p.pid)) >= 3
    p.kill()
    p.wait(timeout=30)
    for _ in range(100):  # the kernel signals the orphans at once; give them 2 s to exit
        if not _session_processes(p.pid):
            break
        time.sleep(0.02)
    assert _session_processes(p.pid) == []
    assert not out.exists()
    r = _run(*args, "--resume", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert pq.read_table(out).num_rows == 160


def test_a_signal_while_the_workers_are_forked_is_not_lost(tmp_path: Path) -> None:
    """Raised inside fork's at-fork hooks, a handler's exception is swallowed and the run went on (seen: 7 of 15)."""
    for k in range(3):
        p = subprocess.Popen([*TTROBOT, "collect", "residual", "--throws", "3000", "--workers", "2",
                              "--out", str(tmp_path / f"r{k}.parquet")], cwd=tmp_path, stdout=subprocess.DEVNULL,
                             stderr=subprocess.PIPE, text=True, start_new_session=True, preexec_fn=_as_a_foreground_job)
        deadline = time.monotonic() + 120
        while len(_session_processes(p.pid)) < 2 and p.poll() is None and time.monotonic() < deadline:
            time.sleep(0.001)  # the first worker exists: the second is being forked
        p.send_signal(signal.SIGTERM)
        _, err = p.communicate(timeout=60)  # 3000 throws take minutes: returning at all means the signal acted
        assert p.returncode == 143 and "Traceback" not in err, err
        for _ in range(50):
            if not _session_processes(p.pid):
                break
            time.sleep(0.02)
        assert _session_processes(p.pid) == []
