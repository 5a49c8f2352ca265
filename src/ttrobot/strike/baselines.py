"""The regressors of the paper's Table II (decision tree, KNN, SVR, random forests) and their per-output metrics."""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any

import numpy as np

from ttrobot.config import Config


def random_forest(n_estimators: int, seed: int, min_samples_leaf: int = 1) -> Any:
    """scikit-learn's RandomForestRegressor with ``n_estimators`` trees, its defaults otherwise (but the leaf size)."""
    from sklearn.ensemble import RandomForestRegressor

    return RandomForestRegressor(n_estimators=n_estimators, min_samples_leaf=min_samples_leaf, random_state=seed, n_jobs=1)


def table2_models(cfg: Config, seed: int) -> list[tuple[str, Callable[[], Any]]]:
    """``(name, factory)`` of every model of Table II, in the paper's row order.

    KNN and SVR see standardised inputs (their distances would otherwise be ruled by the inputs
    with the largest units); SVR fits one RBF machine per output. Trees need no scaling. The forests
    use ``[strike] min_samples_leaf`` like the shipped planner (the RF-160 row *is* the planner).
    """
    from sklearn.multioutput import MultiOutputRegressor
    from sklearn.neighbors import KNeighborsRegressor
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler
    from sklearn.svm import SVR
    from sklearn.tree import DecisionTreeRegressor

    leaf = cfg.strike.min_samples_leaf
    models: list[tuple[str, Callable[[], Any]]] = [
        ("Decision Tree", lambda: DecisionTreeRegressor(random_state=seed)),
        ("KNN", lambda: make_pipeline(StandardScaler(), KNeighborsRegressor())),
        ("SVR", lambda: make_pipeline(StandardScaler(), MultiOutputRegressor(SVR()))),
    ]
    for n in (20, 40, 80, 160):
        models.append((f"Random Forest ({n} estimators)", functools.partial(random_forest, n, seed, leaf)))
    return models


def per_output_metrics(Y_true: np.ndarray, Y_pred: np.ndarray) -> dict[str, list[float]]:
    """R^2, MAE and MSE of each output column: ``{"r2": [...], "mae": [...], "mse": [...]}``."""
    from sklearn.metrics import mean_absolute_error, mean_squared_error, r2_score

    k = Y_true.shape[1]
    return {
        "r2": [float(r2_score(Y_true[:, i], Y_pred[:, i])) for i in range(k)],
        "mae": [float(mean_absolute_error(Y_true[:, i], Y_pred[:, i])) for i in range(k)],
        "mse": [float(mean_squared_error(Y_true[:, i], Y_pred[:, i])) for i in range(k)],
    }


def split_indices(n: int, test_fraction: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """A random train/test split of ``n`` rows (the same for every model of a run)."""
    from ttrobot.rng import make_rng

    perm = make_rng(seed).permutation(n)
    n_test = max(1, int(round(test_fraction * n)))
    return np.sort(perm[n_test:]), np.sort(perm[:n_test])
