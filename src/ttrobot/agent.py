"""The robot: the paper's three modules as one state machine over camera samples and joint encoders (Fig. 7).

Stages (the paper's Fig. 7 letters):

* ``wait`` — at the ready pose, holding it, until two camera samples have arrived;
* ``A`` — estimate p_s and t_s from the first two samples (:mod:`ttrobot.estimation`), then IK,
  RRT-Connect and the time parameterisation (:mod:`ttrobot.planning.contact_ready`). The decision is
  computed at once but takes effect only ``agent.decision_budget_s`` later on the simulated clock: the
  arm keeps holding meanwhile. The measured wall time is recorded beside the budget, and a decision
  that took longer than its budget is flagged (``over_budget``);
* ``B`` — track the trajectory to the contact-ready pose (:mod:`ttrobot.control.tracking`);
* ``C`` — compute the wrist velocities with the striking velocity planner (charged
  ``agent.strike_budget_s``) and wait, holding, for the trigger ``t_s - control.strike_lead_s``;
* ``D`` — strike with the hitting controller (:mod:`ttrobot.control.hitting`), then brake;
* ``return`` — plan and track back to the ready pose; then ``wait`` again for the next ball;
* ``safe`` — after any failure (no strike, unreachable, plan failed, too late): hold where the arm is.

Every failure is a recorded outcome, never an exception: the arm is always commanded by a
controller that holds or tracks within the torque limits.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ttrobot.config import Config
from ttrobot.errors import ModelError

_ZERO6 = np.zeros(6)
_ZERO6.flags.writeable = False  # shared by every hold: read-only
RESIDUAL_DIR = "residual"
STRIKE_DIR = "strike"


@dataclass(frozen=True)
class _Hold:
    """A trajectory that stays at ``q`` (for the tracker's hold)."""

    q: np.ndarray
    duration_s: float = 0.0

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.q, _ZERO6, _ZERO6


def check_models(cfg: Config, models_dir: Path, *, use_residual: bool = True) -> None:
    """Raise ModelError, naming the command that makes it, when a model the agent needs is missing."""
    models_dir = Path(models_dir)
    need = [(STRIKE_DIR, "ttrobot collect strike --throws 2000 --out data/strike.parquet && "
             f"ttrobot train strike --data data/strike.parquet --out {models_dir / STRIKE_DIR}")]
    if use_residual:
        need.insert(0, (RESIDUAL_DIR, "ttrobot collect residual --throws 12000 --out data/residual.parquet && "
                        f"ttrobot train residual --data data/residual.parquet --out {models_dir / RESIDUAL_DIR}"))
    for sub, command in need:
        d = models_dir / sub
        if not d.is_dir() or not any(d.iterdir()):
            raise ModelError(f"no trained model in {d}; make it with: {command} (or run `make run` or `ttrobot reproduce`, "
                             "which train into models/; or point --models at the folder that holds them)")


class Agent:
    """The state machine. Build with :meth:`from_models`; one per process, reused across throws.

    Args:
        cfg: the config.
        estimator: ``estimate(samples) -> Estimate | NoStrike`` (:class:`StrikePointEstimator`).
        contact_ready: :class:`ttrobot.planning.contact_ready.ContactReadyPlanner`.
        strike_planner: :class:`ttrobot.strike.planner.StrikeVelocityPlanner`.
        inverse_dynamics: the arm's model of itself, ``(q, qd, qdd) -> tau``.
    """

    def __init__(self, cfg: Config, estimator: Any, contact_ready: Any, strike_planner: Any, inverse_dynamics: Any) -> None:
        from ttrobot.control.hitting import HittingController  # noqa: PLC0415

        self.cfg = cfg
        self.estimator = estimator
        self.contact_ready = contact_ready
        self.strike_planner = strike_planner
        self.inverse_dynamics = inverse_dynamics
        self.hitting = HittingController(cfg, inverse_dynamics)
        self.q_ready = np.asarray(cfg.agent.ready_q_rad, float)
        self._rec: dict[str, Any] = {}
        self.stage_name = "wait"

    # ------------------------------------------------------------------ episode interface
    def begin(self, q_rad: np.ndarray, target_pL_m: np.ndarray | None) -> None:
        self.stage_name = "wait"
        self.target = None if target_pL_m is None else np.asarray(target_pL_m, float)
        self._tracker = self._track(_Hold(np.asarray(q_rad, float)), 0.0)
        self._t_go = 0.0
        self._t_strike_ready = 0.0
        self._plan: Any = None
        self._est: Any = None
        self._rec = {
            "failure": None, "failure_detail": "", "over_budget": False,
            "timings_ms": {}, "charged_ms": {}, "stage_start_s": {"wait": 0.0},
            "p_s_est_m": None, "t_s_est_s": None, "v0_est_m_s": None, "omega_rad_s": None,
            "trajectory_s": None,
        }

    def record(self) -> dict[str, Any]:
        return self._rec

    @property
    def tracking(self) -> Any:
        """Recording hook (read-only): the tracker the arm follows now, with its ``trajectory`` and start ``t0_s``."""
        return self._tracker

    def control(self, t_s: float, samples: Sequence[Any], joints: Any) -> np.ndarray:
        q, qd = joints.q_rad, joints.qd_rad_s
        st = self.stage_name
        if st == "wait" and len(samples) >= 2 and self._est is None:
            self._decide(t_s, samples, q)
            st = self.stage_name
        if st == "A" and t_s >= self._t_go:
            self._enter("B", t_s)
            self._tracker = self._track(self._plan.trajectory, self._t_go)
            st = "B"
        if st == "B" and t_s >= self._tracker.end_time_s:
            self._aim(t_s, q)
            st = self.stage_name
        if st == "C" and t_s >= self._t_strike_ready and self.hitting.phase != "wait":
            self._enter("D", t_s)
            st = "D"
        if st == "D" and self.hitting.phase == "rest":
            self._go_back(t_s, q)
            st = self.stage_name
        if st == "return" and t_s >= self._tracker.end_time_s:
            self.stage_name = "wait"  # ready for the next ball
            self._rec["stage_start_s"]["ready"] = float(t_s)
        if st in ("C", "D") and t_s >= self._t_strike_ready:
            return self.hitting.torques(t_s, q, qd)
        return self._tracker.torque(t_s, q, qd)

    # ------------------------------------------------------------------ stages
    def _enter(self, stage: str, t_s: float) -> None:
        self.stage_name = stage
        self._rec["stage_start_s"][stage] = float(t_s)

    def _fail(self, t_s: float, q: np.ndarray, reason: str, detail: str) -> None:
        self._rec["failure"] = reason
        self._rec["failure_detail"] = detail
        self._rec["q_at_failure_rad"] = [float(x) for x in q]
        self._tracker = self._track(_Hold(np.asarray(q, float).copy()), t_s)
        self._enter("safe", t_s)

    def _track(self, trajectory: Any, t0_s: float) -> Any:
        from ttrobot.control.tracking import TrajectoryTracker  # noqa: PLC0415

        return TrajectoryTracker.from_config(self.cfg, trajectory, self.inverse_dynamics, t0_s)

    def _decide(self, t_s: float, samples: Sequence[Any], q: np.ndarray) -> None:
        """Stage A: estimate, then contact-ready planning; charged the decision budget."""
        self._enter("A", t_s)
        budget = self.cfg.agent.decision_budget_s
        tm = self._rec["timings_ms"]
        w0, c0 = time.perf_counter(), time.thread_time()
        est = self.estimator.estimate(samples[:2])
        w1 = time.perf_counter()
        tm["estimate"] = 1e3 * (w1 - w0)
        self._est = est
        if not est.ok:
            tm["decision_total"] = tm["estimate"]
            self._fail(t_s, q, "no_strike:" + str(getattr(est, "reason", "unknown")), str(getattr(est, "detail", "")))
            return
        self._rec["p_s_est_m"] = [float(x) for x in est.p_s_m]
        self._rec["t_s_est_s"] = float(est.t_s)
        self._rec["v0_est_m_s"] = [float(x) for x in est.v0_m_s]
        t_go = t_s + budget
        plan = self.contact_ready.plan(q, est.p_s_m, float(est.t_s) - t_go)
        w2 = time.perf_counter()
        times = plan.times
        tm["ik"], tm["ompl"], tm["timing"] = 1e3 * times.ik_s, 1e3 * times.plan_s, 1e3 * times.timing_s
        tm["plan"] = 1e3 * (w2 - w1)
        tm["decision_total"] = 1e3 * (w2 - w0)
        # the thread's CPU time beside the wall time: on a shared machine the wall time also counts waiting for a core
        tm["decision_total_cpu"] = 1e3 * (time.thread_time() - c0)
        self._rec["charged_ms"]["A"] = 1e3 * budget
        if (w2 - w0) > budget:
            self._rec["over_budget"] = True
        if plan.kind != "ok":
            detail = getattr(plan, "detail", "") or (
                f"fastest trajectory {plan.duration_s:.3f} s > {plan.budget_s:.3f} s available" if plan.kind == "too_late" else "")
            self._fail(t_s, q, plan.kind, f"{getattr(plan, 'reason', '')} {detail}".strip())
            return
        self._plan = plan
        self._t_go = t_go
        self._rec["trajectory_s"] = float(plan.duration_s)

    def _aim(self, t_s: float, q: np.ndarray) -> None:
        """Stage C: the striking velocity planner, then the strike schedule; charged the strike budget."""
        self._enter("C", t_s)
        est, tm = self._est, self._rec["timings_ms"]
        budget = self.cfg.agent.strike_budget_s
        w0, c0 = time.perf_counter(), time.thread_time()
        if self.target is None:
            omega: Any = np.zeros(3)
        else:
            omega = self.strike_planner.try_plan(est.v0_m_s, est.p_s_m, self.target)
        w1 = time.perf_counter()
        tm["strike_velocity"] = 1e3 * (w1 - w0)
        tm["decision_total"] = tm.get("decision_total", 0.0) + tm["strike_velocity"]
        tm["decision_total_cpu"] = tm.get("decision_total_cpu", 0.0) + 1e3 * (time.thread_time() - c0)
        self._rec["charged_ms"]["C"] = 1e3 * budget
        if (w1 - w0) > budget:
            self._rec["over_budget"] = True
        if not isinstance(omega, np.ndarray):
            self._fail(t_s, q, "no_strike_velocity:" + str(getattr(omega, "reason", "")), str(getattr(omega, "detail", "")))
            return
        from ttrobot.control.hitting import NoStrike as NoSchedule  # noqa: PLC0415

        sched = self.hitting.schedule(self._plan.q_goal_rad, omega, float(est.t_s))
        if isinstance(sched, NoSchedule):
            self._fail(t_s, q, "no_strike:" + str(getattr(sched, "reason", "")), str(getattr(sched, "detail", "")))
            return
        self._rec["omega_rad_s"] = [float(x) for x in sched.omega_rad_s]
        self._t_strike_ready = t_s + budget
        if self._t_strike_ready > sched.t_trigger_s:
            self._rec["over_budget"] = True  # the swing would start late: recorded, the strike goes on
        # until the strike budget has passed, the tracker holds the contact-ready pose
        self._tracker = self._track(_Hold(self._plan.q_goal_rad), t_s)

    def _go_back(self, t_s: float, q: np.ndarray) -> None:
        """After the strike: plan and track back to the ready pose (no ball to meet: no deadline)."""
        self._enter("return", t_s)
        out = self.contact_ready.plan_to_configuration(q, self.q_ready)
        if out.kind != "ok":
            self._tracker = self._track(_Hold(np.asarray(q, float).copy()), t_s)
            self._rec["return_failure"] = f"{out.kind}: {getattr(out, 'detail', '')}"
            self.stage_name = "safe"
            return
        self._tracker = self._track(out.trajectory, t_s)


class Player:
    """One world and one agent, built once, playing throws by seed (used by evaluate, demo, Fig. 7).

    Args:
        cfg: the config.
        models_dir: folder holding ``residual/`` and ``strike/`` (see :func:`check_models`).
        use_residual: False plays with the physics prior alone (the paper's ablation).
        gui: open PyBullet's window.
    """

    def __init__(self, cfg: Config, models_dir: Path, *, use_residual: bool = True, gui: bool = False) -> None:
        from ttrobot.estimation.estimator import StrikePointEstimator  # noqa: PLC0415
        from ttrobot.planning.contact_ready import ContactReadyPlanner  # noqa: PLC0415
        from ttrobot.sim.world import World  # noqa: PLC0415
        from ttrobot.strike.planner import StrikeVelocityPlanner  # noqa: PLC0415

        check_models(cfg, Path(models_dir), use_residual=use_residual)
        self.cfg = cfg
        self.world = World(cfg, with_arm=True, gui=gui)
        assert self.world.arm is not None
        if use_residual:
            estimator = StrikePointEstimator.load(Path(models_dir) / RESIDUAL_DIR, cfg)
        else:
            estimator = StrikePointEstimator.prior_only(cfg)
        strike = StrikeVelocityPlanner.load(Path(models_dir) / STRIKE_DIR, cfg)
        self.agent = Agent(cfg, estimator, ContactReadyPlanner(cfg), strike, self.world.arm.inverse_dynamics)

    def target_for(self, seed: int) -> np.ndarray:
        """The landing target of episode ``seed``: uniform over the target region of the opponent's half."""
        from ttrobot.rng import episode_streams  # noqa: PLC0415
        from ttrobot.strike.targets import target_region  # noqa: PLC0415

        return target_region(self.cfg).sample(episode_streams(seed)[2], 1)[0]

    def play(self, seed: int, **kw: Any) -> Any:
        from ttrobot.episode import run_episode  # noqa: PLC0415

        return run_episode(self.cfg, self.world, self.agent, seed, q_start_rad=np.asarray(self.cfg.agent.ready_q_rad),
                           target_pL_m=self.target_for(seed), **kw)

    def close(self) -> None:
        self.world.close()
