"""`ttrobot …`: parses the command line, loads the config, calls one function; no logic of its own.

Each command names its implementation as ``"module:function"``, imported only when that command
runs (torch, OMPL and scikit-learn load only where used). A function takes ``(args, cfg)`` and
returns the exit code. Errors the package raises on purpose (:class:`TTRobotError`) print one
line saying what is wrong and what to do, and exit with code 2. Output paths are checked for
writability while the arguments are parsed, before any work. SIGTERM stops a command as Ctrl-C
does (exit 143; Ctrl-C 130).
"""

from __future__ import annotations

import argparse
import importlib
import signal
import sys
import threading
from collections.abc import Callable, Sequence
from pathlib import Path

from ttrobot.errors import TTRobotError
from ttrobot.files import check_output_dir, check_output_file

Handler = Callable[[argparse.Namespace, object], int]


def _positive_int(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"{n} must be at least 1")
    return n


def _seed(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"seed {text!r} is not a whole number") from None
    if n < 0:
        raise argparse.ArgumentTypeError(f"seed {n} must be non-negative")
    return n


def _out_file(suffix: str | None = None) -> Callable[[str], Path]:
    """An argparse type: a file path that can be written (checked now, before any work)."""

    def parse(text: str) -> Path:
        try:
            return check_output_file(text, flag="", suffix=suffix)
        except TTRobotError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    return parse


def _out_dir(text: str) -> Path:
    """An argparse type: a folder that can be written (checked now, before any work)."""
    try:
        return check_output_dir(text, flag="")
    except TTRobotError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _in_dir(text: str) -> Path:
    """An argparse type: an existing folder to read (e.g. another run's results)."""
    p = Path(text)
    if not p.is_dir():
        raise argparse.ArgumentTypeError(f"{text!r} is not a folder (give a results folder, e.g. results/paper)")
    return p


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread like Ctrl-C, so every command stops and cleans up the same way."""


def _on_sigterm(signum: int, _frame: object) -> None:
    raise Terminated(signum)


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", type=Path, default=None, help="TOML config (default: the packaged configs/paper.toml)")
    p.add_argument("--launcher", choices=("whole_table", "ranges"), default=None,
                   help="override the config's [launcher] mode: whole_table (every ball playable over the whole strike "
                        "window) or ranges (the paper's narrow launcher, which the paper's figures use)")


def _models(p: argparse.ArgumentParser, help_: str = "folder of the trained models (default: models/, where make run, "
             "reproduce and train put them)") -> None:
    p.add_argument("--models", type=Path, default=Path("models"), help=help_)


def _pool(p: argparse.ArgumentParser, help_: str = "parallel worker processes", default: int = 1) -> None:
    p.add_argument("--workers", type=_positive_int, default=default, help=help_)
    p.add_argument("--backend", choices=("local", "ray"), default="local",
                   help="local: a process pool on this machine; ray: Ray tasks (a local Ray, or the cluster at --ray-address)")
    p.add_argument("--ray-address", default=None, metavar="ADDR",
                   help="Ray cluster to join (e.g. auto, or ray://head:10001); without it --backend ray starts a local Ray")


def _cmd(sub: argparse._SubParsersAction, name: str, target: str, help_: str) -> argparse.ArgumentParser:  # type: ignore[type-arg]
    p = sub.add_parser(name, help=help_, description=help_)
    _common(p)
    p.set_defaults(target=target)
    return p


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="ttrobot", description="Robotic table tennis: the paper's system in PyBullet.")
    from ttrobot import __version__

    parser.add_argument("--version", action="version", version=f"ttrobot {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    p = _cmd(sub, "throw", "ttrobot.experiments.throw:cli", "throw one ball with the arm idle and report what it did")
    p.add_argument("--seed", type=_seed, default=0)
    p.add_argument("--gui", action="store_true", help="open PyBullet's window (real time)")
    p.add_argument("--json", type=_out_file(), default=None, help="also write the summary as JSON")

    p = _cmd(sub, "run", "ttrobot.experiments.reproduce:main_job", "the main job: a short reproduction with headline results")
    p.add_argument("--throws", type=_positive_int, default=300)
    p.add_argument("--out", type=_out_dir, default="results/quick")
    _pool(p, default=2)
    _models(p, "where the trained models go (default: models/)")
    p.add_argument("--beside", type=_in_dir, default=None, metavar="DIR",
                   help="set every headline figure beside those of another results folder (e.g. the paper world's)")

    collect = sub.add_parser("collect", help="collect a dataset (Parquet)").add_subparsers(dest="what", required=True)
    for what, target, help_ in (
        ("residual", "ttrobot.data.residual:cli_collect", "ball-only throws: first two samples and the true plane crossing"),
        ("strike", "ttrobot.data.strike:cli_collect", "random strikes: v0, p_s, wrist velocities and where the ball landed"),
    ):
        p = _cmd(collect, what, target, help_)
        p.add_argument("--throws", type=_positive_int, required=True)
        p.add_argument("--seed", type=_seed, default=0)
        p.add_argument("--out", type=_out_file(".parquet"), required=True)
        _pool(p)
        p.add_argument("--resume", action="store_true",
                       help="continue an interrupted collection (same arguments); the file is the same bytes as an uninterrupted run's")
        if what == "strike":
            p.add_argument("--strike-point", choices=("auto", "estimator", "tracking", "truth"), default="auto",
                           help="where p_s and t_s come from: the trained estimator (two samples), the tracking estimator "
                                "(every sample until the aim, and its v0), the simulator's true crossing, "
                                "or auto (the estimator if one is trained for this config; recorded in the file)")
            _models(p)
            p.add_argument("--estimator", type=Path, default=None,
                           help="directory of the trained striking point estimator (default: MODELS/residual)")

    train = sub.add_parser("train", help="train a model").add_subparsers(dest="what", required=True)
    for what, target, help_ in (
        ("residual", "ttrobot.estimation.train:cli_train", "train the residual striking-point predictor (PyTorch)"),
        ("strike", "ttrobot.strike.train:cli_train", "train the striking velocity planner (random forest)"),
        ("aim", "ttrobot.strike.aim_train:cli_train", "train the aim planner's landing model (orientation and omega; PyTorch)"),
    ):
        p = _cmd(train, what, target, help_)
        if what == "aim":  # one planner for both launchers: several data sets learnt as one
            p.add_argument("--data", type=Path, required=True, nargs="+", help="one strike data set or several")
        else:
            p.add_argument("--data", type=Path, required=True)
        p.add_argument("--out", type=_out_dir, default=None, help=f"model folder (default: MODELS/{what})")
        _models(p, "models folder the model goes into as MODELS/" + what + " (default: models/)")
        p.add_argument("--seed", type=_seed, default=0)
        if what == "residual":
            _pool(p, "train the candidate widths in parallel processes (the same networks)")
        if what == "aim":
            p.add_argument("--features", choices=("auto", "base", "spin"), default="auto",
                           help="the landing model's ball features: base (v0, p_s), spin (also the estimator's v_s and "
                                "spin at the plane), auto (the world's: spin where the air has lift; default)")

    exp = sub.add_parser("experiment", help="regenerate a table or figure of the paper").add_subparsers(dest="what", required=True)
    p = _cmd(exp, "table1", "ttrobot.experiments.table1:cli", "Table I: residual predictor against baselines")
    p.add_argument("--data", type=Path, required=True)
    p.add_argument("--out", type=_out_dir, required=True)
    p.add_argument("--seed", type=_seed, default=0)
    p.add_argument("--model", type=Path, default=None,
                   help="use the residual MLP trained in this folder (same data and --seed) instead of training it here")
    p = _cmd(exp, "table2", "ttrobot.experiments.table2:cli", "Table II: striking velocity planner against baselines")
    p.add_argument("--data", type=Path, required=True)
    p.add_argument("--aim-model", type=Path, default=None,
                   help="also show the aim planner trained in this folder (its landing model's held-out error)")
    p.add_argument("--out", type=_out_dir, required=True)
    p.add_argument("--seed", type=_seed, default=0)
    p = _cmd(exp, "planners", "ttrobot.experiments.planners:cli", "Fig. 5: planning times of OMPL's planners")
    p.add_argument("--targets", type=_positive_int, default=1000)
    p.add_argument("--out", type=_out_dir, required=True)
    p.add_argument("--seed", type=_seed, default=0)
    p.add_argument("--executions", type=int, default=None,
                   help="how many of the targets to execute in PyBullet (default: all; 0: none)")
    p.add_argument("--budget-targets", type=_positive_int, default=None,
                   help="the budget mode (optimising planners until the time limit) plans to the first N targets only "
                        "(default: all; each of its runs costs the whole limit)")
    _pool(p, "planners run in parallel processes (a planner's slice of the targets per task; same runs, wall times a little "
             "noisier)")
    p.add_argument("--time-limit", type=float, default=None, help="planning time limit in s (default: [planning] planning_time_s)")
    p = _cmd(exp, "landing", "ttrobot.experiments.landing:cli", "Fig. 6: landing targets against landings")
    p.add_argument("--throws", type=_positive_int, default=1000)
    p.add_argument("--strike-planner", choices=("aim", "forest"), default=None,
                   help="aim with the aim planner (orientation and omega) or the paper's forest (default: [strike] planner)")
    p.add_argument("--out", type=_out_dir, required=True)
    p.add_argument("--seed", type=_seed, default=0)
    _models(p)
    _pool(p)
    p.add_argument("--episodes-from", type=Path, nargs="+", default=None, metavar="FILE",
                   help="read the episodes from an `evaluate --episodes-out` FILE made under the same config, models, "
                        "estimator and --seed (the same episodes) instead of playing them; played where none matches")
    p = _cmd(exp, "fig7", "ttrobot.experiments.fig7:cli", "Fig. 7: paddle speed over one episode, stages A-D")
    p.add_argument("--out", type=_out_dir, required=True)
    p.add_argument("--seed", type=_seed, default=0)
    _models(p)
    p = _cmd(exp, "timing", "ttrobot.experiments.timing:cli", "Fig. 8: inference times of both models")
    p.add_argument("--out", type=_out_dir, required=True)
    _models(p)
    p.add_argument("--calls", type=_positive_int, default=10000)

    p = _cmd(exp, "noise", "ttrobot.experiments.noise:cli", "paper vs tracking estimator against camera noise (issue 12)")
    p.add_argument("--throws", type=_positive_int, default=100, help="throws per estimator and noise level")
    p.add_argument("--out", type=_out_dir, required=True)
    p.add_argument("--seed", type=_seed, default=0)
    _models(p)
    _pool(p)
    p.add_argument("--episodes-from", type=Path, nargs="+", default=None, metavar="FILE",
                   help="read the episodes from an `evaluate --episodes-out` FILE made under the same config, models, "
                        "estimator and --seed (the same episodes) instead of playing them; played where none matches")
    p.add_argument("--truth-from", type=Path, nargs="+", default=None, metavar="FILE",
                   help="read the balls' true crossings with no arm from an `evaluate --episodes-out` FILE of the same "
                        "balls (every config section but [camera], and --seed) instead of flying them again")

    p = _cmd(sub, "evaluate", "ttrobot.experiments.evaluate:cli", "run N complete episodes and summarise them")
    p.add_argument("--throws", type=_positive_int, default=1000)
    p.add_argument("--seed", type=_seed, default=0)
    p.add_argument("--no-residual", action="store_true", help="use the physics prior alone (the paper's ablation)")
    p.add_argument("--estimator", choices=("paper", "tracking"), default=None,
                   help="striking point estimator: the paper's two samples, or tracking every sample "
                        "(default: the config's [agent] estimator)")
    _pool(p)
    p.add_argument("--json", type=_out_file(), default=None)
    p.add_argument("--episodes-out", type=_out_file(), default=None, metavar="FILE",
                   help="keep every episode (and its Fig. 6 row) in FILE (JSON lines), for `experiment landing` and "
                        "`experiment noise --episodes-from FILE` to read rather than play again")
    p.add_argument("--truth-from", type=Path, nargs="+", default=None, metavar="FILE",
                   help="read the balls' true crossings with no arm from an `evaluate --episodes-out` FILE of the same "
                        "balls (every config section but [camera], and --seed) instead of flying them again")
    _models(p)
    p.add_argument("--record", type=_out_dir, default=None, metavar="DIR",
                   help="write a Rerun recording (.rrd) of chosen episodes into DIR (see --record-episodes)")
    p.add_argument("--record-episodes", default="0", metavar="LIST",
                   help="which episodes to record with --record: indices into the run, e.g. 0,3,7 (default: 0)")

    p = _cmd(sub, "reproduce", "ttrobot.experiments.reproduce:cli", "everything from nothing: data, models, tables, figures, report")
    p.add_argument("--throws", type=_positive_int, default=1000)
    p.add_argument("--out", type=_out_dir, default="results/paper")
    _pool(p, default=2)
    _models(p, "where the trained models go (default: models/)")
    p.add_argument("--force", action="store_true", help="redo finished steps")
    p.add_argument("--beside", type=_in_dir, default=None, metavar="DIR",
                   help="set every headline figure beside those of another results folder (e.g. the paper world's)")

    p = _cmd(sub, "demo", "ttrobot.experiments.demo:cli", "watch one episode (window, or MP4/GIF rendered headless)")
    p.add_argument("--seed", type=_seed, default=0)
    p.add_argument("--gui", action="store_true")
    p.add_argument("--video", type=_out_file(), default=None)
    p.add_argument("--rerun", type=_out_file(".rrd"), default=None, metavar="FILE.rrd", help="record the episode for the Rerun viewer")
    _models(p)

    p = _cmd(sub, "models", "ttrobot.models:cli", "list the trained models in MODELS with their cards (world, data, metrics, date)")
    _models(p)
    p.add_argument("--json", action="store_true", help="print the listing as JSON")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:  # argparse's own refusal (exit 2, message printed) or --help (exit 0)
        return exc.code if isinstance(exc.code, int) else 2
    in_main = threading.current_thread() is threading.main_thread()  # only there may a handler be set
    previous = signal.signal(signal.SIGTERM, _on_sigterm) if in_main else None
    try:
        from ttrobot.config import load_config, with_launcher

        cfg = with_launcher(load_config(args.config), getattr(args, "launcher", None))
        module, func = args.target.split(":")
        handler: Handler = getattr(importlib.import_module(module), func)
        return int(handler(args, cfg) or 0)
    except TTRobotError as exc:
        print(f"ttrobot: error: {exc}", file=sys.stderr)
        return 2
    except Terminated:
        print("ttrobot: terminated (SIGTERM); workers stopped, nothing half-written left under an output's name",
              file=sys.stderr)
        return 128 + signal.SIGTERM
    except KeyboardInterrupt:
        print("ttrobot: interrupted; workers stopped, nothing half-written left under an output's name", file=sys.stderr)
        return 130
    finally:
        if in_main:
            signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":
    sys.exit(main())
