"""Memory over one long collection: resident set size of the collecting processes as the throws go by.

Run: .venv/bin/python benchmarks/bench_collect_memory.py [--throws 1000000] [--workers 1] [--mode real|pipeline]

``real`` runs ``ttrobot collect residual`` as a subprocess (what a user runs) and samples the RSS of
it and its workers from /proc every ``--every`` seconds, with the throws finished so far (counted
from the batch files in ``<out>.partial``). ``pipeline`` runs the same streaming machinery
(:func:`ttrobot.data.collection.collect_to_parquet`: lazy seeds, batch files, the merge into row
groups) with a row function that does no physics, so 10^6 throws take minutes instead of hours;
it shows what the bookkeeping costs at full size, and only that. Both print the RSS over the first
and the last tenth of the samples (median and p99, side by side), the largest, and the slope of a
least-squares line through RSS against throws (KiB per 1000 throws).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np


def _rss_kib(pid: int) -> int:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except OSError:
        pass
    return 0


def _tree(pid: int) -> list[int]:
    out = [pid]
    try:
        kids = Path(f"/proc/{pid}/task/{pid}/children").read_text().split()
    except OSError:
        return out
    for k in kids:
        out += _tree(int(k))
    return out


def _done_throws(partial: Path, batch: int, out: Path, throws: int) -> int:
    if out.exists():
        return throws
    try:
        return batch * sum(1 for p in partial.iterdir() if p.name.startswith("batch-"))
    except OSError:
        return 0


def _pipeline_rows(_ctx: Any, batch: list[tuple[int, int]]) -> list[dict[str, Any]]:
    """Rows of the residual schema filled from the throw's seed, without any simulation."""
    from ttrobot.estimation.dataset import COLUMNS

    values = np.random.default_rng(batch[0][1]).uniform(size=(len(batch), len(COLUMNS))).tolist()
    rows = []
    for (i, s), v in zip(batch, values):
        row: dict[str, Any] = dict(zip(COLUMNS, v))
        row.update(throw=i, throw_seed=s, crossed=True, table_bounces=1, net_contacts=0, end_reason="crossed_plane")
        rows.append(row)
    return rows


def _pipeline_child(throws: int, out: str) -> None:
    from ttrobot.config import load_config
    from ttrobot.data.collection import collect_to_parquet
    from ttrobot.data.residual import spec

    cfg = load_config()
    collect_to_parquet(spec(cfg, throws, 0, Path(out)), _pipeline_rows, None, show_progress=False)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--throws", type=int, default=1_000_000)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--mode", choices=("real", "pipeline"), default="real")
    ap.add_argument("--every", type=float, default=2.0, help="seconds between RSS samples")
    ap.add_argument("--nice", type=int, default=19)
    a = ap.parse_args()
    from ttrobot.config import load_config

    batch = load_config().estimation.collect_batch_throws
    with tempfile.TemporaryDirectory(prefix="ttrobot_bench_mem_") as d:
        out = Path(d) / "r.parquet"
        partial = Path(d) / "r.parquet.partial"
        if a.mode == "real":
            cmd = [sys.executable, "-m", "ttrobot.cli", "collect", "residual", "--throws", str(a.throws),
                   "--workers", str(a.workers), "--out", str(out)]
        else:
            cmd = [sys.executable, "-c", f"import sys; sys.path.insert(0, {str(Path(__file__).parent)!r}); "
                   f"import bench_collect_memory as b; b._pipeline_child({a.throws}, {str(out)!r})"]
        t0 = time.perf_counter()
        p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                             preexec_fn=lambda: os.nice(a.nice))
        samples: list[tuple[float, int, int, int]] = []  # t, throws done, main RSS, total RSS (KiB)
        last_print = 0.0
        while p.poll() is None:
            time.sleep(a.every)
            pids = _tree(p.pid)
            main_kib = _rss_kib(p.pid)
            total = sum(_rss_kib(q) for q in pids)
            done = _done_throws(partial, batch, out, a.throws)
            t = time.perf_counter() - t0
            if main_kib:
                samples.append((t, done, main_kib, total))
            if t - last_print > 60:
                last_print = t
                print(f"  {t:7.0f} s  {done:8d} throws  main {main_kib / 1024:6.1f} MiB  all {total / 1024:6.1f} MiB "
                      f"({len(pids)} processes)", flush=True)
        wall = time.perf_counter() - t0
        if p.returncode != 0:
            sys.exit(f"collection exited with {p.returncode}")
        size = out.stat().st_size
    s = np.array(samples, float)
    steady = s[(s[:, 1] > 0) & (s[:, 1] < a.throws)]  # after the first batch, before the merge
    if len(steady) < 4:
        sys.exit("too few samples while collecting: lower --every or raise --throws")
    k = max(1, len(steady) // 10)
    print(f"\n{a.mode}: {a.throws} throws, --workers {a.workers}, {wall:.0f} s ({a.throws / wall:.1f} throws/s), "
          f"file {size / 2**20:.1f} MiB, {len(s)} RSS samples every {a.every:g} s ({len(steady)} while collecting)")
    for label, col in (("main process", 2), ("all processes", 3)):
        first, last = steady[:k, col] / 1024, steady[-k:, col] / 1024
        slope = np.polyfit(steady[:, 1], steady[:, col], 1)[0] * 1000 if np.ptp(steady[:, 1]) else 0.0
        print(f"  {label:13s}: while collecting, first tenth median {np.median(first):6.1f} / p99 "
              f"{np.percentile(first, 99):6.1f} MiB, last tenth median {np.median(last):6.1f} / p99 "
              f"{np.percentile(last, 99):6.1f} MiB, slope {slope:+.2f} KiB per 1000 throws; "
              f"max over the run (merge included) {s[:, col].max() / 1024:6.1f} MiB")

if __name__ == "__main__":
    main()
