"""The residual dataset: its Parquet schema, reading it back, the prior's features and targets, and the split.

One place for what training (``estimation.train``) and Table I (``experiments.table1``) share, so
both see exactly the same rows in the same train / validation / test split. The collector
(``ttrobot.data.residual``) writes files with this schema.

Columns (one row per throw; SI units in every name):

* inputs, what the robot sees: the first two camera samples ``t0_s, p0_{x,y,z}_m`` and
  ``t1_s, p1_{x,y,z}_m``;
* labels, from the simulator, never inputs: ``crossed`` (the ball crossed x = a), where and when
  it did, ``ps_{x,y,z}_m`` and ``ts_s`` (from the launch), its velocity there ``vs_{x,y,z}_m_s``;
* ground truth for reference only: the launcher's ``true_p0_{x,y,z}_m`` and
  ``true_v0_{x,y,z}_m_s`` (the robot never knows them; eq. 1 estimates v0 from the samples);
* bookkeeping: ``throw``, ``throw_seed``, ``table_bounces`` and ``net_contacts`` (before the
  crossing), ``end_reason``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ttrobot.config import Config
from ttrobot.data.parquet import read_dataset
from ttrobot.errors import DataError
from ttrobot.physics.prior import FEATURE_NAMES, physics_prior, prior_features

KIND = "residual"
"""Value of the ``ttrobot.kind`` metadata key of a residual dataset."""

COLUMNS: dict[str, str] = {
    "throw": "index of the throw in the run",
    "throw_seed": "seed of this throw's generator (from ttrobot.rng.throw_seeds)",
    "t0_s": "input: time of the first camera sample, from the launch (s)",
    "p0_x_m": "input: first camera sample, x (m, world frame)",
    "p0_y_m": "input: first camera sample, y (m)",
    "p0_z_m": "input: first camera sample, z (m)",
    "t1_s": "input: time of the second camera sample, from the launch (s)",
    "p1_x_m": "input: second camera sample, x (m)",
    "p1_y_m": "input: second camera sample, y (m)",
    "p1_z_m": "input: second camera sample, z (m)",
    "crossed": "label: the ball crossed the striking plane x = a (rows without are not trained on)",
    "ps_x_m": "label: true crossing point on x = a, x (m; NaN if not crossed)",
    "ps_y_m": "label: true crossing point, y (m)",
    "ps_z_m": "label: true crossing point, z (m)",
    "ts_s": "label: true crossing time, from the launch (s)",
    "vs_x_m_s": "label: true ball velocity at the crossing, x (m/s)",
    "vs_y_m_s": "label: true ball velocity at the crossing, y (m/s)",
    "vs_z_m_s": "label: true ball velocity at the crossing, z (m/s)",
    "table_bounces": "label: ball-table contacts before the crossing (or the end)",
    "net_contacts": "label: ball-net contacts before the crossing (or the end); such throws are not trained on",
    "end_reason": "how the simulated flight ended (crossed_plane when it crossed)",
    "true_p0_x_m": "ground truth (reference only, never an input): launcher position, x (m)",
    "true_p0_y_m": "ground truth (reference only): launcher position, y (m)",
    "true_p0_z_m": "ground truth (reference only): launcher position, z (m)",
    "true_v0_x_m_s": "ground truth (reference only): launcher velocity, x (m/s)",
    "true_v0_y_m_s": "ground truth (reference only): launcher velocity, y (m/s)",
    "true_v0_z_m_s": "ground truth (reference only): launcher velocity, z (m/s)",
}

TARGET_NAMES: tuple[str, ...] = ("delta_y_m", "delta_z_m", "delta_t_s")
"""What the residual predictor outputs: p_s - p_k in y and z, and t_s - t_k (our addition)."""


@dataclass(frozen=True)
class ResidualData:
    """A residual dataset read back, with the prior worked out for every usable row."""

    path: Path
    rows: int
    """Rows in the file (every throw, usable or not)."""
    seed: int
    """The collection's run seed (file metadata)."""
    world_hash: str
    """``cfg.world_hash()`` of the config the throws were made with."""
    row_index: np.ndarray
    """Indices (into the file) of the usable rows: crossed, finite samples, prior defined; shape (n,)."""
    X: np.ndarray
    """Prior features (p0, v0, d, p_k) of the usable rows, shape (n, 10), :data:`FEATURE_NAMES` order."""
    Y: np.ndarray
    """Targets (delta_y, delta_z, delta_t) of the usable rows, shape (n, 3), :data:`TARGET_NAMES` order."""
    pk: np.ndarray
    """Prior crossing point, shape (n, 3)."""
    tk: np.ndarray
    """Prior crossing time from the first sample, shape (n,)."""
    ps: np.ndarray
    """True crossing point, shape (n, 3)."""
    ts: np.ndarray
    """True crossing time from the first sample, shape (n,)."""
    clean: np.ndarray
    """True where the ball touched no net before the crossing, shape (n,) bool: the flights the
    prior describes. Net hits are tested on but, by default, not trained on."""
    excluded: dict[str, int]
    """Rows left out, by reason."""


def load_residual_data(path: str | Path, cfg: Config) -> ResidualData:
    """Read a residual dataset and compute the prior's features and targets for its usable rows.

    Raises DataError when the file is missing, damaged, not a residual dataset, lacks columns, or
    was collected under another world config (its ``world_hash`` differs from ``cfg``'s).
    """
    table, meta = read_dataset(path, cfg, kind=KIND, what="residual dataset", columns=list(COLUMNS),
                               command="ttrobot collect residual")
    cols = {c: table.column(c).to_numpy(zero_copy_only=False) for c in COLUMNS if c != "end_reason"}
    n = table.num_rows
    s0 = np.stack([cols["p0_x_m"], cols["p0_y_m"], cols["p0_z_m"]], axis=1).astype(float)
    s1 = np.stack([cols["p1_x_m"], cols["p1_y_m"], cols["p1_z_m"]], axis=1).astype(float)
    t0, t1 = cols["t0_s"].astype(float), cols["t1_s"].astype(float)
    ps_all = np.stack([cols["ps_x_m"], cols["ps_y_m"], cols["ps_z_m"]], axis=1).astype(float)
    ts_all = cols["ts_s"].astype(float)
    crossed = cols["crossed"].astype(bool)
    net = cols["net_contacts"].astype(np.int64)
    sw = cfg.strike_window
    excluded = {"not_crossed": 0, "bad_samples": 0, "prior_undefined": 0}
    keep, feats, pks, tks = [], [], [], []
    for i in range(n):
        if not crossed[i] or not np.all(np.isfinite(ps_all[i])) or not np.isfinite(ts_all[i]):
            excluded["not_crossed"] += 1
            continue
        dt = t1[i] - t0[i]
        if not (np.all(np.isfinite(s0[i])) and np.all(np.isfinite(s1[i])) and np.isfinite(dt) and dt > 0.0):
            excluded["bad_samples"] += 1
            continue
        prior = physics_prior(
            s0[i], s1[i], float(dt), plane_x_m=sw.plane_x_m, gravity_m_s2=cfg.sim.gravity_m_s2,
            ball_radius_m=cfg.ball.radius_m, base_xyz_m=cfg.arm.base_xyz_m,
        )
        if prior is None:
            excluded["prior_undefined"] += 1
            continue
        keep.append(i)
        feats.append(prior_features(prior))
        pks.append(prior.pk_m)
        tks.append(prior.tk_s)
    idx = np.asarray(keep, dtype=np.int64)
    X = np.asarray(feats, dtype=float).reshape(-1, len(FEATURE_NAMES))
    pk = np.asarray(pks, dtype=float).reshape(-1, 3)
    tk = np.asarray(tks, dtype=float)
    ps = ps_all[idx]
    ts = ts_all[idx] - t0[idx]
    Y = np.stack([ps[:, 1] - pk[:, 1], ps[:, 2] - pk[:, 2], ts - tk], axis=1) if len(idx) else np.zeros((0, 3))
    try:
        seed = int(meta.get("ttrobot.seed", "-1"))
    except ValueError:
        seed = -1
    return ResidualData(Path(path), n, seed, meta["ttrobot.world_hash"], idx, X, Y, pk, tk, ps, ts, net[idx] == 0, excluded)


@dataclass(frozen=True)
class Split:
    """Positions (into a :class:`ResidualData`'s usable rows) of the train, validation and test sets."""

    train: np.ndarray
    val: np.ndarray
    test: np.ndarray

    def to_json(self, data: ResidualData) -> dict[str, Any]:
        """Sizes, and a hash of the file rows of the test set (to check that two runs tested on the same throws)."""
        return {
            "train": int(len(self.train)), "val": int(len(self.val)), "test": int(len(self.test)),
            "test_rows_sha256": _rows_hash(data.row_index[self.test]),
        }


def _rows_hash(rows: np.ndarray) -> str:
    import hashlib

    return hashlib.sha256(json.dumps([int(r) for r in rows]).encode()).hexdigest()[:16]


def split_data(n: int, cfg: Config, rng: np.random.Generator) -> Split:
    """A random split of ``n`` usable rows: ``cfg.estimation.test_throws`` for testing, then
    ``val_fraction`` of the rest for validation (hidden width, stopping), the remainder for training.

    Draws one permutation from ``rng``: training and Table I both call it first on
    ``make_rng(seed)``, so the same seed gives them the same split. Raises DataError when there are
    too few rows to hold the test set and a training set.
    """
    e = cfg.estimation
    n_test = e.test_throws
    n_rest = n - n_test
    n_val = int(round(e.val_fraction * n_rest))
    if n_rest - n_val < 10 or n_val < 1:
        raise DataError(
            f"only {n} usable throws: need more than test_throws = {n_test} plus a validation and training set; "
            "collect more throws (--throws) or lower estimation.test_throws in the config"
        )
    perm = rng.permutation(n)
    return Split(np.sort(perm[n_val + n_test:]), np.sort(perm[n_test:n_test + n_val]), np.sort(perm[:n_test]))
