"""Our own sweep of the aim search's size (``[strike] aim_candidates``): the decision's CPU against how well the robot plays.

    python benchmarks/aim_search_size.py --out results/aimrows [--values 64 96 128 192 256] [--seeds 8088 6161]
                                         [--throws 1000] [--models models] [--launcher ranges] [--reference N] [--table-only]

For each value it writes ``OUT/aim_N.toml`` (the packaged ``configs/paper.toml`` with that one key changed, every
other line as it is) and runs ``ttrobot evaluate --config OUT/aim_N.toml --models MODELS --throws T --workers 1
--seed S --json OUT/aim_N_seedS[_LAUNCHER].json``, one run after another (never two at once: the CPU figures are
the machine's), then prints one table row per run: intercepted, returned (with its binomial standard error),
landing error median / p90, within 20 cm, ``decision_total_cpu`` p50 / p99, the aim search's p50, collisions and
limit violations, what the balls not returned did, and the load average before and after the run (``sweep_load``
in its JSON). A run whose JSON is already there is not run again (``--table-only`` runs nothing). The search scores
N Latin-hypercube actions, then refines twice with max(16, N // 4) perturbations each (``AimPlanner.__init__``);
each N's point set is its own draw. Each run keeps its episodes (``--episodes-out``, the JSONL beside the JSON): a
second table compares every value with the largest (``--reference``) ball by ball (the same seed throws the same balls).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

SRC = Path(__file__).resolve().parents[1] / "src"
KEY = re.compile(r"^(aim_candidates\s*=\s*)(\d+)", re.MULTILINE)


def write_config(out: Path, n: int) -> Path:
    """``OUT/aim_N.toml``: the packaged config with ``[strike] aim_candidates = n``, every other line unchanged."""
    sys.path.insert(0, str(SRC))
    from ttrobot.config import DEFAULT_CONFIG_PATH, load_config

    text = DEFAULT_CONFIG_PATH.read_text(encoding="utf-8")
    new, count = KEY.subn(lambda m: f"{m.group(1)}{n}", text)
    if count != 1:
        raise SystemExit(f"{DEFAULT_CONFIG_PATH} has {count} aim_candidates lines, expected 1")
    p = out / f"aim_{n}.toml"
    p.write_text(new, encoding="utf-8")
    base, cfg = load_config().to_dict(), load_config(p).to_dict()
    base["strike"]["aim_candidates"] = n
    if cfg != base:  # only the one key differs
        raise SystemExit(f"{p} differs from the packaged config in more than [strike] aim_candidates")
    return p


def run_name(n: int, seed: int, launcher: str | None) -> str:
    return f"aim_{n}_seed{seed}" + (f"_{launcher}" if launcher else "")


def run(cfg: Path, js: Path, args: argparse.Namespace, seed: int) -> None:
    """One ``ttrobot evaluate`` in a fresh process (this tree's source first), its JSON stamped with the load."""
    argv = [sys.executable, "-m", "ttrobot.cli", "evaluate", "--config", str(cfg), "--models", str(args.models),
            "--throws", str(args.throws), "--workers", "1", "--seed", str(seed), "--json", str(js),
            "--episodes-out", str(js.with_suffix(".jsonl"))]
    if args.launcher:
        argv += ["--launcher", args.launcher]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(SRC), os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep))
    before, t0 = os.getloadavg()[0], time.perf_counter()
    print("$ " + " ".join(argv[1:]), file=sys.stderr, flush=True)
    subprocess.run(argv, env=env, check=True, stdout=subprocess.DEVNULL)
    d = json.loads(js.read_text())
    d["sweep_load"] = {"before": before, "after": os.getloadavg()[0], "wall_s": time.perf_counter() - t0}
    js.write_text(json.dumps(d, indent=1))


def row(n: int, seed: int, d: dict[str, Any]) -> str:
    p, k = d["playable"], d["returned"]
    se = math.sqrt(d["return_rate"] * (1.0 - d["return_rate"]) / p) if p else float("nan")
    cpu, aim, le = d["timing_ms"]["decision_total_cpu"], d["timing_ms_extra"]["aim_search"], d["landing_error_m"]
    load = d.get("sweep_load", {})
    return (f"| {n} | {seed} | {d['intercepted']} / {p} | {k} ({100 * d['return_rate']:.1f} ± {100 * se:.1f}%) | "
            f"{100 * le['median']:.1f} / {100 * le['p90']:.1f} cm | {100 * le['within_20cm']:.1f}% | "
            f"{cpu['p50']:.2f} / {cpu['p99']:.2f} | {aim['p50']:.2f} | {d['collisions']} / {d['limit_violations']} | "
            f"{', '.join(f'{k} {v}' for k, v in d.get('failures', {}).items())} | "
            f"{load.get('before', float('nan')):.1f}-{load.get('after', float('nan')):.1f} |")


def episodes(js: Path) -> list[dict[str, Any]] | None:
    """The run's episode records (its ``--episodes-out`` file beside the JSON), or None when there is none."""
    p = js.with_suffix(".jsonl")
    if not p.is_file():
        return None
    with p.open() as f:
        return [json.loads(line) for line in f][1:]


def paired(n: int, ref: int, seed: int, a: list[dict[str, Any]], b: list[dict[str, Any]]) -> str:
    """Value ``n``'s episodes against the reference's on the same balls (throw i of one seed is the same ball): the
    returns one made and the other did not, and the per-ball landing error's difference (both returned), mean ± s.e."""
    if [e.get("playable", True) for e in a] != [e.get("playable", True) for e in b]:
        raise SystemExit(f"aim_{n} and aim_{ref} (seed {seed}) did not play the same balls")
    only_a = sum(1 for x, y in zip(a, b) if x["returned"] and not y["returned"])
    only_b = sum(1 for x, y in zip(a, b) if y["returned"] and not x["returned"])
    d = [x["landing_error_m"] - y["landing_error_m"] for x, y in zip(a, b)
         if x["landing_error_m"] is not None and y["landing_error_m"] is not None]
    mean, se = sum(d) / len(d), math.sqrt(sum((v - sum(d) / len(d)) ** 2 for v in d) / (len(d) - 1) / len(d))
    worse = sum(1 for v in d if v > 0.05)
    better = sum(1 for v in d if v < -0.05)
    return (f"| {n} | {seed} | {only_a} / {only_b} | {100 * mean:+.2f} ± {100 * se:.2f} cm | {worse} / {better} of {len(d)} |")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--values", type=int, nargs="+", default=[64, 96, 128, 192, 256])
    ap.add_argument("--seeds", type=int, nargs="+", default=[8088, 6161])
    ap.add_argument("--throws", type=int, default=1000)
    ap.add_argument("--models", type=Path, default=Path("models"))
    ap.add_argument("--launcher", default=None, help="evaluate's --launcher (default: the config's, the whole table)")
    ap.add_argument("--reference", type=int, default=None, help="the value the others are paired against (default: the largest)")
    ap.add_argument("--table-only", action="store_true", help="print the table of the JSONs already there; run nothing")
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    rows = []
    for n in args.values:
        cfg = write_config(args.out, n)
        for seed in args.seeds:
            js = args.out / f"{run_name(n, seed, args.launcher)}.json"
            if not js.is_file() and not args.table_only:
                run(cfg, js, args, seed)
            if js.is_file():
                rows.append(row(n, seed, json.loads(js.read_text())))
    print("| aim_candidates | seed | intercepted | returned (± s.e.) | landing error median / p90 | within 20 cm | "
          "decision_total_cpu p50 / p99 ms | aim_search p50 ms | collisions / limit violations | not returned | load |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    print("\n".join(rows))
    ref = max(args.values) if args.reference is None else args.reference
    pairs = []
    for seed in args.seeds:
        b = episodes(args.out / f"{run_name(ref, seed, args.launcher)}.json")
        for n in args.values:
            a = episodes(args.out / f"{run_name(n, seed, args.launcher)}.json")
            if n != ref and a is not None and b is not None:
                pairs.append(paired(n, ref, seed, a, b))
    if pairs:
        print(f"\npaired against aim_candidates = {ref}, ball by ball:")
        print(f"| aim_candidates | seed | returned only by it / only by {ref} | landing error minus {ref}'s (both returned) | "
              "> 5 cm worse / better |")
        print("|---|---|---|---|---|")
        print("\n".join(pairs))
    return 0


if __name__ == "__main__":
    sys.exit(main())
