"""The whole table's reach: move times across the strike window from each ready pose, and what the timing costs.

    python benchmarks/bench_reach.py [--ny 8] [--nz 4] [--calls 200]

For a grid over the window (2 cm inside its edges, as the whole-table launcher draws) and each hand, the move from
the ready pose to the pre-strike pose at each point is timed by the fixed acceleration limits
(``planning.timing.time_parameterize``) and by the arm's torques (``time_parameterize_torque``), from the paper's
ready pose and from the whole-table one (``agent.ready_pose``). Prints the slowest and the mean move over the window
(the faster hand at each point), the torque share the timed moves ask of each motor (the arm's own model, sampled
densely), and the wall and CPU time of one timing call (p50 / p99; on a shared machine the wall time includes
waiting for a core).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from ttrobot.agent import ready_pose
from ttrobot.config import load_config, with_launcher
from ttrobot.planning.contact_ready import ContactReadyPlanner
from ttrobot.planning.hands import Hand
from ttrobot.planning.kinematics import IKSolution
from ttrobot.planning.timing import Trajectory, time_parameterize
from ttrobot.sim.world import World


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--ny", type=int, default=8)
    ap.add_argument("--nz", type=int, default=4)
    ap.add_argument("--calls", type=int, default=200, help="timing calls measured per method")
    args = ap.parse_args()
    cfg = with_launcher(load_config(), "whole_table")
    world = World(cfg, with_arm=True)
    arm = world.arm
    assert arm is not None
    crp = ContactReadyPlanner(cfg, dynamics=arm.inverse_dynamics)
    sw, m = cfg.strike_window, cfg.launcher.whole_window_margin_m
    pts = [np.array([sw.plane_x_m, y, z]) for y in np.linspace(sw.y_min_m + m, sw.y_max_m - m, args.ny)
           for z in np.linspace(sw.z_min_m + m, sw.z_max_m - m, args.nz)]
    tau_max = cfg.arm.max_torque_n_m

    def share(tr: Trajectory) -> np.ndarray:
        q, qd, qdd = tr.sample_many(np.linspace(0.0, tr.duration_s, 400))
        tau = np.array([arm.inverse_dynamics(a, b, c) for a, b, c in zip(q, qd, qdd)]) + cfg.arm.damping_n_m_s * qd
        return np.max(np.abs(tau), axis=0) / tau_max

    paths = []
    for name, q0 in (("paper's ready pose", np.asarray(cfg.agent.ready_q_rad, float)), ("whole-table ready pose", ready_pose(cfg))):
        for timing in ("fixed limits", "torques"):
            best, worst_share = [], np.zeros(6)
            for p in pts:
                d = np.inf
                for h in Hand:
                    sol = crp.ik(p, q0, hand=h)
                    if not isinstance(sol, IKSolution):
                        continue
                    P = np.vstack([q0, sol.q_rad])
                    paths.append(P)
                    tr = time_parameterize(P, crp.v_max, crp.a_max) if timing == "fixed limits" else crp.time_path(P)
                    worst_share = np.maximum(worst_share, share(tr))
                    d = min(d, tr.duration_s)
                best.append(d)
            b = np.array(best)
            print(f"{name:<24s} {timing:<13s} slowest move {b.max():.3f} s   mean {b.mean():.3f} s   "
                  f"peak torque share per joint {np.round(worst_share, 2).tolist()}")
    rng = np.random.default_rng(0)
    pick = [paths[i] for i in rng.integers(0, len(paths), args.calls)]
    for label, fn in (("fixed limits", lambda P: time_parameterize(P, crp.v_max, crp.a_max)), ("torques", crp.time_path)):
        wall, cpu = [], []
        for P in pick:
            w0, c0 = time.perf_counter(), time.thread_time()
            fn(P)
            wall.append(time.perf_counter() - w0)
            cpu.append(time.thread_time() - c0)
        w, c = np.array(wall) * 1e3, np.array(cpu) * 1e3
        print(f"one timing call, {label:<13s} wall p50 {np.percentile(w, 50):.3f} p99 {np.percentile(w, 99):.3f} ms   "
              f"cpu p50 {np.percentile(c, 50):.3f} p99 {np.percentile(c, 99):.3f} ms")
    world.close()


if __name__ == "__main__":
    main()
