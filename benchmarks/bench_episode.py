"""Episode cost: a full agent episode against PyBullet alone stepping the same scene for the same simulated time.

Run: .venv/bin/python benchmarks/bench_episode.py [--episodes 60] [--models models] [--profile (CPU time)]
                                                  [--before /path/to/old/src] [--rounds 3] [--hold] [--stages]

Needs trained models (``make run`` or ``ttrobot reproduce``). One process, one core. For each seed,
side by side: (1) ``Player.play(seed)``, the whole episode (camera, agent, motor commands, drag,
contacts, scoring); (2) the same world with the same ball launched and the arm holding its ready pose,
stepped with bare ``pybullet.stepSimulation`` for as many steps as the episode took. The ratio of the
two is the per-step overhead of our Python on top of the physics (aim: <= 2).

With ``--hold`` (1) is the same throw with the arm holding its ready pose through the trajectory tracker (the agent's
``wait`` controller at ``[control] control_hz``) and no robot perception or decision: the world, the drives, the
encoders' check, the scoring and the controller alone.

With ``--stages`` the agent's own CPU time is also shown by stage (wait, A, B, C, D, return: its control ticks and their
CPU per episode, the decisions and corrections within them), beside the rest of the episode (the world, the drives,
the scoring): where the time above the bare step goes.

With ``--before SRC`` (a ``src`` folder of another version, e.g. ``git archive <commit> src | tar -x -C /tmp/old``),
the episodes are played in rounds alternating between that tree and this one, each round in a fresh process for each
(the same seeds for both, so both see the same machine load), and the figures are shown side by side.
"""

from __future__ import annotations

import argparse
import cProfile
import json
import math
import os
import pstats
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pybullet as pb

from ttrobot.agent import Player
from ttrobot.config import load_config
from ttrobot.episode import FollowTrajectory
from ttrobot.rng import episode_streams, throw_seeds
from ttrobot.sim.launcher import Launcher


def bare_steps(player: Player, seed: int, n_steps: int) -> tuple[float, float]:
    """Wall and CPU time (s) of ``n_steps`` bare physics steps of the same scene and ball."""
    w = player.world
    assert w.arm is not None
    p0, v0, w0 = Launcher(player.cfg).sample(episode_streams(seed)[0])
    q = np.asarray(player.cfg.agent.ready_q_rad, float)
    w.arm.reset(q)
    w.arm.hold(q)
    w.launch_ball(p0, v0, w0)
    c = w.client
    t0, c0 = time.perf_counter(), time.thread_time()
    for _ in range(n_steps):
        pb.stepSimulation(physicsClientId=c)
    return time.perf_counter() - t0, time.thread_time() - c0


def _held(player: Player) -> FollowTrajectory:
    """The arm holding the ready pose: the tracker on a trajectory that stays there."""
    q = np.asarray(player.cfg.agent.ready_q_rad, float)
    zero = np.zeros(6)

    try:  # (the tracker's compiled law samples it, as the agent's own hold; an older tree, --before, has none)
        from ttrobot.planning.timing import packed_trajectory  # noqa: PLC0415

        packed: np.ndarray | None = packed_trajectory(q, q, 0.0)
    except ImportError:
        packed = None

    class Stay:
        duration_s = 0.0

        def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            return q, zero, zero

    stay = Stay()
    if packed is not None:
        stay.packed = packed  # type: ignore[attr-defined]
    return FollowTrajectory(player.cfg, player.world, stay)


def play(a: argparse.Namespace, seeds: list[int]) -> tuple[str, dict[str, list[float]]]:
    """Play ``seeds`` (after one warm-up episode): per episode, the episode's and the bare stepping's wall and CPU ms
    and the steps; and the estimator's name."""
    cfg = load_config()
    player = Player(cfg, a.models, estimator=a.estimator)
    if a.hold:
        player.agent = _held(player)  # type: ignore[assignment]
    player.play(seeds[0])  # warm-up (first-use allocations, OMPL's first load)
    out: dict[str, list[float]] = {k: [] for k in ("ep", "ep_cpu", "bare", "bare_cpu", "steps")}
    by_stage: dict[str, list[float]] = {}  # stage -> [ticks, CPU s]
    if a.stages and not a.hold:
        control = player.agent.control

        def timed(t_s: float, samples: object, joints: object) -> object:
            st, c0 = str(player.agent.stage_name), time.thread_time()
            r = control(t_s, samples, joints)  # type: ignore[arg-type]
            acc = by_stage.setdefault(st, [0.0, 0.0])
            acc[0] += 1
            acc[1] += time.thread_time() - c0
            return r

        player.agent.control = timed  # type: ignore[method-assign]
    prof = cProfile.Profile(time.thread_time) if a.profile else None  # CPU time, as the table beside it
    for s in seeds:
        if prof is not None:
            prof.enable()
        t0, c0 = time.perf_counter(), time.thread_time()
        player.play(s)
        dt_ep, cpu_ep = time.perf_counter() - t0, time.thread_time() - c0
        if prof is not None:
            prof.disable()
        n = player.world.step_count
        dt_bare, cpu_bare = bare_steps(player, s, n)
        for k, v in (("ep", dt_ep), ("ep_cpu", cpu_ep), ("bare", dt_bare), ("bare_cpu", cpu_bare)):
            out[k].append(1e3 * v)
        out["steps"].append(float(n))
    player.close()
    if prof is not None:
        pstats.Stats(prof).sort_stats("tottime").print_stats(25)
    if by_stage:
        n, ep_cpu = len(seeds), sum(out["ep_cpu"])
        print(f"the agent's CPU by stage, per episode (mean of {n}):")
        print(f"{'stage':10s}{'ticks':>8s}{'CPU ms':>9s}{'us a tick':>11s}")
        for st, (ticks, cpu) in by_stage.items():
            print(f"{st:10s}{ticks / n:8.1f}{1e3 * cpu / n:9.2f}{1e6 * cpu / ticks:11.1f}")
        agent_ms = 1e3 * sum(c for _, c in by_stage.values()) / n
        print(f"{'agent':10s}{'':8s}{agent_ms:9.2f}   of an episode's {ep_cpu / n:.2f} ms of CPU; the rest (the world, the "
              f"drives, the scoring): {ep_cpu / n - agent_ms:.2f} ms, the bare step {sum(out['bare_cpu']) / n:.2f} ms")
    return player.estimator_name, out


def report(name: str, d: dict[str, list[float]]) -> list[tuple[str, float, float, float, float]]:
    """Rows (label, wall p50, wall p99, cpu p50, cpu p99) of one variant's episodes."""
    e, b, ec, bc, st = (np.array(d[k]) for k in ("ep", "bare", "ep_cpu", "bare_cpu", "steps"))

    def q(x: np.ndarray) -> tuple[float, float]:
        return float(np.percentile(x, 50)), float(np.percentile(x, 99))

    return [("agent episode (ms)", *q(e), *q(ec)), ("bare stepSimulation, same (ms)", *q(b), *q(bc)),
            ("agent episode per step (us)", *q(1e3 * e / st), *q(1e3 * ec / st)),
            ("bare step (us)", *q(1e3 * b / st), *q(1e3 * bc / st)), ("ratio episode / bare", *q(e / b), *q(ec / bc)),
            ("ratio of totals", e.sum() / b.sum(), math.nan, ec.sum() / bc.sum(), math.nan)]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--episodes", type=int, default=60)
    ap.add_argument("--models", type=Path, default=Path("models"))
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--profile", action="store_true", help="also print the top of a cProfile of the episodes")
    ap.add_argument("--estimator", choices=["paper", "tracking"], default=None,
                    help="the agent's striking point estimator (default: the config's [agent] estimator)")
    ap.add_argument("--before", type=Path, default=None, help="a src folder of the version to compare with")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--hold", action="store_true", help="the arm only holds its ready pose (no perception, no decision)")
    ap.add_argument("--stages", action="store_true", help="also the agent's CPU by stage (this tree only)")
    ap.add_argument("--child", default=None, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child is not None:  # one round of one variant: its seeds' figures as one JSON line
        print(json.dumps(play(a, [int(x) for x in a.child.split(",")])))
        return
    seeds = throw_seeds(a.seed, a.episodes)
    load = [os.getloadavg()[0]]
    if a.before is None:
        est, d = play(a, seeds)
        variants = {"this tree": d}
    else:
        per = max(1, a.episodes // a.rounds)
        variants = {"before": {}, "after": {}}
        for r in range(a.rounds):
            chunk = seeds[r * per:(r + 1) * per]
            for name in (("before", "after") if r % 2 == 0 else ("after", "before")):  # alternate who goes first
                env = dict(os.environ)
                if name == "before":
                    env["PYTHONPATH"] = str(a.before) + os.pathsep + env.get("PYTHONPATH", "")
                cmd = [sys.executable, __file__, "--models", str(a.models), "--child", ",".join(map(str, chunk))]
                cmd += ["--estimator", a.estimator] if a.estimator else []
                cmd += ["--hold"] if a.hold else []
                line = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True).stdout.strip().splitlines()[-1]
                est, got = json.loads(line)
                for k, v in got.items():
                    variants[name].setdefault(k, []).extend(v)
            load.append(os.getloadavg()[0])
    n = len(next(iter(variants.values()))["steps"])
    who = "the arm holding its ready pose (--hold)" if a.hold else f"{est} estimator"
    print(f"{n} episodes each, default world, {who}, one process at a time; median "
          f"{np.median(next(iter(variants.values()))['steps']):.0f} physics steps per episode; load average "
          f"{min(load):.1f}-{max(load):.1f} on {os.cpu_count()} cores")
    print("wall time (perf_counter) and, beside it, this thread's CPU time (thread_time: without the waits of a shared machine)")
    print(f"{'':34s}" + "".join(f"{nm + ' ' + k:>22s}" for nm in variants for k in ("wall p50/p99", "cpu p50/p99")))
    rows = {nm: report(nm, d) for nm, d in variants.items()}
    for i, (label, *_) in enumerate(next(iter(rows.values()))):
        cells = ""
        for nm in variants:
            _, w50, w99, c50, c99 = rows[nm][i]
            cells += "".join(f"{f'{x:.2f} / {y:.2f}' if not math.isnan(y) else f'{x:.2f}':>22s}" for x, y in ((w50, w99), (c50, c99)))
        print(f"{label:34s}{cells}")


if __name__ == "__main__":
    main()
