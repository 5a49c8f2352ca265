"""`ttrobot reproduce`: the whole paper from nothing — data, models, Tables I-II, Figs. 5-8, evaluation, report.md.

Each step is one of the package's own commands, run in order with its output under ``--out``;
a step whose output is complete (a ``.done.json`` beside it records the arguments it ran with and
the config's hash) is skipped on the next run unless ``--force``, its arguments changed, the config
changed (another hash), or a step whose output it reads was run again. ``make run`` is
:func:`main_job`: the same with smaller sizes, printing the headline figures.
"""

from __future__ import annotations

import argparse
import importlib
import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ttrobot import __version__
from ttrobot.config import Config
from ttrobot.files import write_bytes, write_text

PAPER: dict[str, Any] = {
    "interception_rate": 0.985,
    "ablation": "the physics prior alone 'consistently failed to intercept the incoming balls'",
    "residual_inference_ms": 4.3,
    "strike_inference_ms": 4.2,
}


@dataclass(frozen=True)
class Sizes:
    """How big each step is. ``throws`` is the evaluation's; the rest follow from it unless given."""

    throws: int
    residual_throws: int
    strike_throws: int
    planner_targets: int
    planner_executions: int
    landing_throws: int
    timing_calls: int
    noise_throws: int = 40
    """Throws per estimator and camera noise level (``experiment noise``: 2 x 5 rows)."""
    landing_forest_throws: int = 0
    """Fig. 6 again with the paper's forest aiming (the new planner's baseline); 0: not run (the quick mode)."""
    whole_table_strike_throws: int = 0
    """Strikes of the whole-table data (the default models/strike and models/aim); 0: as ``strike_throws``."""
    planner_budget_targets: int = 0
    """Fig. 5's budget mode plans to the first this many targets (0: all ``planner_targets``). Each of its runs waits
    out the whole time limit (50 ms: 4 planners x 100 targets = 20 s of a worker) and it measures success within the
    limit and path length, not a time distribution (the first mode's p99 needs the 1000): 100 runs put an exact 95%
    interval of [96.4%, 100%] around a 100 of 100 and +-10 points around 50%. (With 200, the last full run: every
    optimising planner 200 of 200, and every planner's simplified path the same straight motion on each target in
    both modes, so the second hundred bought a narrower interval around the same 100%.)"""

    def __post_init__(self) -> None:
        if self.whole_table_strike_throws <= 0:
            object.__setattr__(self, "whole_table_strike_throws", self.strike_throws)

    @staticmethod
    def for_throws(throws: int, *, quick: bool = False) -> Sizes:
        if quick:
            return Sizes(throws, residual_throws=3000, strike_throws=600, planner_targets=20, planner_executions=10,
                         landing_throws=min(throws, 80), timing_calls=2000, noise_throws=10,
                         whole_table_strike_throws=400)  # quick: make run stays within ~5 min from a fresh clone
        return Sizes(throws, residual_throws=12000, strike_throws=2000, planner_targets=1000, planner_executions=200,
                     landing_throws=throws, timing_calls=10000, noise_throws=max(40, min(100, throws // 5)),
                     landing_forest_throws=max(100, throws // 2), planner_budget_targets=100)


@dataclass
class Step:
    """One command of the reproduction: its argv (as typed after ``ttrobot``) and the output it makes."""

    name: str
    argv: list[str]
    output: Path
    seconds: float | None = None
    cpu_seconds: float | None = None
    """CPU time of this process and of the worker processes it ended during the step (user + system)."""
    skipped: bool = False
    made_s: float | None = None
    """A skipped step: the wall time it took when it was made (from its marker)."""
    made_cpu_s: float | None = None
    needs: list[str] = field(default_factory=list)
    """Names of the earlier steps whose output this one reads (found from its argv by :func:`build_steps`)."""
    also: list[Path] = field(default_factory=list)
    """Other files it makes that later steps may read (an evaluation's episodes)."""
    start_s: float | None = None
    """When it started and ended, in seconds from the run's start (the steps of a graph run side by side)."""
    end_s: float | None = None


def strike_point_source(cfg: Config) -> str:
    """Where the strike data's p_s comes from: the paper's two-sample estimator in a world where it places the arm
    (no lift, a noise-free camera: the paper's), else the tracking estimator the robot plays with (in ``lab.toml``
    the two samples put p_s 5-30 cm off, and the strike data would learn from strikes that missed)."""
    from ttrobot.physics.forces import BallAero  # noqa: PLC0415

    two_samples_work = BallAero.from_config(cfg).k_lift == 0.0 and cfg.camera.noise_std_m == 0.0 and \
        cfg.camera.outlier_probability == 0.0
    return "estimator" if two_samples_work else "tracking"


NOISE_FREE_CAMERA = "config_noise_free_camera.toml"
"""The config with a noise-free camera (the paper's [camera]: no noise, latency, drops, outliers), for issue 11's aim."""


def noise_free_camera_toml(text: str, cfg: Config) -> str:
    """``text`` (a config file) with its ``[camera]`` section replaced by a noise-free camera at the same rate."""
    import re  # noqa: PLC0415

    lo, hi = cfg.camera.outlier_distance_m
    block = ("[camera]\n# noise-free (written by ttrobot reproduce for the noise-free evaluation; only this section differs)\n"
             f"rate_hz = {cfg.camera.rate_hz!r}\nnoise_std_m = 0.0\nlatency_s = 0.0\ndrop_probability = 0.0\n"
             f"outlier_probability = 0.0\noutlier_distance_m = [{lo!r}, {hi!r}]\nclock_jitter_s = 0.0\n\n")
    new, n = re.subn(r"(?ms)^\[camera\]\s*$.*?(?=^\[)", block, text)
    if n != 1:
        raise ValueError("the config has no [camera] section followed by another section")
    return new


def build_steps(out: Path, sizes: Sizes, workers: int, config: Path | None, *, models: Path = Path("models"),
                backend: str = "local", ray_address: str | None = None, strike_point: str = "estimator",
                noise_free: Path | None = None) -> list[Step]:
    """The commands of the reproduction; models go to ``models`` (the one models location every command reads).

    ``strike_point``: the strike data's source (:func:`strike_point_source`). ``noise_free``: a config file with a
    noise-free camera: the tracking estimator is evaluated under it too (the lab world's issue-11 aim).
    """
    d, m, ev = out / "data", Path(models), out / "evaluation"
    mp = m / "paper"  # the paper's figures' models: made and used with the paper's narrow launcher
    w = ["--workers", str(workers)]
    if backend != "local":
        w += ["--backend", backend] + ([] if ray_address is None else ["--ray-address", ray_address])
    nar = ["--launcher", "ranges"]  # every paper figure is made with the paper's narrow launcher (issue 13)
    # the whole table's strikes: p_s from the simulator's truth where the strike planner needs only v0 and p_s (the
    # paper's two-sample estimator is trained on the narrow launcher's balls); in a world with lift, the tracking
    # estimator's, whose incoming velocity and spin at the plane the aim planner's spin features are (never the truth)
    wt_point = "tracking" if strike_point == "tracking" else "truth"
    truth = ["--truth-from", str(ev / "residual.episodes.jsonl")]
    steps = [
        Step("collect residual data", ["collect", "residual", "--throws", str(sizes.residual_throws), "--seed", "0",
                                       "--out", str(d / "residual.parquet"), "--resume", *w, *nar], d / "residual.parquet"),
        Step("train residual predictor", ["train", "residual", "--data", str(d / "residual.parquet"),
                                          "--out", str(mp / "residual"), *w, *nar], mp / "residual"),
        Step("Table I", ["experiment", "table1", "--data", str(d / "residual.parquet"), "--out", str(out / "table1"),
                         "--model", str(mp / "residual"), *nar], out / "table1"),
        Step("Fig. 5 planners", ["experiment", "planners", "--targets", str(sizes.planner_targets), "--out", str(out / "fig5"),
                                 "--executions", str(sizes.planner_executions),
                                 *(["--budget-targets", str(sizes.planner_budget_targets)]
                                   if 0 < sizes.planner_budget_targets < sizes.planner_targets else []), *w, *nar],
             out / "fig5"),
        Step("collect strike data", ["collect", "strike", "--throws", str(sizes.strike_throws), "--seed", "1",
                                     "--out", str(d / "strike.parquet"), "--strike-point", strike_point,
                                     "--estimator", str(mp / "residual"), "--resume", *w, *nar], d / "strike.parquet"),
        Step("train strike planner", ["train", "strike", "--data", str(d / "strike.parquet"), "--out", str(mp / "strike"),
                                      *nar], mp / "strike"),
        Step("train aim planner", ["train", "aim", "--data", str(d / "strike.parquet"), "--out", str(mp / "aim"), *nar],
             mp / "aim"),
        Step("Table II", ["experiment", "table2", "--data", str(d / "strike.parquet"), "--out", str(out / "table2"),
                          "--aim-model", str(mp / "aim"), *nar], out / "table2"),
        Step("Fig. 7 paddle speed", ["experiment", "fig7", "--out", str(out / "fig7"), "--seed", "3", "--models", str(mp),
                                     *nar], out / "fig7"),
        Step("Fig. 8 inference times", ["experiment", "timing", "--out", str(out / "fig8"), "--models", str(mp),
                                        "--calls", str(sizes.timing_calls), *nar], out / "fig8"),
        # the paper's figures with the paper's estimator; the robot's own (tracking) beside them
        # the two evaluations keep their episodes: Fig. 6 and the noise rows at σ = 0 are the same episodes (the same
        # agent, models, config and throw seeds), read rather than played again
        Step("evaluate with the residual", ["evaluate", "--throws", str(sizes.throws), "--seed", "7", "--models", str(mp),
                                            "--estimator", "paper", "--json", str(ev / "residual.json"),
                                            "--episodes-out", str(ev / "residual.episodes.jsonl"), *w, *nar],
             ev / "residual.json", also=[ev / "residual.episodes.jsonl"]),
        # the three narrow evaluations and the noise rows fly the same balls: their true crossings (each ball flown
        # with no arm) are the first evaluation's, read from its episodes
        Step("evaluate, physics prior only", ["evaluate", "--throws", str(sizes.throws), "--seed", "7", "--no-residual",
                                              "--estimator", "paper", "--models", str(mp),
                                              "--json", str(ev / "prior_only.json"), *truth, *w, *nar],
             ev / "prior_only.json"),
        Step("evaluate, tracking estimator", ["evaluate", "--throws", str(sizes.throws), "--seed", "7", "--models", str(mp),
                                              "--estimator", "tracking", "--json", str(ev / "tracking.json"),
                                              "--episodes-out", str(ev / "tracking.episodes.jsonl"), *truth, *w, *nar],
             ev / "tracking.json", also=[ev / "tracking.episodes.jsonl"]),
        Step("Fig. 6 landing", ["experiment", "landing", "--throws", str(sizes.landing_throws), "--out", str(out / "fig6"),
                                "--seed", "7", "--models", str(mp), "--episodes-from", str(ev / "tracking.episodes.jsonl"), *w, *nar],
             out / "fig6"),
        *([Step("Fig. 6 landing, the paper's forest", ["experiment", "landing", "--throws", str(sizes.landing_forest_throws),
                                                        "--out", str(out / "fig6_forest"), "--seed", "7", "--models", str(mp),
                                                        "--strike-planner", "forest", *w, *nar], out / "fig6_forest")]
          if sizes.landing_forest_throws > 0 else []),
        Step("camera noise", ["experiment", "noise", "--throws", str(sizes.noise_throws), "--seed", "7", "--models", str(mp),
                              "--out", str(out / "noise"), "--episodes-from", str(ev / "residual.episodes.jsonl"),
                              str(ev / "tracking.episodes.jsonl"), *truth, *w, *nar], out / "noise"),
        # the whole table (issue 13), the default launcher: strikes over the whole window, both hands, into models/strike
        # and models/aim (what evaluate and demo read by default)
        Step("collect strike data, whole table", ["collect", "strike", "--throws", str(sizes.whole_table_strike_throws),
                                                  "--seed", "11",
                                                  "--out", str(d / "strike_whole_table.parquet"), "--strike-point", wt_point,
                                                  "--resume", *w, "--launcher", "whole_table"],
             d / "strike_whole_table.parquet"),
        Step("train strike planner, whole table", ["train", "strike", "--data", str(d / "strike_whole_table.parquet"),
                                                   "--out", str(m / "strike"), "--launcher", "whole_table"], m / "strike"),
        # one aim planner for both launchers: the whole table's strikes and the narrow launcher's, learnt as one (the
        # physics prior under it carries what the two share), so models/aim serves `--launcher ranges` too
        Step("train aim planner, whole table", ["train", "aim", "--data", str(d / "strike_whole_table.parquet"),
                                                str(d / "strike.parquet"), "--out", str(m / "aim"), "--launcher", "whole_table"],
             m / "aim"),
        Step("evaluate, whole table", ["evaluate", "--throws", str(sizes.throws), "--seed", "7", "--models", str(m),
                                       "--estimator", "tracking", "--json", str(ev / "whole_table.json"), *w,
                                       "--launcher", "whole_table"], ev / "whole_table.json"),
    ]
    if config is not None:
        for s in steps:
            s.argv += ["--config", str(config)]
    if noise_free is not None:
        at = next(i for i, s in enumerate(steps) if s.name == "evaluate, tracking estimator") + 1
        steps.insert(at, Step(
            "evaluate, tracking estimator, noise-free camera",
            ["evaluate", "--throws", str(sizes.throws), "--seed", "7", "--models", str(mp), "--estimator", "tracking",
             "--json", str(ev / "tracking_noise_free.json"), *truth, *w, *nar, "--config", str(noise_free)],
            ev / "tracking_noise_free.json"))
    for i, s in enumerate(steps):
        paths = [Path(a) for a in s.argv]
        # an argument that is an earlier step's output, or a folder holding it (``--models m``)
        s.needs = [e.name for e in steps[:i]
                   if any(p == o or p in o.parents for p in paths for o in (e.output, *e.also))]
    return steps


def _marker(step: Step) -> Path:
    base = step.output if step.output.suffix == "" else step.output.parent
    return base / f".done-{step.output.name}.json"


def _step_config(step: Step, cfg: Config) -> tuple[argparse.Namespace, Config]:
    """The step's parsed arguments and the config it runs under (its own ``--config``, e.g. the noise-free camera's)."""
    from ttrobot.cli import build_parser  # noqa: PLC0415

    args = build_parser().parse_args(step.argv)
    if getattr(args, "config", None) is not None:
        from ttrobot.config import load_config  # noqa: PLC0415

        cfg = load_config(args.config)
    return args, cfg


def is_done(step: Step, cfg: Config, force: bool) -> bool:
    """Whether ``step`` is finished already: its marker records the same argv and the config hash it runs under, and
    its output exists (then ``step.skipped`` and the times it took when made are set)."""
    _, cfg = _step_config(step, cfg)
    marker = _marker(step)
    if force or not marker.is_file() or not step.output.exists():
        return False
    try:
        done = json.loads(marker.read_text())
        if done.get("argv") == step.argv and done.get("config_hash") == cfg.hash():
            step.skipped = True
            step.made_s, step.made_cpu_s = done.get("seconds"), done.get("cpu_seconds")
            return True
    except (json.JSONDecodeError, OSError, AttributeError):
        pass
    return False


def run_step(step: Step, cfg: Config, force: bool) -> None:
    """Run one step through the CLI's own parser and handler (so every default is the command's own).

    Skipped when its marker records the same argv and the same config hash and its output exists (:func:`is_done`).
    """
    from ttrobot.errors import TTRobotError  # noqa: PLC0415

    if is_done(step, cfg, force):
        return
    args, cfg = _step_config(step, cfg)  # a step with a config of its own (the noise-free camera's) runs under it
    marker = _marker(step)
    module, func = args.target.split(":")
    handler = getattr(importlib.import_module(module), func)
    t0, c0 = time.perf_counter(), cpu_time()
    from ttrobot.config import with_launcher  # noqa: PLC0415

    code = int(handler(args, with_launcher(cfg, getattr(args, "launcher", None))) or 0)  # the step's --launcher
    step.seconds, step.cpu_seconds = time.perf_counter() - t0, cpu_time() - c0
    if code != 0:
        raise TTRobotError(f"step '{step.name}' (ttrobot {' '.join(step.argv)}) exited with code {code}; see its output above")
    marker.parent.mkdir(parents=True, exist_ok=True)
    write_text(marker, json.dumps({"argv": step.argv, "config_hash": cfg.hash(), "seconds": step.seconds,
                                   "cpu_seconds": step.cpu_seconds}, indent=2) + "\n")


def cpu_time() -> float:
    """User + system CPU time of this process and of its ended (waited-for) children, in s."""
    import resource  # noqa: PLC0415

    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def run(cfg: Config, out: Path, sizes: Sizes, *, workers: int, config_path: Path | None, force: bool,
        models: Path = Path("models"), backend: str = "local", ray_address: str | None = None,
        beside: Path | None = None) -> dict[str, Any]:
    out.mkdir(parents=True, exist_ok=True)
    from ttrobot.config import DEFAULT_CONFIG_PATH  # noqa: PLC0415

    src_text = Path(config_path or DEFAULT_CONFIG_PATH).read_bytes()
    write_bytes(out / "config.toml", src_text)
    write_text(out / "config.resolved.json", json.dumps(cfg.to_dict(), indent=2) + "\n")
    noise_free = None
    cam = cfg.camera
    if cam.noise_std_m or cam.latency_s or cam.drop_probability or cam.outlier_probability or cam.clock_jitter_s:
        noise_free = out / NOISE_FREE_CAMERA
        write_text(noise_free, noise_free_camera_toml(src_text.decode(), cfg))
    steps = build_steps(out, sizes, workers, config_path, models=models, backend=backend, ray_address=ray_address,
                        strike_point=strike_point_source(cfg), noise_free=noise_free)
    t0, c0 = time.perf_counter(), cpu_time()
    load0 = _load_average()
    side_by_side = backend == "local" and workers >= 2
    if side_by_side:  # the dependency graph, two one-process steps (or one two-worker step) at a time
        from ttrobot.experiments.schedule import run_graph  # noqa: PLC0415

        run_graph(steps, cfg, slots=workers, force=force, logs=out / "logs")
    else:
        ran: set[str] = set()
        with _backend_session(backend, workers, ray_address):
            for i, s in enumerate(steps, 1):
                print(f"\n[{i}/{len(steps)}] {s.name}", flush=True)
                # a step whose input was just made again is made again too, whatever its marker says
                s.start_s = time.perf_counter() - t0
                run_step(s, cfg, force or any(n in ran for n in s.needs))
                s.end_s = time.perf_counter() - t0
                if not s.skipped:
                    ran.add(s.name)
                print(f"    {'done before, skipped' if s.skipped else f'{s.seconds:.1f} s (CPU {s.cpu_seconds:.1f} s)'}",
                      flush=True)
    total, total_cpu = time.perf_counter() - t0, cpu_time() - c0
    from ttrobot.experiments.schedule import critical_path_s  # noqa: PLC0415

    crit, chain = critical_path_s(steps)
    info = {"total_s": total, "total_cpu_s": total_cpu, "load_average": {"start": load0, "end": _load_average()},
            "side_by_side": side_by_side, "critical_path_s": crit, "critical_path": chain,
            "steps": [{"name": s.name, "seconds": s.seconds, "cpu_seconds": s.cpu_seconds, "skipped": s.skipped,
                       "start_s": s.start_s, "end_s": s.end_s, "needs": s.needs,
                       **({"made_s": s.made_s, "made_cpu_s": s.made_cpu_s} if s.skipped else {})} for s in steps],
            "sizes": sizes.__dict__, "workers": workers, "models": str(models), "version": __version__,
            "config_hash": cfg.hash()}
    write_text(out / "run.json", json.dumps(info, indent=2) + "\n")
    write_report(out, cfg, info, beside=beside)
    return info


def _load_average() -> list[float] | None:
    """The machine's 1, 5 and 15 min load averages (what else ran beside the reproduction), or None where unknown."""
    import os  # noqa: PLC0415

    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:
        return None


def _backend_session(backend: str, workers: int, ray_address: str | None) -> Any:
    """With ``--backend ray``, one Ray for every step (rather than one started per step)."""
    if backend != "ray":
        import contextlib  # noqa: PLC0415

        return contextlib.nullcontext()
    from ttrobot.data.ray_backend import session  # noqa: PLC0415

    return session(workers, ray_address)


def _read_json(p: Path) -> Any:
    try:
        return json.loads(p.read_text())
    except (OSError, json.JSONDecodeError):
        return None


def _mm(x: float | None) -> str:
    return "n/a" if x is None else f"{1e3 * x:.1f} mm"


def _section(out: Path, folder: str, title: str, lines: list[str]) -> None:
    d = out / folder
    lines.append(f"\n## {title}\n")
    if not d.is_dir():
        lines.append("_not produced_\n")
        return
    for md in sorted(d.glob("*.md")):
        lines.append(md.read_text().strip() + "\n")
    for png in sorted(d.glob("*.png")):
        lines.append(f"![{png.stem}]({folder}/{png.name})\n")
    csvs = ", ".join(f"[{c.name}]({folder}/{c.name})" for c in sorted(d.glob("*.csv")))
    if csvs:
        lines.append(f"Data: {csvs}\n")


def _figures(out: Path) -> dict[str, str]:
    """The headline figures of one results folder, as printable strings by name (missing ones absent)."""
    f: dict[str, str] = {}

    def pct(x: Any) -> str:
        return "—" if x is None else f"{100 * x:.1f}%"

    for key, name in (("residual", "paper's estimator + residual"), ("prior_only", "physics prior only"),
                      ("tracking", "tracking estimator"), ("tracking_noise_free", "tracking estimator, noise-free camera")):
        d = _read_json(out / "evaluation" / f"{key}.json")
        if not d:
            continue
        f[f"interception, {name}"] = pct(d.get("interception_rate"))
        f[f"return, {name}"] = pct(d.get("return_rate"))
        le = d.get("landing_error_m", {})
        if le.get("median") is not None:
            f[f"landing error median / p90, {name}"] = f"{100 * le['median']:.1f} / {100 * le['p90']:.1f} cm"
        hp = d.get("hitting_point_error_m", {}).get("at_strike", {})
        if hp.get("median") is not None:
            f[f"hitting-point error at the strike median, {name}"] = _mm(hp["median"])
        t = d.get("timing_ms", {}).get("decision_total", {})
        if t.get("p99") is not None:
            f[f"decision p50 / p99 (wall), {name}"] = f"{t['p50']:.2f} / {t['p99']:.2f} ms"
        c = d.get("timing_ms_extra", {}).get("correction", {})
        if c.get("p99") is not None:
            f[f"correction p50 / p99 (wall), {name}"] = f"{c['p50']:.2f} / {c['p99']:.2f} ms"
        f[f"collisions / limit violations, {name}"] = f"{d.get('collisions')} / {d.get('limit_violations')}"
    t1 = _read_json(out / "table1" / "table1.json")
    if t1:
        for r in t1.get("rows", []):
            if str(r.get("model", "")).startswith(("Residual MLP", "Physics prior")):
                f[f"Table I MAE y / z, {r['model'].split(' (')[0]}"] = f"{_mm(r.get('mae_y'))} / {_mm(r.get('mae_z'))}"
    t2 = _read_json(out / "table2" / "table2.json")
    if t2 and t2.get("rows"):
        rows = t2["rows"]
        r = next((x for x in rows if "160" in str(x.get("model"))), rows[-1])  # the paper's RF-160, not a baseline
        f[f"Table II R² roll / pitch, {r['model']}"] = " / ".join(f"{x:.2f}" for x in r["r2"][:2])
    f6 = _read_json(out / "fig6" / "landing_summary.json")
    if f6 and f6.get("landing_error_median_m") is not None:
        f["Fig. 6 landing error median"] = f"{100 * f6['landing_error_median_m']:.1f} cm"
    return f


def beside_section(out: Path, other: Path) -> list[str]:
    """This run's headline figures beside another results folder's (e.g. the paper world's beside the lab's)."""
    mine, theirs = _figures(out), _figures(other)
    other_cfg = _read_json(other / "run.json") or {}
    lines = [f"\n## Beside `{other}`\n",
             f"This run (config hash `{(_read_json(out / 'run.json') or {}).get('config_hash', '?')}`) and `{other}` "
             f"(config hash `{other_cfg.get('config_hash', '?')}`), figure by figure; — where one run did not make it.\n",
             f"| figure | this run | {other} |", "|---|---|---|"]
    for k in list(mine) + [k for k in theirs if k not in mine]:
        lines.append(f"| {k} | {mine.get(k, '—')} | {theirs.get(k, '—')} |")
    return lines


def write_report(out: Path, cfg: Config, info: dict[str, Any], beside: Path | None = None) -> Path:
    lines = ["# ttrobot: reproduction of *Learning to Strike for Robotic Table Tennis*\n",
             f"ttrobot {__version__}; config hash `{cfg.hash()}` (resolved config: `config.resolved.json`, "
             f"source: `config.toml`); {info['workers']} worker(s); total {info['total_s'] / 60:.1f} min.\n"]
    ev = _read_json(out / "evaluation" / "residual.json")
    pr = _read_json(out / "evaluation" / "prior_only.json")
    lines.append("\n## Complete system (paper IV-E; the paper's narrow launcher, `--launcher ranges`)\n")
    if ev:
        lines.append("| figure | ours | ours, physics prior only | paper |\n|---|---|---|---|")

        def f(d: Any, key: str, pct: bool = True) -> str:
            if not d:
                return "—"
            v = d[key]
            return f"{100 * v:.1f}%" if pct else str(v)

        lines.append(f"| throws | {ev['throws']} | {pr['throws'] if pr else '—'} | 1000 |")
        lines.append(f"| interception rate | {f(ev, 'interception_rate')} | {f(pr, 'interception_rate')} | "
                     f"{100 * PAPER['interception_rate']:.1f}% ({PAPER['ablation']}) |")
        lines.append(f"| return rate (landed on the opponent's half) | {f(ev, 'return_rate')} | {f(pr, 'return_rate')} | "
                     "shown only as Fig. 6 |")
        le = ev["landing_error_m"]
        if le["median"] is not None:
            lines.append(f"| landing error median / p90 | {100 * le['median']:.1f} / {100 * le['p90']:.1f} cm | — | — |")
        for k, v in ev["timing_ms"].items():
            if v["p50"] is not None:
                paper = {"estimate": f"{PAPER['residual_inference_ms']} ms median",
                         "strike_velocity": f"{PAPER['strike_inference_ms']} ms median"}.get(k, "—")
                lines.append(f"| {k} p50 / p99 | {v['p50']:.3f} / {v['p99']:.3f} ms | — | {paper} |")
        lines.append(f"| arm collisions | {ev['collisions']} | {pr['collisions'] if pr else '—'} | — |")
        lines.append(f"| limit violations | {ev['limit_violations']} | {pr['limit_violations'] if pr else '—'} | — |")
        lines.append(f"\nWhy balls were not returned (with the residual): `{json.dumps(ev['failures'])}`; "
                     f"physics prior only: `{json.dumps(pr['failures']) if pr else '—'}`.\n")
        tr = _read_json(out / "evaluation" / "tracking.json")
        if tr:
            hp = tr["hitting_point_error_m"]["at_strike"]
            lines.append("The robot's own estimator (`--estimator tracking`, issue 12: every camera sample fitted, the "
                         "target corrected while the arm moves), same throws: "
                         f"interception {100 * tr['interception_rate']:.1f}%, return {100 * tr['return_rate']:.1f}%, "
                         f"hitting-point error at the strike median {_mm(hp['median'])}, "
                         f"{tr['corrections_per_throw']:.1f} corrections per throw, "
                         f"{tr['collisions']} collisions, {tr['limit_violations']} limit violations.\n")
        nf = _read_json(out / "evaluation" / "tracking_noise_free.json")
        if nf:
            lines.append("The tracking estimator with a noise-free camera (`" + NOISE_FREE_CAMERA + "`: only [camera] differs), "
                         f"same throws: interception {100 * nf['interception_rate']:.1f}%, return "
                         f"{100 * nf['return_rate']:.1f}%, {nf['collisions']} collisions, "
                         f"{nf['limit_violations']} limit violations.\n")
    else:
        lines.append("_evaluation not produced_\n")
    wt = _read_json(out / "evaluation" / "whole_table.json")
    lines.append("\n## The whole table (issue 13): the default launcher, forehand and backhand\n")
    if wt:
        le = wt["landing_error_m"]
        lines.append(f"{wt['throws']} throws of the whole-table launcher (`evaluate --launcher whole_table`, tracking "
                     f"estimator, the strike planner of the whole-table strikes); **{wt['playable']} playable** by the "
                     f"simulator's truth (unplayable: `{json.dumps(wt['unplayable'])}`). Of the playable: interception "
                     f"**{100 * wt['interception_rate']:.1f}%**, return **{100 * wt['return_rate']:.1f}%** (aims: 99%, 97%)"
                     + (f", landing error median / p90 {100 * le['median']:.1f} / {100 * le['p90']:.1f} cm"
                        if le["median"] is not None else "")
                     + f"; {wt['collisions']} collisions, {wt['limit_violations']} limit violations; "
                     f"hands: `{json.dumps(wt.get('hands', {}))}`. Not returned: `{json.dumps(wt['failures'])}`.\n")
    else:
        lines.append("_not produced_\n")
    if beside is not None:
        lines += beside_section(out, beside)
    _section(out, "noise", "Camera noise: paper vs tracking estimator (issue 12)", lines)
    _section(out, "table1", "Table I: striking point estimation", lines)
    _section(out, "fig5", "Fig. 5: planning times", lines)
    _section(out, "table2", "Table II: striking velocity planner", lines)
    _section(out, "fig6", "Fig. 6: landing targets and landings", lines)
    _section(out, "fig6_forest", "Fig. 6 with the paper's forest aiming (baseline of the aim planner)", lines)
    _section(out, "fig7", "Fig. 7: paddle speed over one episode", lines)
    _section(out, "fig8", "Fig. 8: inference times", lines)
    f8 = _read_json(out / "fig8" / "fig8_summary.json")
    if f8:
        lines.append("| model | p50 | p99 | paper median |\n|---|---|---|---|")
        for n, s in f8.items():
            paper = "— (not in the paper's figure)" if s["paper_median_ms"] is None else f"{s['paper_median_ms']} ms"
            lines.append(f"| {n} | {s['p50_ms'] * 1e3:.1f} µs | {s['p99_ms'] * 1e3:.1f} µs | {paper} |")
    la = info.get("load_average") or {}
    lines.append("\n## Steps\n")
    if la.get("start") and la.get("end"):
        lines.append(f"Load average (1 / 5 / 15 min) at the start {' / '.join(map(str, la['start']))}, at the end "
                     f"{' / '.join(map(str, la['end']))}; CPU: this process and its workers, user + system.\n")
    if info.get("side_by_side"):
        lines.append(f"The steps ran as their dependency graph, side by side where their inputs allowed: at most "
                     f"{info['workers']} worker slots busy at once (a step with `--workers k` takes k, any other step one), so "
                     "a step's wall time may overlap another's; start and end are seconds from the run's start.\n")
    if info.get("total_cpu_s") is not None:
        crit = info.get("critical_path_s")
        lines.append(f"All steps: {info['total_s']:.1f} s of wall time, {info['total_cpu_s']:.1f} s of CPU"
                     + ("" if crit is None else f"; the longest chain of steps that wait for each other (the critical "
                        f"path, the wall time with unlimited cores) {crit:.1f} s: {' → '.join(info.get('critical_path', []))}")
                     + ".\n")
    lines.append("| step | start s | end s | wall s | CPU s |\n|---|---|---|---|---|")

    def at(x: Any) -> str:
        return "" if x is None else f"{x:.1f}"

    for s in info["steps"]:
        if s["skipped"]:
            made = s.get("made_s")
            lines.append(f"| {s['name']} | | | skipped (done before" + ("" if made is None else f", in {made:.1f} s") + ") | "
                         + ("" if s.get("made_cpu_s") is None else f"({s['made_cpu_s']:.1f})") + " |")
        else:
            lines.append(f"| {s['name']} | {at(s.get('start_s'))} | {at(s.get('end_s'))} | {at(s['seconds'])} | "
                         f"{at(s.get('cpu_seconds'))} |")
    p = out / "report.md"
    write_text(p, "\n".join(lines) + "\n")
    return p


def headline(out: Path) -> str:
    ev = _read_json(out / "evaluation" / "residual.json")
    pr = _read_json(out / "evaluation" / "prior_only.json")
    if not ev:
        return "no evaluation found"
    le = ev["landing_error_m"]
    s = [f"interception {100 * ev['interception_rate']:.1f}% (paper {100 * PAPER['interception_rate']:.1f}%), "
         f"return {100 * ev['return_rate']:.1f}%"]
    if le["median"] is not None:
        s.append(f"landing error median {100 * le['median']:.1f} cm, p90 {100 * le['p90']:.1f} cm")
    if pr:
        s.append(f"physics prior only: interception {100 * pr['interception_rate']:.1f}%")
    dt = ev["timing_ms"]["decision_total"]
    if dt["p50"] is not None:
        cpu = ev["timing_ms"].get("decision_total_cpu", {})
        on_cpu = f" (CPU time p50 {cpu['p50']:.2f} ms, p99 {cpu['p99']:.2f} ms)" if cpu.get("p50") is not None else ""
        s.append(f"decision latency p50 {dt['p50']:.2f} ms, p99 {dt['p99']:.2f} ms{on_cpu}")
    s.append(f"arm collisions {ev['collisions']}, limit violations {ev['limit_violations']}")
    wt = _read_json(out / "evaluation" / "whole_table.json")
    if wt:
        s.append(f"whole table (the default launcher, both hands): {wt['playable']} of {wt['throws']} playable; of them "
                 f"interception {100 * wt['interception_rate']:.1f}%, return {100 * wt['return_rate']:.1f}%, "
                 f"{wt['collisions']} collisions, {wt['limit_violations']} limit violations")
    return "\n".join("  " + x for x in s)


def _where(args: argparse.Namespace) -> dict[str, Any]:
    return {"models": Path(getattr(args, "models", "models")), "backend": getattr(args, "backend", "local"),
            "ray_address": getattr(args, "ray_address", None)}


def cli(args: argparse.Namespace, cfg: Config) -> int:
    info = run(cfg, Path(args.out), Sizes.for_throws(args.throws), workers=args.workers, config_path=args.config,
               force=args.force, beside=getattr(args, "beside", None), **_where(args))
    print(f"\nreproduction finished in {info['total_s'] / 60:.1f} min")
    print(headline(Path(args.out)))
    print(f"report: {Path(args.out) / 'report.md'}")
    return 0


def main_job(args: argparse.Namespace, cfg: Config) -> int:
    """`make run`: a short reproduction (a few minutes on two cores) and its headline results."""
    info = run(cfg, Path(args.out), Sizes.for_throws(args.throws, quick=True), workers=args.workers,
               config_path=args.config, force=False, beside=getattr(args, "beside", None), **_where(args))
    print(f"\nshort reproduction ({args.throws} evaluation throws) finished in {info['total_s'] / 60:.1f} min")
    print(headline(Path(args.out)))
    print(f"report: {Path(args.out) / 'report.md'}  (the full one: ttrobot reproduce --throws 1000)")
    print(f"models: {Path(getattr(args, 'models', 'models'))}/ (every command reads them from there; `ttrobot models` lists them)")
    return 0
