"""`ttrobot evaluate`: N complete episodes of the agent, in parallel workers, summarised (paper IV-E).

Every episode draws from its own seed (``throw_seeds(seed, N)``), so the summary is the same with
one worker or many, apart from the wall-clock timings.
"""

from __future__ import annotations

import argparse
import json
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ttrobot.config import Config, short_hash
from ttrobot.data.parallel import pool_options, run_tasks
from ttrobot.errors import InputError
from ttrobot.files import write_text
from ttrobot.rng import throw_seeds

TIMING_KEYS = ("estimate", "ik", "plan", "strike_velocity", "decision_total", "decision_total_cpu")


@dataclass(frozen=True)
class EvalContext:
    cfg: Config
    models_dir: Path
    use_residual: bool
    estimator: str | None = None
    """``paper`` or ``tracking``; None: the config's ``[agent] estimator``."""
    landing_rows: bool = False
    """Also record each episode's Fig. 6 row (``experiment landing``'s, under ``landing_row``), to be kept with
    ``--episodes-out`` for a Fig. 6 of the same episodes."""


_WORKER: dict[str, Any] = {}


def _worker_player(ctx: EvalContext) -> Any:
    """One world and one agent per process, built on first use (and rebuilt for another context)."""
    key = (ctx.cfg.hash(), str(ctx.models_dir), ctx.use_residual, ctx.estimator)
    if _WORKER.get("key") != key:
        from ttrobot.agent import Player  # noqa: PLC0415

        if "player" in _WORKER:
            _WORKER["player"].close()
        _WORKER["player"] = Player(ctx.cfg, ctx.models_dir, use_residual=ctx.use_residual, estimator=ctx.estimator)
        _WORKER["key"] = key
    return _WORKER["player"]


def _true_crossing(cfg: Config, seed: int) -> tuple[list[float] | None, str]:
    """Where the episode's ball crosses x = a with no arm in the way (a ball-only world per worker): the estimate's
    truth; and whether it is playable (:func:`ttrobot.sim.validation.unplayable_reason`: "" when it is)."""
    from ttrobot.rng import episode_streams  # noqa: PLC0415
    from ttrobot.sim.launcher import Launcher  # noqa: PLC0415
    from ttrobot.sim.throw import FlightTracker  # noqa: PLC0415
    from ttrobot.sim.validation import unplayable_reason  # noqa: PLC0415
    from ttrobot.sim.world import World  # noqa: PLC0415

    if _WORKER.get("ball_key") != cfg.hash():
        if "ball_world" in _WORKER:
            _WORKER["ball_world"].close()
        _WORKER["ball_world"] = World(cfg, with_arm=False)
        _WORKER["ball_key"] = cfg.hash()
    w = _WORKER["ball_world"]
    p0, v0, w0 = Launcher(cfg).sample(episode_streams(seed)[0])
    w.launch_ball(p0, v0, w0)
    n0 = len(w.contacts)
    tr = FlightTracker(cfg, 0.0, n0)
    done = tr.update(w)
    while tr.crossing is None and not done:
        w.step()
        done = tr.update(w)
    c = tr.crossing
    kinds = [e for e in w.contacts[n0:] if c is None or e.t_s - tr.t0 <= c.t_s + 1e-12]
    why = unplayable_reason([e.kind for e in kinds], [e.p_m for e in kinds if e.kind == "ball-table"],
                            None if c is None else c.p_m, cfg)
    return (None if c is None else [float(x) for x in c.p_m]), why


def flight_key(cfg: Config, seed: int) -> dict[str, Any]:
    """What the balls of run ``seed`` fly by with no arm in the way (:func:`_true_crossing`): every section of the
    config but the camera (the ball-only world, the launcher, the strike window and the table rules read it; the
    camera rows of ``experiment noise`` differ only there), and the seed."""
    d = {k: v for k, v in cfg.to_dict().items() if k != "camera"}
    return {"flight": short_hash(d, default=str),
            "seed": int(seed)}


Truth = tuple[list[float] | None, str]
"""A throw's true crossing with no arm (None: it never crossed) and why it is unplayable ("" when playable)."""


def _truth_batch(cfg: Config, seeds: Sequence[int]) -> list[Truth]:
    """The true crossings of one batch of throw seeds (a worker's task, in its ball-only world)."""
    return [_true_crossing(cfg, s) for s in seeds]


def true_crossings(cfg: Config, seeds: Sequence[int], *, workers: int = 1, backend: str = "local",
                   ray_address: str | None = None) -> list[Truth]:
    """Each throw's true crossing with no arm (:func:`_true_crossing`), over the workers."""
    return run_tasks(_truth_batch, cfg, list(seeds), workers=workers, description="true crossings", chunk=50,
                     show_progress=False, backend=backend, ray_address=ray_address)


def load_truths(paths: Sequence[Path], key: dict[str, Any], n: int) -> list[Truth] | None:
    """The first ``n`` true crossings kept in an ``--episodes-out`` file made with the same :func:`flight_key`, or None."""
    from ttrobot.experiments.episodes import read  # noqa: PLC0415

    for p in paths:
        got = read(p, lambda head: head.get("truth_key") == key, n)
        if got is not None:
            return [(e["crossing_no_arm_m"], e["unplayable_reason"] or "") for e in got]
    return None


def _episodes(ctxs: Sequence[EvalContext], batch: Sequence[tuple[int, int, int]]) -> list[dict[str, Any]]:
    """The episodes ``(context k, throw index, throw seed)`` of one batch (a worker's task); their truths apart."""
    out = []
    for k, i, s in batch:
        ctx = ctxs[k]
        player = _worker_player(ctx)
        if ctx.landing_rows:
            from ttrobot.experiments.landing import _ContactWatch, episode_row  # noqa: PLC0415

            watch = _ContactWatch()
            res = player.play(s, on_runner_step=watch)
            e = res.to_json()
            e["landing_row"] = episode_row(i, s, res, player.agent.hitting, watch)
        else:
            e = player.play(s).to_json()
        out.append(e)
    return out


def prepare(cfg: Config, models_dir: Path, *, use_residual: bool = True, estimator: str | None = None,
            landing_rows: bool = False) -> tuple[EvalContext, bool, list[str]]:
    """The context of an evaluation, whether it uses the residual, and the notes on its models' conditions; refuses a
    missing model here, with the message that says which command makes it, before any worker starts."""
    name = estimator or cfg.agent.estimator
    ctx = EvalContext(cfg, Path(models_dir), use_residual, name, landing_rows)
    from ttrobot.agent import build_estimator, check_models, model_condition_notes  # noqa: PLC0415
    from ttrobot.strike import aim, planner  # noqa: PLC0415

    need_residual = use_residual and (name == "paper" or cfg.agent.tracking_residual)
    check_models(cfg, ctx.models_dir, use_residual=need_residual)
    est = build_estimator(cfg, ctx.models_dir, name, use_residual=need_residual)  # refuses another physics, here
    notes = model_condition_notes(cfg, getattr(est, "card", {}), "residual") if need_residual else []
    strike_card = aim.read_card(ctx.models_dir / "aim") if cfg.strike.planner == "aim" else planner.read_card(ctx.models_dir / "strike")
    notes += model_condition_notes(cfg, strike_card, "strike")
    return ctx, need_residual, notes


def play_many(ctxs: Sequence[EvalContext], seed: int, throws: int, *, workers: int = 1, show_progress: bool = True,
              backend: str = "local", ray_address: str | None = None, description: str = "episodes",
              truth_from: Sequence[Path] | None = None) -> list[list[dict[str, Any]]]:
    """The throws ``throw_seeds(seed, throws)`` played under each context, all in one parallel map (no pool started
    and drained per context); each context's episodes in throw order.

    Each episode's ball is also flown with no arm for its true crossing and playability (``crossing_no_arm_m``,
    ``playable``, ``unplayable_reason``): once per throw for all the contexts that share a :func:`flight_key`, or read
    from a ``truth_from`` file (an ``--episodes-out`` file) made with that key.
    """
    seeds = throw_seeds(seed, throws)
    items = [(k, i, seeds[i]) for k in range(len(ctxs)) for i in range(throws)]
    flat = run_tasks(_episodes, list(ctxs), items, workers=workers, description=description, chunk=20,
                     show_progress=show_progress, backend=backend, ray_address=ray_address)
    truths: dict[str, list[Truth]] = {}
    for ctx in ctxs:
        key = flight_key(ctx.cfg, seed)
        if key["flight"] not in truths:
            got = load_truths(truth_from, key, throws) if truth_from else None
            truths[key["flight"]] = got if got is not None else true_crossings(
                ctx.cfg, [seeds[i] for i in range(throws)], workers=workers, backend=backend, ray_address=ray_address)
    out = []
    for k, ctx in enumerate(ctxs):
        episodes = flat[k * throws:(k + 1) * throws]
        for e, (crossing, why) in zip(episodes, truths[flight_key(ctx.cfg, seed)["flight"]]):
            e["crossing_no_arm_m"] = crossing
            e["playable"] = not why
            e["unplayable_reason"] = why or None
        out.append(episodes)
    return out


def episodes_key(ctx: EvalContext, need_residual: bool, seed: int) -> dict[str, Any]:
    """The key under which this context's episodes of run ``seed`` are kept (:mod:`ttrobot.experiments.episodes`)."""
    from ttrobot.experiments.episodes import play_key  # noqa: PLC0415

    return play_key(ctx.cfg, ctx.models_dir, estimator=str(ctx.estimator), use_residual=need_residual, seed=seed)


def run(cfg: Config, seed: int, throws: int, *, models_dir: Path, use_residual: bool = True, workers: int = 1,
        show_progress: bool = True, backend: str = "local", ray_address: str | None = None,
        estimator: str | None = None, episodes_out: Path | None = None,
        truth_from: Sequence[Path] | None = None) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """Play ``throws`` episodes; return the summary (the JSON of the issue) and every episode's record.

    ``episodes_out``: keep every episode's record there, with its Fig. 6 row (:mod:`ttrobot.experiments.episodes`).
    ``truth_from``: ``--episodes-out`` files; the true crossings of the same balls (:func:`flight_key`) are read from
    the first that holds them rather than flown again.
    """
    ctx, need_residual, notes = prepare(cfg, models_dir, use_residual=use_residual, estimator=estimator,
                                        landing_rows=episodes_out is not None)
    name = str(ctx.estimator)
    for n in notes:
        print(f"note: {n}")
    label = f"episodes ({name} estimator" + ("" if need_residual or name == "tracking" else ", physics prior only") + ")"
    (episodes,) = play_many([ctx], seed, throws, workers=workers, show_progress=show_progress, backend=backend,
                            ray_address=ray_address, description=label, truth_from=truth_from)
    if episodes_out is not None:
        from ttrobot.experiments.episodes import save  # noqa: PLC0415

        save(episodes_out, episodes_key(ctx, need_residual, seed), episodes, truth_key=flight_key(cfg, seed))
    summary = summarise(episodes)
    summary["estimator"] = name
    summary["residual"] = need_residual
    summary["condition_notes"] = notes
    return summary, episodes


def _pct(values: list[float]) -> dict[str, float | None]:
    if not values:
        return {"p50": None, "p99": None}
    a = np.asarray(values, float)
    return {"p50": float(np.percentile(a, 50)), "p99": float(np.percentile(a, 99))}


def _q(values: list[float], q: float) -> float | None:
    return float(np.percentile(values, q)) if values else None


def summarise(episodes: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The evaluation summary with exactly the keys of the issue."""
    n = len(episodes)
    # rates are over the playable throws (by the simulator's truth, DESIGN.md); refusing an unplayable ball is correct
    play = [e for e in episodes if e.get("playable", True)]
    n_play = len(play)
    unplayable = Counter(str(e.get("unplayable_reason")) for e in episodes if not e.get("playable", True))
    inter = sum(1 for e in play if e["intercepted"])
    ret = sum(1 for e in play if e["returned"])
    errs = [e["landing_error_m"] for e in episodes if e["landing_error_m"] is not None]
    failures = Counter(e["outcome"] for e in play if e["outcome"] != "returned")
    timing = {k: _pct([e["agent"]["timings_ms"][k] for e in episodes if e["agent"]["timings_ms"].get(k) is not None])
              for k in TIMING_KEYS}
    dec_err, fin_err, corr_ms, corr_cpu, n_corr = [], [], [], [], []
    for e in episodes:
        a, c = e["agent"], e.get("crossing_no_arm_m") or e.get("crossing_true_m")
        if c is not None and a.get("p_s_est_m") is not None:
            dec_err.append(float(np.linalg.norm(np.subtract(a["p_s_est_m"][1:], c[1:]))))
            final = a.get("p_s_final_m") or a["p_s_est_m"]
            fin_err.append(float(np.linalg.norm(np.subtract(final[1:], c[1:]))))
        corr_ms.extend(a.get("correction_ms", []))
        corr_cpu.extend(a.get("correction_cpu_ms", []))
        n_corr.append(int(a.get("corrections", 0)))
    timing_extra = {"correction": _pct(corr_ms), "correction_cpu": _pct(corr_cpu),
                    **{k: _pct([e["agent"]["timings_ms"][k] for e in episodes if e["agent"]["timings_ms"].get(k) is not None])
                       for k in ("aim_search", "strike_velocity_cpu")}}
    return {
        "throws": n,
        "hitting_point_error_m": {
            "at_decision": {"median": _q(dec_err, 50), "p95": _q(dec_err, 95)},
            "at_strike": {"median": _q(fin_err, 50), "p95": _q(fin_err, 95)},
        },
        "corrections_per_throw": float(np.mean(n_corr)) if n_corr else 0.0,
        "hands": dict(sorted(Counter(str(e["agent"].get("hand")) for e in play if e["agent"].get("hand")).items())),
        "returned_by_hand": dict(sorted(Counter(str(e["agent"].get("hand")) for e in play
                                                if e["agent"].get("hand") and e["returned"]).items())),
        "timing_ms_extra": timing_extra,
        "playable": n_play,
        "unplayable": dict(sorted(unplayable.items())),
        "intercepted": inter,
        "interception_rate": inter / n_play if n_play else 0.0,
        "returned": ret,
        "return_rate": ret / n_play if n_play else 0.0,
        # beside them, the rates over every throw (the unplayable ones count as not met)
        "all_throws": {"interception_rate": inter / n if n else 0.0, "return_rate": ret / n if n else 0.0},
        "landing_error_m": {
            "median": float(np.median(errs)) if errs else None,
            "p90": float(np.percentile(errs, 90)) if errs else None,
            "within_20cm": float(np.mean(np.asarray(errs) <= 0.20)) if errs else None,
        },
        "failures": dict(sorted(failures.items())),
        "timing_ms": timing,
        "collisions": sum(len(e["collisions"]) for e in episodes),
        "limit_violations": sum(int(e["limit_violations"]) for e in episodes),
    }


def summary_text(summary: dict[str, Any], *, title: str = "evaluation") -> str:
    from rich.console import Console  # noqa: PLC0415
    from rich.table import Table  # noqa: PLC0415

    t = Table(title=title, show_header=True)
    t.add_column("figure")
    t.add_column("value", justify="right")
    n = summary["throws"]
    t.add_row("throws", str(n))
    n_play = summary.get("playable", n)
    t.add_row("playable (by the simulator's truth; rates below are of these)", str(n_play))
    for reason, count in summary.get("unplayable", {}).items():
        t.add_row(f"  unplayable: {reason}", str(count))
    t.add_row("intercepted", f"{summary['intercepted']} ({100 * summary['interception_rate']:.1f}%)")
    t.add_row("returned to the opponent's half", f"{summary['returned']} ({100 * summary['return_rate']:.1f}%)")
    al = summary.get("all_throws")
    if al and n_play != n:
        t.add_row("  over all throws: intercepted / returned",
                  f"{100 * al['interception_rate']:.1f}% / {100 * al['return_rate']:.1f}%")
    le = summary["landing_error_m"]
    if le["median"] is not None:
        t.add_row("landing error median / p90", f"{100 * le['median']:.1f} / {100 * le['p90']:.1f} cm")
    hp = summary["hitting_point_error_m"]
    for k in ("at_decision", "at_strike"):
        if hp[k]["median"] is not None:
            t.add_row(f"hitting-point error {k.replace('_', ' ')} median / p95",
                      f"{1e3 * hp[k]['median']:.1f} / {1e3 * hp[k]['p95']:.1f} mm")
    for k, v in {**summary["timing_ms"], **summary.get("timing_ms_extra", {})}.items():
        if v["p50"] is not None:
            t.add_row(f"{k} p50 / p99", f"{v['p50']:.3f} / {v['p99']:.3f} ms")
    t.add_row("corrections per throw", f"{summary.get('corrections_per_throw', 0.0):.1f}")
    for hand, count in summary.get("hands", {}).items():
        t.add_row(f"{hand} (planned / returned)", f"{count} / {summary.get('returned_by_hand', {}).get(hand, 0)}")
    t.add_row("arm collisions", str(summary["collisions"]))
    t.add_row("limit violations", str(summary["limit_violations"]))
    for reason, count in summary["failures"].items():
        t.add_row(f"  not returned: {reason}", str(count))
    con = Console(width=100, record=True)
    with con.capture() as cap:
        con.print(t)
    return cap.get()


def cli(args: argparse.Namespace, cfg: Config) -> int:
    if getattr(args, "record", None) is not None:
        record_indices(str(args.record_episodes), args.throws)  # refuse bad indices before the run
    out = getattr(args, "episodes_out", None)
    summary, episodes = run(cfg, args.seed, args.throws, models_dir=args.models, use_residual=not args.no_residual,
                            estimator=args.estimator, episodes_out=out, truth_from=getattr(args, "truth_from", None),
                            **pool_options(args))
    if out is not None:
        print(f"wrote {out}")
    title = f"ttrobot evaluate --estimator {summary['estimator']}" + (" --no-residual" if args.no_residual else "")
    print(summary_text(summary, title=title))
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        write_text(args.json, json.dumps(summary, indent=2) + "\n")
        print(f"wrote {args.json}")
    if getattr(args, "record", None) is not None:
        for p in record(cfg, args, episodes):
            print(f"wrote {p}")
    return 0


def record_indices(text: str, throws: int) -> list[int]:
    """``--record-episodes`` (``0,3,7``) as indices into the run; InputError naming what is wrong."""
    try:
        idx = sorted({int(x) for x in text.split(",") if x.strip()})
    except ValueError:
        raise InputError(f"--record-episodes {text!r}: give episode indices separated by commas, e.g. 0,3,7") from None
    bad = [i for i in idx if not 0 <= i < throws]
    if bad or not idx:
        raise InputError(f"--record-episodes {text!r}: indices must lie in 0..{throws - 1} (the run has {throws} episodes)")
    return idx


def record(cfg: Config, args: argparse.Namespace, episodes: Sequence[dict[str, Any]]) -> list[Path]:
    """Play the chosen episodes again (same seeds: the same episodes) and write a Rerun recording of each."""
    from ttrobot.agent import Player  # noqa: PLC0415
    from ttrobot.experiments.recording import record_episode  # noqa: PLC0415

    idx = record_indices(str(getattr(args, "record_episodes", "0")), len(episodes))
    out_dir = Path(args.record)
    player = Player(cfg, Path(args.models), use_residual=not args.no_residual, estimator=args.estimator)
    written = []
    try:
        for i in idx:
            seed = int(episodes[i]["seed"])
            path = out_dir / f"episode_{i:04d}_seed{seed}.rrd"
            res = record_episode(player, seed, path)
            if res.outcome != episodes[i]["outcome"]:  # the same seed must replay the same episode
                raise InputError(f"episode {i} (seed {seed}) replayed as {res.outcome}, not {episodes[i]['outcome']}")
            written.append(path)
    finally:
        player.close()
    return written
