"""`ttrobot throw`: one ball from the launcher with the arm parked, summarised from the simulator.

It plays throw seed N through the one episode loop (:func:`ttrobot.episode.play`, the parked arm a
:class:`~ttrobot.episode.HoldPose` controller), so ``throw --seed N`` throws the ball of
``demo --seed N`` and of the ``evaluate`` episode whose throw seed is N.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace

import numpy as np

from ttrobot.config import Config
from ttrobot.episode import EpisodeRunner, HoldPose, play
from ttrobot.files import write_text
from ttrobot.sim.camera import Sample
from ttrobot.sim.throw import ThrowResult, TimedPoint, park_configuration
from ttrobot.sim.world import World


def throw(cfg: Config, seed: int, *, gui: bool = False) -> ThrowResult:
    """Throw ball ``seed`` (the launch and camera of episode ``seed``) in a fresh world, the arm parked."""
    with World(cfg, with_arm=True, gui=gui) as world:
        park = park_configuration()
        runner = EpisodeRunner(cfg, world, seed, q_start_rad=park, target_pL_m=None)

        def pace(_r: EpisodeRunner) -> None:
            time.sleep(world.dt)

        play(runner, HoldPose(cfg, world), park, on_step=pace if gui else None)
        return throw_result(runner)


def throw_result(runner: EpisodeRunner) -> ThrowResult:
    """What the ball did in ``runner``'s episode (ground truth; times from the launch)."""
    world, tr = runner.world, runner.tracker
    t0 = tr.t0
    contacts = [replace(e, t_s=e.t_s - t0) for e in world.contacts]
    table = [e for e in contacts if e.kind == "ball-table"]
    bounce = TimedPoint(table[0].t_s, np.array(table[0].p_m)) if table else None
    samples = [Sample(s.t_s - t0, s.p_m) for s in runner.camera.all_samples]
    end, reason = tr.end, tr.end_reason
    if end is None:  # the ball met the parked paddle and came down on the table: the episode ended there
        end, reason = TimedPoint(world.t - t0, world.ball_truth()[0]), runner.end_reason
    return ThrowResult(runner.p0_m, runner.v0_m_s, samples, bounce, tr.crossing, end, reason, contacts, runner.w0_rad_s)


def _fmt(p: list[float]) -> str:
    return "(" + ", ".join(f"{x:+.4f}" for x in p) + ")"


def _fmt_w(w: list[float]) -> str:
    return "(" + ", ".join(f"{x:+.1f}" for x in w) + ")"


def summary_text(res: ThrowResult, seed: int) -> str:
    d = res.to_json()
    lines = [f"throw seed {seed}  (times in s from the launch; world frame, ball centre, m)"]
    lines.append(f"  launch      p0 = {_fmt(d['p0'])} m   v0 = {_fmt(d['v0'])} m/s")
    lines.append(f"  spin        w0 = {_fmt_w(d['w0'])} rad/s")
    for i, s in enumerate(d["samples"][:2]):
        lines.append(f"  sample {i}    t = {s['t']:.6f}   p = {_fmt(s['p'])}")
    b = d["bounce"]
    lines.append("  bounce      none" if b is None else f"  bounce      t = {b['t']:.6f}   p = {_fmt(b['p'])}")
    c = d["plane_crossing"]
    lines.append(
        "  x = a       not crossed" if c is None else f"  x = a       t = {c['t']:.6f}   p = {_fmt(c['p'])}"
    )
    e = d["end"]
    lines.append(f"  end         t = {e['t']:.6f}   p = {_fmt(e['p'])}   ({e['reason']})")
    kinds = ", ".join(f"{ev.kind}@{ev.t_s:.4f}" for ev in res.contacts) or "none"
    lines.append(f"  contacts    {kinds}")
    for c in d["contacts"]:
        if "w_before" in c:
            lines.append(f"  spin at {c['kind']:<11} {_fmt_w(c['w_before'])} -> {_fmt_w(c['w_after'])} rad/s")
    return "\n".join(lines)


def cli(args: argparse.Namespace, cfg: Config) -> int:
    res = throw(cfg, args.seed, gui=args.gui)
    print(summary_text(res, args.seed))
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        write_text(args.json, json.dumps(res.to_json(), indent=2) + "\n")
        print(f"wrote {args.json}")
    return 0
