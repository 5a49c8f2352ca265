"""The strike data set and `ttrobot collect strike`: its schema (one Parquet row per random strike) and its collection.

A strike is :func:`ttrobot.episode.strike_episode` with the random striker of
:mod:`ttrobot.strike.striker`: random wrist velocities and, for all but a
``[strike] aim_base_share`` of the throws (which keep the paper's fixed θ_d, for the paper's forest),
a random orientation offset (yaw, tilt) of the paddle from the base pre-strike rotation. Where the
ball landed is the episode's one definition (:meth:`ttrobot.episode.EpisodeRunner.landing_point`).
Throws run in fixed batches of ``[strike] collect_batch_throws``, each in a fresh world, and every
throw draws from its own seed: the file is the same with any number of workers, and after ``--resume``.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ttrobot.config import Config
from ttrobot.data.collection import CollectionSpec, collect_to_parquet, column_counts
from ttrobot.data.parallel import available_cores
from ttrobot.data.parquet import dataset_schema, read_dataset, write_table  # noqa: F401  (callers write tables through here)
from ttrobot.errors import DataError
from ttrobot.strike.features import strike_hash
from ttrobot.strike.striker import (
    StrikeOutcome,
    StrikePointSource,
    offset_bounds,
    omega_bounds,
    random_offset_rule,
    random_omega_rule,
    resolve_source,
    strike_streams,
)

KIND = "ttrobot-strike-2"
_NAN = float("nan")


COLUMNS: dict[str, str] = {
    "throw": "index of the throw in the run",
    "throw_seed": "seed of the throw's generator",
    "status": "ok | no_estimate | unreachable | no_strike",
    **{f"t{k}_s": f"time of camera sample {k} after the launch (s)" for k in (0, 1)},
    **{f"p{k}_{a}_m": f"camera sample {k}, {a} (m)" for k in (0, 1) for a in "xyz"},
    **{f"v0_{a}_m_s": f"robot's v0 from the two samples (eq. 1), {a} (m/s)" for a in "xyz"},
    **{f"ps_{a}_m": f"striking point p_s the robot used, {a} (m)" for a in "xyz"},
    "ts_s": "predicted plane crossing time t_s the robot used (s after launch)",
    **{f"ps_true_{a}_m": f"simulator's true plane crossing, {a} (m; NaN when not computed)" for a in "xyz"},
    "ts_true_s": "simulator's true crossing time (s; NaN when not computed)",
    **{f"q_ready_j{i + 1}_rad": f"contact-ready pose, joint {i + 1} (rad)" for i in range(6)},
    **{f"omega_req{j}_rad_s": f"requested J{j} velocity (rad/s)" for j in (4, 5, 6)},
    **{f"omega{j}_rad_s": f"commanded J{j} velocity after the range check (rad/s): the planner's target" for j in (4, 5, 6)},
    "omega_limited": "the range check reduced a commanded velocity",
    "aim_yaw_rad": "the paddle's yaw offset from the base pre-strike rotation (rad; 0 for the paper's fixed pose)",
    "aim_tilt_rad": "the paddle's tilt offset about its handle from the base pre-strike rotation (rad)",
    "contact": "the ball met the paddle",
    "t_contact_s": "first ball-paddle contact (s after launch)",
    "contact_minus_ts_s": "t_contact - t_s (s)",
    **{f"qd{j}_contact_rad_s": f"measured J{j} velocity at contact (rad/s)" for j in (4, 5, 6)},
    "paddle_speed_contact_m_s": "blade centre speed at contact (m/s)",
    "paddle_contacts": "number of ball-paddle contacts",
    "landing_kind": "table | off_table | none",
    "pL_x_m": "landing point p_L, x (m): first table contact after the paddle, or z = r crossing off the table",
    "pL_y_m": "landing point p_L, y (m)",
    "t_landing_s": "time of the landing (s after launch)",
    "net": "the ball touched the net after the paddle",
    "z_net_m": "height of the ball's centre as it crossed the net's front plane after the paddle (m; NaN if it never did)",
    "off_table": "the ball fell past the table",
    "on_opponent_half": "first table contact after the paddle on the opponent's half",
    "end_reason": "why the episode ended",
    "violations": "joint limit violations during the episode (ArmHandle.violations)",
    "guard_tripped": "the hitting controller's range guard braked a joint early",
    **{f"max_abs_q{j}_rad": f"largest |q_{j}| during the episode (rad)" for j in (5, 6)},
    "hand": "forehand | backhand: the pre-strike pose (planning/hands.py); a backhand's omega and aim offset are the "
            "mirror of a forehand's",
    **{f"vs_{a}_m_s": f"the estimator's incoming velocity at the plane, {a} (m/s; NaN where p_s's source gives none)"
       for a in "xyz"},
    **{f"ws_{a}_rad_s": f"the estimator's spin at the plane, {a} (rad/s, world frame; the spin EKF's; NaN where p_s's "
                        "source gives none)" for a in "xyz"},
    "contact_advance_s": "where the blade waited (strike.aim_prior.blade_point): NaN at p_s (the paper's), else where the "
                         "ball meets its face this long (s) before t_s",
}
OPTIONAL_COLUMNS: tuple[str, ...] = tuple(f"{k}_{a}_{u}" for k, u in (("vs", "m_s"), ("ws", "rad_s")) for a in "xyz") + \
    ("contact_advance_s",)
"""Columns added after data sets were first collected: a file without them reads them as NaN (not estimated)."""


def outcome_row(index: int, seed: int, o: StrikeOutcome) -> dict[str, Any]:
    """One Parquet row (see :data:`COLUMNS`) for episode ``o``."""
    row: dict[str, Any] = {"throw": index, "throw_seed": seed, "status": o.status}
    for k in (0, 1):
        s = o.samples[k] if len(o.samples) > k else None
        row[f"t{k}_s"] = float(s.t_s) if s is not None else _NAN
        for a, x in zip("xyz", s.p_m if s is not None else (_NAN,) * 3):
            row[f"p{k}_{a}_m"] = float(x)
    for a, i in zip("xyz", range(3)):
        row[f"v0_{a}_m_s"] = float(o.v0_est_m_s[i])
        row[f"ps_{a}_m"] = float(o.p_s_est_m[i])
        row[f"ps_true_{a}_m"] = float(o.p_s_true_m[i])
    row["ts_s"], row["ts_true_s"] = float(o.t_s_est_s), float(o.t_s_true_s)
    for i in range(6):
        row[f"q_ready_j{i + 1}_rad"] = float(o.q_ready_rad[i])
    for i, j in enumerate((4, 5, 6)):
        row[f"omega_req{j}_rad_s"] = float(o.omega_requested_rad_s[i])
        row[f"omega{j}_rad_s"] = float(o.omega_cmd_rad_s[i])
        row[f"qd{j}_contact_rad_s"] = float(o.qd_contact_rad_s[3 + i])
    row["omega_limited"] = bool(o.omega_limited.any())
    row["aim_yaw_rad"], row["aim_tilt_rad"] = float(o.aim_offset_rad[0]), float(o.aim_offset_rad[1])
    row["contact"] = o.contact
    row["t_contact_s"] = float(o.t_contact_s)
    row["contact_minus_ts_s"] = float(o.t_contact_s - o.t_s_est_s)
    row["paddle_speed_contact_m_s"] = o.paddle_speed_contact_m_s
    row["paddle_contacts"] = o.paddle_contacts
    row["landing_kind"] = o.landing_kind
    row["pL_x_m"], row["pL_y_m"] = float(o.p_landing_m[0]), float(o.p_landing_m[1])
    row["t_landing_s"] = float(o.t_landing_s)
    row["net"] = o.net
    row["z_net_m"] = float(o.z_net_m)
    row["off_table"] = o.landing_kind == "off_table"
    row["on_opponent_half"] = o.on_opponent_half
    row["end_reason"] = o.end_reason
    row["violations"] = o.violations
    row["guard_tripped"] = o.guard_tripped
    row["max_abs_q5_rad"], row["max_abs_q6_rad"] = float(o.max_abs_q_rad[4]), float(o.max_abs_q_rad[5])
    row["hand"] = str(o.hand)
    for a, i in zip("xyz", range(3)):
        row[f"vs_{a}_m_s"], row[f"ws_{a}_rad_s"] = float(o.v_s_est_m_s[i]), float(o.w_s_est_rad_s[i])
    row["contact_advance_s"] = float(o.contact_advance_s)
    return row


_INT = ("throw", "throw_seed", "paddle_contacts", "violations")
_BOOL = ("omega_limited", "contact", "net", "off_table", "on_opponent_half", "guard_tripped")
_STR = ("status", "landing_kind", "end_reason", "hand")


@dataclass(frozen=True)
class CollectJob:
    """What every worker needs: the config and where p_s comes from."""

    cfg: Config
    source_choice: str
    models_dir: Path


def collect_batch(job: CollectJob, batch: Sequence[tuple[int, int]]) -> list[dict[str, Any]]:
    """Random strikes ``(index, seed)`` of one batch in a fresh world (runs in a worker process)."""
    from ttrobot.episode import strike_episode
    from ttrobot.planning.contact_ready import ContactReadyPlanner
    from ttrobot.sim.world import World

    cfg = job.cfg
    source = resolve_source(job.source_choice, job.models_dir, cfg)
    crp = ContactReadyPlanner(cfg)
    rows = []
    with World(cfg, with_arm=True) as world:
        for i, s in batch:
            rng_action = strike_streams(s)[2]
            base = bool(rng_action.random() < cfg.strike.aim_base_share)
            o = strike_episode(cfg, world, s, random_omega_rule(cfg, rng_action), source, contact_ready=crp,
                               choose_offset=random_offset_rule(cfg, rng_action, base=base))
            rows.append(outcome_row(i, s, o))
    return rows


def spec(cfg: Config, throws: int, seed: int, out: Path, source: StrikePointSource) -> CollectionSpec:
    """What ``ttrobot collect strike`` writes for these arguments (p_s from ``source``)."""
    return CollectionSpec(out=Path(out), schema=strike_schema(cfg, seed=seed, throws=throws, source=source),
                          throws=throws, seed=seed, batch_throws=cfg.strike.collect_batch_throws,
                          command="ttrobot collect strike")


def collect_file(cfg: Config, throws: int, seed: int, out: Path, *, workers: int = 1, source: str = "auto",
                 models_dir: Path = Path("models/residual"), resume: bool = False, show_progress: bool = True,
                 backend: str = "local", ray_address: str | None = None) -> None:
    """``throws`` random strikes of run ``seed`` into the Parquet file ``out``, streamed and resumable."""
    resolved = resolve_source(source, models_dir, cfg)  # fail here, not in a worker
    job = CollectJob(cfg, resolved.name, models_dir)
    s = spec(cfg, throws, seed, out, resolved)

    def interrupted(done: int, total: int) -> None:
        print(f"interrupted: {done} of {total} strikes are kept in {s.partial}; continue by running the same "
              f"`ttrobot collect strike` again with --resume", file=sys.stderr)

    collect_to_parquet(s, collect_batch, job, workers=workers, resume=resume, description="strike throws",
                       show_progress=show_progress, on_interrupt=interrupted, backend=backend, ray_address=ray_address)


def collect(cfg: Config, throws: int, seed: int, *, workers: int = 1, source: str = "auto",
            models_dir: Path = Path("models/residual"), show_progress: bool = True,
            backend: str = "local", ray_address: str | None = None) -> Any:
    """``throws`` random strikes for run ``seed`` as a pyarrow Table (the file :func:`collect_file` writes, read back)."""
    import pyarrow.parquet as pq

    with tempfile.TemporaryDirectory(prefix="ttrobot_collect_") as d:
        out = Path(d) / "strike.parquet"
        collect_file(cfg, throws, seed, out, workers=workers, source=source, models_dir=models_dir,
                     show_progress=show_progress, backend=backend, ray_address=ray_address)
        return pq.read_table(str(out))


def _types() -> dict[str, Any]:
    import pyarrow as pa

    def typ(c: str) -> Any:
        return pa.int64() if c in _INT else pa.bool_() if c in _BOOL else pa.string() if c in _STR else pa.float64()

    return {c: typ(c) for c in COLUMNS}


def _extra(cfg: Config, source: StrikePointSource) -> dict[str, str]:
    lo, hi = omega_bounds(cfg)
    olo, ohi = offset_bounds(cfg)
    return {
        "ttrobot.aim_sampling": json.dumps({"base_share": cfg.strike.aim_base_share, "low_rad": olo.tolist(),
                                            "high_rad": ohi.tolist()}),
        "ttrobot.strike_point_source": source.name,
        "ttrobot.strike_point_detail": source.detail,
        "ttrobot.omega_sampling": json.dumps({"mode": cfg.strike.omega_sampling, "low_rad_s": lo.tolist(), "high_rad_s": hi.tolist()}),
        "ttrobot.strike_hash": strike_hash(cfg),
    }


def strike_schema(cfg: Config, *, seed: int, throws: int, source: StrikePointSource) -> Any:
    """The strike data set's pyarrow schema with its metadata (config, seed, p_s source)."""
    return dataset_schema(_types(), COLUMNS, cfg, kind=KIND, seed=seed, throws=throws, extra=_extra(cfg, source))


def strike_table(cfg: Config, rows: list[dict[str, Any]], *, seed: int, throws: int, source: StrikePointSource) -> Any:
    """Rows (see :data:`COLUMNS`) as a pyarrow Table with the data set's metadata (config, seed, p_s source)."""
    import pyarrow as pa

    return pa.Table.from_pylist(rows, schema=strike_schema(cfg, seed=seed, throws=throws, source=source))


def read_strike_data(path: Path, cfg: Config) -> tuple[Any, dict[str, str]]:
    """Read a strike data set as a pandas-free dict of numpy columns plus its metadata.

    Raises DataError when the file is missing, is not a strike data set, lacks columns, or was
    collected in another world config.
    """
    table, meta = read_dataset(path, cfg, kind=KIND, what="strike data set",
                               columns=[c for c in COLUMNS if c not in OPTIONAL_COLUMNS], command="ttrobot collect strike")
    if meta.get("ttrobot.strike_hash") != strike_hash(cfg):
        raise DataError(
            f"{path} was collected with other hitting-controller or pre-strike settings (strike hash "
            f"{meta.get('ttrobot.strike_hash')}, this config's is {strike_hash(cfg)}); collect it again with this config"
        )
    cols = {c: table.column(c).to_numpy(zero_copy_only=False) for c in table.column_names}
    for c in OPTIONAL_COLUMNS:
        cols.setdefault(c, np.full(table.num_rows, np.nan))
    return cols, meta


def cli_collect(args: argparse.Namespace, cfg: Config) -> int:
    out = Path(args.out)
    source = getattr(args, "strike_point", "auto")
    est = getattr(args, "estimator", None)
    models_dir = Path(est) if est is not None else Path(getattr(args, "models", "models")) / "residual"
    t0 = time.perf_counter()
    from ttrobot.data.parallel import pool_options  # noqa: PLC0415

    collect_file(cfg, args.throws, args.seed, out, source=source, models_dir=models_dir,
                 resume=getattr(args, "resume", False), **pool_options(args))
    wall = time.perf_counter() - t0
    import pyarrow.parquet as pq

    meta = {k.decode(): v.decode() for k, v in (pq.read_schema(str(out)).metadata or {}).items()}
    contact, kind, opp = column_counts(out, "contact"), column_counts(out, "landing_kind"), column_counts(out, "on_opponent_half")
    n = sum(contact.values())
    print(f"wrote {out}: {n} strikes (seed {args.seed}), p_s from {meta['ttrobot.strike_point_source']}")
    print(f"  paddle contact {contact.get(True, 0) / n:.1%}, landed on the table {kind.get('table', 0) / n:.1%}, "
          f"on the opponent's half {opp.get(True, 0) / n:.1%}")
    print(f"collection: {wall:.1f} s with {min(args.workers, available_cores())} worker(s), {n / wall:.1f} strikes/s")
    return 0
