"""Rerun recordings of episodes (``demo --rerun FILE.rrd``, ``evaluate --record DIR``), and reading them back.

One :class:`EpisodeRecorder` watches one episode through ``run_episode(on_runner_step=...)`` and
writes, on the ``sim_time`` timeline (s since the launch):

* ``world/table``, ``world/net``, ``world/pedestal``, ``world/strike_window`` (static);
* ``world/ball/truth`` (every physics step; the simulator's ground truth, for the viewer only) and
  ``world/ball/camera`` (each camera sample at its exposure time: what the robot saw);
* ``estimate/p_s`` (a point on the plane) and ``estimate/p_s_y_m``, ``estimate/p_s_z_m``,
  ``estimate/t_s_s`` (scalars) each time the agent's estimate changes, ``estimate/truth`` (the
  true crossing, when the ball reached the plane before the paddle met it);
* ``arm/joints/executed/J1..J6`` and ``arm/joints/planned/J1..J6`` (rad), ``world/paddle/executed``
  (the blade centre's path) and ``world/paddle/planned`` (the planned path through the arm's FK);
* ``agent/stage`` (a text entry at each stage change: the stage timeline);
* ``world/target``, ``world/contact``, ``world/landing`` and ``episode/outcome``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ttrobot.config import Config
from ttrobot.errors import InputError

TIMELINE = "sim_time"
JOINTS = tuple(f"J{i}" for i in range(1, 7))
APP_ID = "ttrobot"
PLAN_SAMPLE_S = 0.005


def _rr() -> Any:
    try:
        import rerun as rr  # noqa: PLC0415
    except ImportError:
        raise InputError("recordings need the Rerun SDK: pip install rerun-sdk (it is a dependency of ttrobot)") from None
    return rr


class EpisodeRecorder:
    """Records one episode into ``path`` (.rrd). Pass it as ``on_runner_step``; call :meth:`finish` with the result.

    Args:
        cfg: the config (for the table and the strike window).
        path: the .rrd file to write.
        agent: the agent playing (read only: its record, stage and tracked trajectory).
        name: the recording's name in the viewer.
    """

    def __init__(self, cfg: Config, path: Path, agent: Any, *, name: str = "episode") -> None:
        rr = _rr()
        self.rr, self.cfg, self.agent, self.path = rr, cfg, agent, Path(path)
        if self.path.suffix != ".rrd":
            raise InputError(f"{self.path}: a Rerun recording is a file ending in .rrd")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.rec = rr.RecordingStream(APP_ID, recording_id=f"{name}")
        self.rec.save(str(self.path))
        self.rec.send_recording_name(name)
        from ttrobot.planning.kinematics import ArmKinematics  # noqa: PLC0415

        self.kin = ArmKinematics.from_config(cfg.arm)
        self._t: list[float] = []
        self._ball: list[np.ndarray] = []
        self._q: list[np.ndarray] = []
        self._paddle: list[np.ndarray] = []
        self._n_samples = 0
        self._samples_seen: list[Any] = []
        self._stage = ""
        self._est: tuple[Any, Any] | None = None
        self._tracker: Any = None
        self._n_plans = 0
        self._static_world()
        self.rec.send_blueprint(blueprint())

    # ------------------------------------------------------------------ static scene
    def _static_world(self) -> None:
        rr, rec, cfg = self.rr, self.rec, self.cfg
        t = cfg.table
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        rec.log("world/table", rr.Boxes3D(centers=[[t.length_m / 2, t.width_m / 2, -t.thickness_m / 2]],
                                          half_sizes=[[t.length_m / 2, t.width_m / 2, t.thickness_m / 2]],
                                          colors=[[13, 64, 115]], fill_mode="solid"), static=True)
        if cfg.net.enabled:
            n = cfg.net
            rec.log("world/net", rr.Boxes3D(centers=[[t.length_m / 2, t.width_m / 2, n.height_m / 2]],
                                            half_sizes=[[n.thickness_m / 2 + 0.002, t.width_m / 2 + n.overhang_m, n.height_m / 2]],
                                            colors=[[240, 240, 240]]), static=True)
        a = cfg.arm
        ped_h = a.base_xyz_m[2] + t.height_m
        rec.log("world/pedestal", rr.Boxes3D(centers=[[a.base_xyz_m[0], a.base_xyz_m[1], a.base_xyz_m[2] - ped_h / 2]],
                                             half_sizes=[[a.pedestal_size_m / 2, a.pedestal_size_m / 2, ped_h / 2]],
                                             colors=[[80, 80, 80]]), static=True)
        w = cfg.strike_window
        x = w.plane_x_m
        corners = [[x, w.y_min_m, w.z_min_m], [x, w.y_max_m, w.z_min_m], [x, w.y_max_m, w.z_max_m],
                   [x, w.y_min_m, w.z_max_m], [x, w.y_min_m, w.z_min_m]]
        rec.log("world/strike_window", rr.LineStrips3D([corners], colors=[[255, 220, 0]], radii=0.003), static=True)
        for name in ("p_s_y_m", "p_s_z_m", "t_s_s"):  # markers: the paper's estimate is one value per throw
            rec.log(f"estimate/{name}", rr.SeriesPoints(markers="circle", marker_sizes=4.0, names=[name]), static=True)
        for name in JOINTS:
            rec.log(f"arm/joints/executed/{name}", rr.SeriesLines(colors=[[40, 90, 200]], names=["executed"]), static=True)
            rec.log(f"arm/joints/planned/{name}", rr.SeriesLines(colors=[[90, 220, 90]], names=["planned"]), static=True)

    # ------------------------------------------------------------------ every step
    def __call__(self, runner: Any) -> None:
        rr, rec = self.rr, self.rec
        w = runner.world
        t = float(w.t)
        rec.set_time(TIMELINE, duration=t)
        p_ball = w.ball_truth()[0]
        rec.log("world/ball/truth", rr.Points3D([p_ball], radii=self.cfg.ball.radius_m, colors=[[255, 140, 25]]))
        self._ball.append(p_ball)
        samples = runner.camera.all_samples
        self._samples_seen = samples
        for s in samples[self._n_samples:]:
            rec.set_time(TIMELINE, duration=float(s.t_s))
            rec.log("world/ball/camera", rr.Points3D([s.p_m], radii=0.006, colors=[[0, 200, 255]]))
        self._n_samples = len(samples)
        rec.set_time(TIMELINE, duration=t)
        js = runner.arm.state()
        self._t.append(t)
        self._q.append(js.q_rad)
        self._paddle.append(runner.arm.paddle_pose()[0])
        f = self.kin.frames(js.q_rad)
        rec.log("world/arm", rr.LineStrips3D([[self.kin.base_m, f["shoulder"], f["elbow"], f["wrist"], f["paddle"]]],
                                             radii=0.015, colors=[[200, 200, 210]]))
        stage = str(getattr(self.agent, "stage_name", ""))
        if stage != self._stage:
            rec.log("agent/stage", rr.TextLog(f"stage {stage}"))
            self._stage = stage
        rec_ = self.agent.record()
        est = (rec_.get("p_s_est_m"), rec_.get("t_s_est_s"))
        if est[0] is not None and est != self._est:
            p = est[0]
            rec.log("estimate/p_s", rr.Points3D([[self.cfg.strike_window.plane_x_m, p[1], p[2]]
                                                  if len(p) == 2 else p], radii=0.012, colors=[[255, 0, 180]]))
            rec.log("estimate/p_s_y_m", rr.Scalars(float(p[-2])))
            rec.log("estimate/p_s_z_m", rr.Scalars(float(p[-1])))
            rec.log("estimate/t_s_s", rr.Scalars(float(est[1])))
            self._est = est
        tracker = getattr(self.agent, "tracking", None)
        if tracker is not None and tracker is not self._tracker:
            self._tracker = tracker
            traj = getattr(tracker, "trajectory", None)
            if traj is not None and float(getattr(traj, "duration_s", 0.0)) > 0.0:
                self._log_plan(traj, float(tracker.t0_s))

    def _log_plan(self, traj: Any, t0_s: float) -> None:
        rr, rec = self.rr, self.rec
        taus = np.append(np.arange(0.0, traj.duration_s, PLAN_SAMPLE_S), traj.duration_s)
        q = np.array([traj.sample(float(x))[0] for x in taus])
        times = t0_s + taus
        for j, name in enumerate(JOINTS):
            rec.send_columns(f"arm/joints/planned/{name}", indexes=[rr.TimeColumn(TIMELINE, duration=times)],
                             columns=rr.Scalars.columns(scalars=q[:, j]))
        path = np.array([self.kin.fk(qi)[0] for qi in q])
        self._n_plans += 1
        rec.log(f"world/paddle/planned/{self._n_plans}", rr.LineStrips3D([path], colors=[[120, 255, 120]], radii=0.004))

    # ------------------------------------------------------------------ end
    def finish(self, result: Any) -> Path:
        """Log the executed paths, the target, contact, landing and outcome; close the file."""
        rr, rec = self.rr, self.rec
        if self._t:
            times = np.asarray(self._t)
            q = np.asarray(self._q)
            for j, name in enumerate(JOINTS):
                rec.send_columns(f"arm/joints/executed/{name}", indexes=[rr.TimeColumn(TIMELINE, duration=times)],
                                 columns=rr.Scalars.columns(scalars=q[:, j]))
            rec.set_time(TIMELINE, duration=float(times[-1]))
            rec.log("world/paddle/executed", rr.LineStrips3D([np.asarray(self._paddle)], colors=[[255, 255, 255]], radii=0.003))
        rec.set_time(TIMELINE, duration=0.0)
        if self._ball:  # the whole flight and every camera sample, to see from any time
            rec.log("world/ball/truth_path", rr.LineStrips3D([np.asarray(self._ball)], colors=[[255, 140, 25]], radii=0.002))
            cam = [s_.p_m for s_ in self._samples_seen]
            if cam:
                rec.log("world/ball/camera_samples", rr.Points3D(np.asarray(cam), radii=0.004, colors=[[0, 200, 255]]))
        if result.target_pL_m is not None:
            rec.log("world/target", rr.Points3D([[*result.target_pL_m, 0.0]], radii=0.03, colors=[[0, 255, 0]]))
        if result.crossing_true_m is not None and result.t_crossing_true_s is not None:
            rec.set_time(TIMELINE, duration=float(result.t_crossing_true_s))
            rec.log("estimate/truth", rr.Points3D([result.crossing_true_m], radii=0.008, colors=[[255, 255, 255]]))
        if result.p_contact_m is not None and result.t_contact_s is not None:
            rec.set_time(TIMELINE, duration=float(result.t_contact_s))
            rec.log("world/contact", rr.Points3D([result.p_contact_m], radii=0.025, colors=[[255, 0, 0]]))
        rec.set_time(TIMELINE, duration=float(result.duration_s))
        if result.landing_m is not None:
            rec.log("world/landing", rr.Points3D([[*result.landing_m, 0.0]], radii=0.03, colors=[[255, 60, 60]]))
        err = "" if result.landing_error_m is None else f", landing error {100 * result.landing_error_m:.1f} cm"
        rec.log("episode/outcome", rr.TextLog(f"seed {result.seed}: {result.outcome}{err}"))
        rec.flush()
        rec.disconnect()
        return self.path


def blueprint() -> Any:
    """The viewer's layout: the table in 3D; each joint's planned and executed angle; the estimate; the stages."""
    import rerun.blueprint as rrb  # noqa: PLC0415

    joints = [rrb.TimeSeriesView(name=f"{n} (rad)", origin="/",
                                 contents=[f"+ /arm/joints/executed/{n}", f"+ /arm/joints/planned/{n}"]) for n in JOINTS]
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(name="table (world frame)", origin="/world",
                              eye_controls=rrb.EyeControls3D(position=[-0.9, -0.6, 0.9], look_target=[0.9, 0.75, 0.0],
                                                             eye_up=[0.0, 0.0, 1.0])),
            rrb.Vertical(
                rrb.Grid(*joints, grid_columns=3),
                rrb.Horizontal(rrb.TimeSeriesView(name="estimate of p_s (m) and t_s (s)", origin="/estimate"),
                               rrb.TextLogView(name="stages and outcome", origin="/", contents=["+ /agent/**", "+ /episode/**"])),
                row_shares=[2, 1],
            ),
            column_shares=[3, 3],
        ),
        collapse_panels=True,
    )


def record_episode(player: Any, seed: int, path: Path, **kw: Any) -> Any:
    """Play episode ``seed`` with ``player`` (:class:`ttrobot.agent.Player`) and record it to ``path``; returns the result."""
    recorder = EpisodeRecorder(player.cfg, path, player.agent, name=f"ttrobot episode {seed}")
    res = player.play(seed, on_runner_step=recorder, **kw)
    recorder.finish(res)
    return res


def read_recording(path: Path) -> dict[str, int]:
    """Rows per entity path in a recording (reads the .rrd back with Rerun's own reader)."""
    _rr()
    from rerun.chunk import RrdReader  # noqa: PLC0415

    rows: dict[str, int] = {}
    for chunk in RrdReader(Path(path)).stream().to_chunks():
        rows[chunk.entity_path] = rows.get(chunk.entity_path, 0) + chunk.num_rows
    return rows
