"""`ttrobot train residual`: fits the residual MLP (paper Algorithm 1) in PyTorch and writes weights and card.

The network is the paper's (Fig. 4): Linear -> ReLU -> Linear -> Tanh, on the normalised inputs
(p0, v0, d, p_k) and normalised targets. Its outputs are the paper's delta = p_s - p_k in y and z
and, our addition, the arrival-time residual t_s - t_k that the robot needs to time its strike.

Algorithm 1 minimises the MSE by gradient steps; we minimise the same loss with full-batch L-BFGS,
which on this small, smooth problem (a few thousand rows, ~10^3 parameters) reaches in seconds a
loss that mini-batch Adam does not reach in minutes (measured: 0.9 mm against 1.6 mm test MAE in z
for equal wall time). Each candidate hidden width of ``estimation.hidden_widths`` is trained from
the same seed; the one with the lowest validation MSE is kept. Training is deterministic: a fixed
seed, a fixed number of CPU threads, full batches, and deterministic torch algorithms.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from ttrobot import __version__
from ttrobot.config import Config
from ttrobot.estimation.dataset import TARGET_NAMES, ResidualData, Split, load_residual_data, split_data
from ttrobot.estimation.model import Normaliser, ResidualMLP, r2_score
from ttrobot.physics.prior import FEATURE_NAMES
from ttrobot.rng import make_rng


@dataclass(frozen=True)
class TrainResult:
    """The kept network and how it was chosen."""

    model: ResidualMLP
    hidden_width: int
    widths: list[dict[str, Any]]
    """One entry per candidate width: validation MSE (normalised), MAE per target, training seconds."""
    train_rows: int
    val_rows: int
    seconds: float


def training_rows(data: ResidualData, idx: np.ndarray, cfg: Config) -> np.ndarray:
    """The positions of ``idx`` that are trained (or validated) on: all, or only the clean ones."""
    return idx if cfg.estimation.train_on_net_hits else idx[data.clean[idx]]


def fit_width(Xn: np.ndarray, Yn: np.ndarray, width: int, cfg: Config, seed: int) -> Any:
    """Train one network of hidden ``width`` on normalised ``Xn`` (n, f), ``Yn`` (n, o); returns the torch module."""
    import torch

    e = cfg.estimation
    torch.manual_seed(seed)
    net = torch.nn.Sequential(
        torch.nn.Linear(Xn.shape[1], width), torch.nn.ReLU(), torch.nn.Linear(width, Yn.shape[1]), torch.nn.Tanh()
    )
    X = torch.tensor(Xn, dtype=torch.float32)
    Y = torch.tensor(Yn, dtype=torch.float32)
    opt = torch.optim.LBFGS(
        net.parameters(), lr=e.learning_rate, max_iter=e.lbfgs_iterations, history_size=e.lbfgs_history,
        line_search_fn="strong_wolfe", tolerance_grad=0.0, tolerance_change=0.0,
    )

    def closure() -> Any:
        opt.zero_grad()
        loss = torch.mean((net(X) - Y) ** 2)  # Algorithm 1, line 10: MSE on the normalised residual
        loss.backward()
        return loss

    opt.step(closure)
    return net


def _weights(net: Any) -> list[np.ndarray]:
    """A trained ``Sequential(Linear, ReLU, Linear, Tanh)``'s weights and biases as float64 copies."""
    l1, l2 = net[0], net[2]
    return [x.detach().double().numpy() for x in (l1.weight, l1.bias, l2.weight, l2.bias)]


def torch_to_numpy(net: Any, norm: Normaliser) -> ResidualMLP:
    """The numpy twin of a trained ``Sequential(Linear, ReLU, Linear, Tanh)`` (float64 copies of its weights)."""
    w1, b1, w2, b2 = _weights(net)
    return ResidualMLP(w1, b1, w2, b2, norm)


def _fit_widths(ctx: tuple[np.ndarray, np.ndarray, Config, int], widths: list[int]) -> list[tuple[int, list[Any], float]]:
    """Train each of ``widths`` (a worker's task): the width, its layers' float64 weights and biases, the seconds."""
    import torch

    Xn, Yn, cfg, seed = ctx
    threads = torch.get_num_threads()
    torch.set_num_threads(cfg.estimation.train_threads)
    deterministic = torch.are_deterministic_algorithms_enabled()
    torch.use_deterministic_algorithms(True)
    out = []
    try:
        for width in widths:
            t0 = time.perf_counter()
            out.append((int(width), _weights(fit_width(Xn, Yn, width, cfg, seed)), time.perf_counter() - t0))
    finally:
        torch.set_num_threads(threads)
        torch.use_deterministic_algorithms(deterministic)
    return out


def train_residual(cfg: Config, data: ResidualData, split: Split, rng: np.random.Generator, *, log: Any = None,
                   workers: int = 1, backend: str = "local", ray_address: str | None = None) -> TrainResult:
    """Train every candidate width on the split's training rows; keep the best on validation.

    One draw from ``rng`` seeds torch (every width starts from the same seed). With ``workers`` > 1 the widths train
    in worker processes, the widest first (each on the same rows, seed and thread count: the same networks).
    """
    from ttrobot.data.parallel import run_tasks  # noqa: PLC0415

    seed = int(rng.integers(2**31 - 1))
    e = cfg.estimation
    tr = training_rows(data, split.train, cfg)
    va = training_rows(data, split.val, cfg)
    norm = Normaliser.fit(data.X[tr], data.Y[tr], e.output_margin, e.target_scale_floor)
    Xn_tr, Yn_tr = norm.x_to_n(data.X[tr]), norm.y_to_n(data.Y[tr])
    Xn_va, Yn_va = norm.x_to_n(data.X[va]), norm.y_to_n(data.Y[va])
    t_all = time.perf_counter()
    order = sorted(range(len(e.hidden_widths)), key=lambda k: -e.hidden_widths[k])  # the slowest first
    fitted = run_tasks(_fit_widths, (Xn_tr, Yn_tr, cfg, seed), [e.hidden_widths[k] for k in order], workers=workers,
                       description="widths", chunk=1, show_progress=False, backend=backend, ray_address=ray_address)
    by_k = {k: f for k, f in zip(order, fitted)}
    results: list[dict[str, Any]] = []
    best: tuple[float, int, ResidualMLP] | None = None
    for k in range(len(e.hidden_widths)):  # in the config's order, as they were chosen from
        width, (w1, b1, w2, b2), secs = by_k[k]
        model = ResidualMLP(w1, b1, w2, b2, norm)
        val_mse = float(np.mean((model.predict_n(Xn_va) - Yn_va) ** 2))
        mae = np.mean(np.abs(model.predict(data.X[va]) - data.Y[va]), axis=0)
        row = {"hidden_width": int(width), "val_mse_normalised": val_mse, "seconds": round(secs, 2),
               **{f"val_mae_{n}": float(m) for n, m in zip(TARGET_NAMES, mae)}}
        results.append(row)
        if log is not None:
            log(f"  width {width:4d}: val MSE {val_mse:.3e} (normalised), MAE y {mae[0] * 1e3:.3f} mm, "
                f"z {mae[1] * 1e3:.3f} mm, t {mae[2] * 1e3:.3f} ms  ({secs:.1f} s)")
        if best is None or val_mse < best[0]:
            best = (val_mse, int(width), model)
    assert best is not None  # hidden_widths is non-empty (validated by the config)
    return TrainResult(best[2], best[1], results, int(len(tr)), int(len(va)), time.perf_counter() - t_all)


def metrics(y_true: np.ndarray, y_pred: np.ndarray) -> dict[str, float]:
    """MSE, MAE and R^2 of each target column (names from :data:`TARGET_NAMES`)."""
    out: dict[str, float] = {}
    for j, name in enumerate(TARGET_NAMES[: y_true.shape[1]]):
        err = y_pred[:, j] - y_true[:, j]
        out[f"mse_{name}"] = float(np.mean(err**2))
        out[f"mae_{name}"] = float(np.mean(np.abs(err)))
        out[f"max_abs_{name}"] = float(np.max(np.abs(err)))
        out[f"r2_{name}"] = r2_score(y_true[:, j], y_pred[:, j])
    return out


def evaluate_test(model: ResidualMLP, data: ResidualData, split: Split) -> dict[str, Any]:
    """Metrics on every test throw, and on the clean ones (no net contact) apart."""
    te = split.test
    pred = model.predict(data.X[te])
    clean = data.clean[te]
    return {
        "all": {"throws": int(len(te)), **metrics(data.Y[te], pred)},
        "clean": {"throws": int(clean.sum()), **metrics(data.Y[te][clean], pred[clean])},
    }


def build_card(cfg: Config, data: ResidualData, split: Split, res: TrainResult, test: dict[str, Any], seed: int) -> dict[str, Any]:
    """The model card: what the model is, what it was made from and for, and how well it does."""
    e = cfg.estimation
    return {
        "model": "residual striking-point predictor (paper III-A): Linear -> ReLU -> Linear -> Tanh",
        "package_version": __version__,
        "world_hash": cfg.world_hash(),
        "conditions_hash": cfg.conditions_hash(),
        "conditions": cfg.conditions(),
        "config_hash": cfg.hash(),
        "inputs": list(FEATURE_NAMES),
        "outputs": list(TARGET_NAMES),
        "hidden_width": res.hidden_width,
        "width_search": res.widths,
        "training": {
            "seed": seed, "optimizer": "L-BFGS (full batch, strong Wolfe)", "iterations": e.lbfgs_iterations,
            "history": e.lbfgs_history, "loss": "MSE on normalised targets", "threads": e.train_threads,
            "train_on_net_hits": e.train_on_net_hits, "output_margin": e.output_margin, "seconds": round(res.seconds, 1),
        },
        "dataset": {
            "path": str(data.path), "rows": data.rows, "usable_rows": int(len(data.row_index)), "seed": data.seed,
            "excluded": data.excluded, "world_hash": data.world_hash,
        },
        "split": {**split.to_json(data), "train_rows_used": res.train_rows, "val_rows_used": res.val_rows},
        "metrics_test": test,
    }


def cli_train(args: argparse.Namespace, cfg: Config) -> int:
    data = load_residual_data(args.data, cfg)
    rng = make_rng(args.seed)
    split = split_data(len(data.row_index), cfg, rng)
    print(f"{data.path}: {data.rows} throws, {len(data.row_index)} usable ({data.excluded}); "
          f"split train {len(split.train)} / val {len(split.val)} / test {len(split.test)} (seed {args.seed})")
    from ttrobot.data.parallel import pool_options  # noqa: PLC0415

    res = train_residual(cfg, data, split, rng, log=print, **pool_options(args))
    test = evaluate_test(res.model, data, split)
    from ttrobot.models import RESIDUAL_DIR, created_utc, model_dir  # noqa: PLC0415

    out = model_dir(args, RESIDUAL_DIR)
    card = {**build_card(cfg, data, split, res, test, args.seed), "created_utc": created_utc()}
    res.model.save(out, card, {"world_hash": cfg.world_hash(), "hidden_width": str(res.hidden_width)})
    a = test["all"]
    print(f"kept hidden width {res.hidden_width}; trained in {res.seconds:.1f} s")
    print(f"test ({a['throws']} throws): MAE y {a['mae_delta_y_m'] * 1e3:.3f} mm, z {a['mae_delta_z_m'] * 1e3:.3f} mm, "
          f"t {a['mae_delta_t_s'] * 1e3:.3f} ms; R2 y {a['r2_delta_y_m']:.4g}, z {a['r2_delta_z_m']:.4f}, "
          f"t {a['r2_delta_t_s']:.4f}")
    print(f"wrote {out}/")
    return 0
