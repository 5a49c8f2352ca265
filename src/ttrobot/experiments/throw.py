"""`ttrobot throw`: one ball from the launcher with the arm parked, summarised from the simulator."""

from __future__ import annotations

import argparse
import json

from ttrobot.config import Config
from ttrobot.files import write_text
from ttrobot.rng import make_rng
from ttrobot.sim.throw import ThrowResult, run_throw
from ttrobot.sim.world import World


def throw(cfg: Config, seed: int, *, gui: bool = False) -> ThrowResult:
    """Throw one ball for ``seed`` in a fresh world (the arm present and parked)."""
    with World(cfg, with_arm=True, gui=gui) as world:
        return run_throw(cfg, make_rng(seed), world, realtime=gui)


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
