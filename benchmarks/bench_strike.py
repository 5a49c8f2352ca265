"""Striking velocity planner latency (scikit-learn vs ONNX Runtime, one row per call) and strike-episode throughput.

Run: .venv/bin/python benchmarks/bench_strike.py [--models models/strike] [--calls 2000] [--episodes 40]
One process. Without a trained planner in --models, an RF with [strike] n_estimators trees is fitted
on synthetic rows of the data set's size (--rows) so that the trees have a realistic depth.
Prints p50 and p99 per call of: sklearn ``predict`` (n_jobs=1), ONNX ``StrikeVelocityPlanner.plan``
(input checks included) and the bare ONNX session run; then strike episodes per second.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from ttrobot.config import Config, load_config


def _synthetic_planner(cfg: Config, rows: int, out: Path) -> Path:
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "strike"))
    from conftest import synthetic_rows  # type: ignore[import-not-found]

    from ttrobot.data.strike import strike_table, write_table
    from ttrobot.strike.striker import truth_source
    from ttrobot.strike.train import train

    data = out / "synthetic.parquet"
    write_table(strike_table(cfg, synthetic_rows(cfg, rows, 0), seed=0, throws=rows, source=truth_source()), data)
    train(cfg, data, out / "strike", seed=0)
    return out / "strike"


def _stats(us: np.ndarray) -> str:
    return f"p50 {np.percentile(us, 50):8.1f} us   p99 {np.percentile(us, 99):8.1f} us"


def bench_inference(cfg: Config, model_dir: Path, calls: int) -> None:
    from ttrobot.strike.planner import StrikeVelocityPlanner, load_sklearn_forest

    planner = StrikeVelocityPlanner.load(model_dir, cfg)
    forest = load_sklearn_forest(model_dir, cfg)
    forest.set_params(n_jobs=1)
    rng = np.random.default_rng(0)
    v0 = rng.uniform([-6.0, -0.35, -0.1], [-5.5, 0.35, 0.35], (calls, 3))
    ps = np.column_stack([np.full(calls, cfg.strike_window.plane_x_m), rng.uniform(0.3, 1.23, calls), rng.uniform(0.12, 0.31, calls)])
    pl = rng.uniform([1.45, 0.1], [2.6, 1.43], (calls, 2))
    X = np.column_stack([v0, ps, pl]).astype(np.float32)
    Xr = X[rng.permutation(calls)]  # the bare session gets other rows than plan() in the same iteration
    sess, name = planner._sess, planner._input
    n_sk = max(50, calls // 20)  # scikit-learn is ~1000x slower: fewer calls give the same percentiles
    fns = {
        "sklearn predict (1 row)": lambda i: forest.predict(X[i : i + 1]),
        "ONNX plan() (1 row)": lambda i: planner.plan(v0[i], ps[i], pl[i]),
        "ONNX session.run (1 row)": lambda i: sess.run(None, {name: Xr[i : i + 1]}),
    }
    for fn in fns.values():
        for i in range(20):
            fn(i)  # warm-up
    # interleaved, so that the three see the same machine load, each on its own row (a row just
    # evaluated would find its trees' paths in the cache)
    times: dict[str, list[float]] = {k: [] for k in fns}
    for i in range(calls):
        for label, fn in fns.items():
            if label.startswith("sklearn") and i >= n_sk:
                continue
            t0 = time.perf_counter()
            fn(i)
            times[label].append(time.perf_counter() - t0)
    for label, t in times.items():
        us = np.array(t) * 1e6
        print(f"  {label:28s} {_stats(us)}   ({len(us)} calls)")
    sk, ox = np.median(times["sklearn predict (1 row)"]), np.median(times["ONNX plan() (1 row)"])
    print(f"  ONNX plan() is {sk / ox:.0f}x faster than scikit-learn at the median")


def bench_episodes(cfg: Config, episodes: int, source: str) -> None:
    from ttrobot.episode import strike_episode
    from ttrobot.planning.contact_ready import ContactReadyPlanner
    from ttrobot.rng import throw_seeds
    from ttrobot.sim.world import World
    from ttrobot.strike.striker import random_omega_rule, resolve_source, strike_streams

    src = resolve_source(source, Path("models/residual"), cfg)
    crp = ContactReadyPlanner(cfg)
    with World(cfg, with_arm=True) as w:
        seeds = throw_seeds(99, episodes + 1)
        strike_episode(cfg, w, seeds[0], random_omega_rule(cfg, strike_streams(seeds[0])[2]), src, contact_ready=crp)
        per, sim = [], 0.0
        t_all = time.perf_counter()
        for s in seeds[1:]:
            t0 = time.perf_counter()
            strike_episode(cfg, w, s, random_omega_rule(cfg, strike_streams(s)[2]), src, contact_ready=crp)
            per.append(time.perf_counter() - t0)
            sim += w.t
        wall = time.perf_counter() - t_all
    ms = np.array(per) * 1e3
    print(f"  p_s from {src.name}: {episodes / wall:.1f} strike episodes/s on one core "
          f"(p50 {np.percentile(ms, 50):.0f} ms, p99 {np.percentile(ms, 99):.0f} ms per episode; "
          f"{sim / wall:.1f} simulated s per wall s in the strike run)")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--models", type=Path, default=Path("models/strike"))
    ap.add_argument("--calls", type=int, default=2000)
    ap.add_argument("--rows", type=int, default=3000, help="synthetic rows when no trained planner exists")
    ap.add_argument("--episodes", type=int, default=40)
    ap.add_argument("--strike-point", default="auto", choices=("auto", "estimator", "truth"))
    args = ap.parse_args()
    cfg = load_config()
    with tempfile.TemporaryDirectory() as tmp:
        model_dir = args.models
        if not (model_dir / "card.json").is_file():
            print(f"no planner in {model_dir}: fitting RF-{cfg.strike.n_estimators} on {args.rows} synthetic strikes")
            model_dir = _synthetic_planner(cfg, args.rows, Path(tmp))
        print(f"striking velocity planner ({model_dir}), one call = one row:")
        bench_inference(cfg, model_dir, args.calls)
    if args.episodes > 0:
        print("strike episodes (look-ahead + strike to the landing):")
        bench_episodes(cfg, args.episodes, args.strike_point)


if __name__ == "__main__":
    main()
