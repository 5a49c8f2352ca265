"""Benchmark: one striking-point estimate (two samples -> p_s, t_s), and residual-data collection throughput.

    python benchmarks/bench_estimate.py [--model models/residual] [--calls 20000] [--throws 400]

Prints p50 / p99 of one ``StrikePointEstimator.estimate`` call with the trained residual, with the
prior alone, and, for comparison, of the same MLP evaluated by torch per call (what the numpy path
avoids). Then throws per second of ``collect`` with 1 and 2 worker processes. The machine is shared:
numbers are indicative; run on an idle machine for the record.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from ttrobot.config import load_config
from ttrobot.estimation.estimator import StrikePointEstimator
from ttrobot.estimation.model import Normaliser, ResidualMLP
from ttrobot.rng import make_rng


def _samples(cfg, n: int, rng: np.random.Generator) -> list[list[tuple[float, np.ndarray]]]:
    """``n`` two-sample observations of launcher throws (straight-line p1; the estimator only does arithmetic)."""
    L = cfg.launcher
    dt = 1.0 / cfg.camera.rate_hz
    out = []
    for _ in range(n):
        p0 = rng.uniform([L.x_m[0], L.y_m[0], L.z_m[0]], [L.x_m[1], L.y_m[1], L.z_m[1]])
        v0 = rng.uniform([L.vx_m_s[0], L.vy_m_s[0], L.vz_m_s[0]], [L.vx_m_s[1], L.vy_m_s[1], L.vz_m_s[1]])
        out.append([(0.0, p0), (dt, p0 + v0 * dt)])
    return out


def _time_calls(fn, inputs: list, calls: int) -> np.ndarray:
    for x in inputs[:200]:  # warm up
        fn(x)
    ts = np.empty(calls)
    clock = time.perf_counter
    m = len(inputs)
    for i in range(calls):
        x = inputs[i % m]
        t0 = clock()
        fn(x)
        ts[i] = clock() - t0
    return ts


def _report(name: str, ts: np.ndarray) -> None:
    p50, p99 = np.percentile(ts, [50, 99]) * 1e6
    print(f"  {name:<48s} p50 {p50:8.1f} us   p99 {p99:8.1f} us   ({len(ts)} calls)")


def bench_estimate(cfg, model_dir: Path, calls: int) -> None:
    rng = make_rng(0)
    inputs = _samples(cfg, 1000, rng)
    if (model_dir / "card.json").is_file():
        est = StrikePointEstimator.load(model_dir, cfg)
        origin = f"trained model in {model_dir}"
    else:
        width = max(cfg.estimation.hidden_widths)
        X, Y = rng.normal(size=(50, 10)), rng.normal(size=(50, 3))
        mlp = ResidualMLP(rng.normal(size=(width, 10)), rng.normal(size=width), rng.normal(size=(3, width)),
                          rng.normal(size=3), Normaliser.fit(X, Y, 1.1, (1e-3,) * 3))
        est = StrikePointEstimator(cfg, mlp)
        origin = f"untrained width-{width} stand-in (no model in {model_dir})"
    assert est.mlp is not None
    ok = sum(est.estimate(s).ok for s in inputs)
    print(f"estimate(): {origin}, hidden width {est.mlp.hidden_width}; {ok}/{len(inputs)} inputs give a strike")
    _report("estimate() with residual (numpy)", _time_calls(est.estimate, inputs, calls))
    prior = StrikePointEstimator.prior_only(cfg)
    _report("estimate() prior alone", _time_calls(prior.estimate, inputs, calls))

    import torch

    torch.set_num_threads(1)
    mlp = est.mlp
    net = torch.nn.Sequential(torch.nn.Linear(10, mlp.hidden_width), torch.nn.ReLU(), torch.nn.Linear(mlp.hidden_width, 3),
                              torch.nn.Tanh()).double()
    with torch.no_grad():
        net[0].weight.copy_(torch.tensor(mlp.W1))
        net[0].bias.copy_(torch.tensor(mlp.b1))
        net[2].weight.copy_(torch.tensor(mlp.W2))
        net[2].bias.copy_(torch.tensor(mlp.b2))
    xs = [rng.normal(size=10) for _ in range(1000)]

    def torch_forward(x: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return net(torch.from_numpy(x)).numpy()

    _report("MLP forward alone, torch per call (for scale)", _time_calls(torch_forward, xs, calls))
    xa = [np.append(x, 1.0) for x in xs]
    _report("MLP forward alone, numpy predict_one", _time_calls(mlp.predict_one, xa, calls))
    print("  paper (Fig. 8): 4.3 ms median for the residual predictor")


def bench_collect(cfg, throws: int) -> None:
    from ttrobot.data.residual import collect

    print(f"collect residual: {throws} ball-only throws (stop after the crossing)")
    for workers in (1, 2):
        t0 = time.perf_counter()
        collect(cfg, throws, 0, workers=workers, show_progress=False)
        wall = time.perf_counter() - t0
        print(f"  {workers} worker(s): {wall:6.2f} s   {throws / wall:7.1f} throws/s")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", type=Path, default=Path("models/residual"))
    ap.add_argument("--calls", type=int, default=20000)
    ap.add_argument("--throws", type=int, default=400, help="throws per collection run (0: skip)")
    args = ap.parse_args()
    cfg = load_config()
    bench_estimate(cfg, args.model, args.calls)
    if args.throws > 0:
        bench_collect(cfg, args.throws)


if __name__ == "__main__":
    main()
