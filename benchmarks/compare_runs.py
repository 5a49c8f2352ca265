"""Our own check of issue 10's "same seed, same results": evaluate outputs compared less what was measured.

    python benchmarks/compare_runs.py a.json b.json [c.json ...]       # evaluate --json summaries
    python benchmarks/compare_runs.py a.jsonl b.jsonl [...]            # evaluate --episodes-out records
    python benchmarks/compare_runs.py --summary a.jsonl [...]          # outcomes, stage A's cuts, decision CPU

Every file is compared with the first after dropping the measured times (``timing_ms``, ``timing_ms_extra``,
``timings_ms``, ``correction_ms``, ``correction_cpu_ms``, the landing rows' ``plan_wall_s``) and the flag they set
(``over_budget``); the episodes files' header line (config hash, models) is skipped. Exit 1 when any differs, naming
the keys or the episodes that do.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter
from typing import Any

import numpy as np

MEASURED = frozenset({"timing_ms", "timing_ms_extra", "timings_ms", "correction_ms", "correction_cpu_ms", "plan_wall_s",
                      "over_budget"})


def strip(x: Any) -> Any:
    """``x`` less every :data:`MEASURED` key, at any depth."""
    if isinstance(x, dict):
        return {k: strip(v) for k, v in x.items() if k not in MEASURED}
    if isinstance(x, list):
        return [strip(v) for v in x]
    return x


def load(path: str) -> Any:
    if path.endswith(".jsonl"):
        with open(path) as f:
            return [json.loads(line) for line in f][1:]
    with open(path) as f:
        return json.load(f)


def summary(path: str) -> str:
    eps = load(path)
    cuts = Counter(e["agent"].get("stage_a_cut") for e in eps)
    cpu = [e["agent"]["timings_ms"]["decision_total_cpu"] for e in eps if "decision_total_cpu" in e["agent"]["timings_ms"]]
    return (f"{path}: {len(eps)} episodes, {sum(e['intercepted'] for e in eps)} intercepted, "
            f"{sum(e['returned'] for e in eps)} returned; stage A cut: {dict(cuts)}; decision CPU p50 / p99 "
            f"{np.percentile(cpu, 50):.2f} / {np.percentile(cpu, 99):.2f} ms")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="+")
    ap.add_argument("--summary", action="store_true")
    args = ap.parse_args()
    if args.summary:
        for p in args.files:
            print(summary(p))
        return 0
    ref, bad = strip(load(args.files[0])), 0
    for p in args.files[1:]:
        other = strip(load(p))
        if other == ref:
            print(f"{p}: equal to {args.files[0]} less the measured times")
            continue
        bad += 1
        if isinstance(ref, list):
            diff = [i for i, (a, b) in enumerate(zip(ref, other)) if a != b]
            print(f"{p}: differs in {len(diff)} episodes: {diff[:20]}" + (" (and the count)" if len(ref) != len(other) else ""))
        else:
            print(f"{p}: differs in {sorted(k for k in set(ref) | set(other) if ref.get(k) != other.get(k))}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
