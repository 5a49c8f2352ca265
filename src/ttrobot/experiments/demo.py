"""`ttrobot demo`: one episode to watch, in PyBullet's window or rendered headless to an MP4 or GIF."""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

from ttrobot.config import Config
from ttrobot.errors import InputError
from ttrobot.files import atomic_path

# Frames are grabbed at this rate of simulated time and written at VIDEO_FPS: 4x slow motion,
# so that a 0.6 s rally is a few seconds long and the 30 ms swing spans several frames.
GRAB_HZ = 120.0
VIDEO_FPS = 30


def cli(args: argparse.Namespace, cfg: Config) -> int:
    from ttrobot.agent import Player  # noqa: PLC0415
    from ttrobot.experiments.evaluate import summarise, summary_text  # noqa: PLC0415

    video: Path | None = args.video
    if video is not None and video.suffix.lower() not in (".mp4", ".gif"):
        raise InputError(f"--video {video}: give a file ending in .mp4 or .gif")
    rerun_path: Path | None = getattr(args, "rerun", None)
    if rerun_path is not None and rerun_path.suffix != ".rrd":
        raise InputError(f"--rerun {rerun_path}: give a file ending in .rrd")
    player = Player(cfg, Path(args.models), gui=args.gui)
    recorder = None
    try:
        if rerun_path is not None:
            from ttrobot.experiments.recording import EpisodeRecorder  # noqa: PLC0415

            recorder = EpisodeRecorder(cfg, rerun_path, player.agent, name=f"ttrobot demo seed {args.seed}")
        on_step: Any = None
        grabber = None
        if video is not None:
            from ttrobot.sim.render import FrameGrabber  # noqa: PLC0415

            grabber = FrameGrabber(player.world, every=int(round(cfg.sim.physics_hz / GRAB_HZ)))
            on_step = grabber
        elif args.gui:
            def pace(world: object) -> None:  # real-time pacing for the window
                time.sleep(player.world.dt)

            on_step = pace
        res = player.play(args.seed, on_step=on_step, after_landing_s=0.5, on_runner_step=recorder)
        if recorder is not None:
            print(f"wrote {recorder.finish(res)} (open it with: rerun {rerun_path})")
    finally:
        player.close()
    ag = res.agent
    print(f"episode seed {args.seed}: {res.outcome}; intercepted {res.intercepted}, returned {res.returned}")
    if ag.get("p_s_est_m"):
        truth = ("struck before it reached the plane" if res.crossing_true_m is None else
                 f"true crossing {[round(x, 4) for x in res.crossing_true_m]} at {res.t_crossing_true_s:.4f} s")
        print(f"  predicted p_s {[round(x, 4) for x in ag['p_s_est_m']]} at t_s {ag['t_s_est_s']:.4f} s; {truth}")
    if res.target_pL_m and res.landing_m:
        print(f"  target {[round(x, 3) for x in res.target_pL_m]}, landed {[round(x, 3) for x in res.landing_m]}, "
              f"error {res.landing_error_m if res.landing_error_m is None else round(res.landing_error_m, 3)} m")
    print("  stages (s): " + ", ".join(f"{k} {v:.3f}" for k, v in ag["stage_start_s"].items()))
    print(summary_text(summarise([res.to_json()]), title="this episode"))
    if grabber is not None and video is not None:
        import imageio.v2 as imageio  # noqa: PLC0415

        video.parent.mkdir(parents=True, exist_ok=True)
        frames: Any = grabber.frames
        with atomic_path(video) as tmp:
            if video.suffix.lower() == ".gif":
                imageio.mimsave(tmp, frames, duration=1.0 / VIDEO_FPS, loop=0)
            else:
                imageio.mimsave(tmp, frames, fps=VIDEO_FPS, macro_block_size=8)
        print(f"wrote {video} ({len(grabber.frames)} frames, {GRAB_HZ / VIDEO_FPS:.0f}x slow motion)")
    return 0
