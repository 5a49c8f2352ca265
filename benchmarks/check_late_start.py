"""Our own measurement: how long a settle the strike data's late start needs (``episode.LATE_START_SETTLE_S``).

Run: .venv/bin/python benchmarks/check_late_start.py [--strikes 40] [--seed 7]

Each strike is played twice on one seed: from the launch (the arm set at ``q_ready`` before it and held there by its
motors through the whole flight) and late started with each settle tried (the arm set at ``q_ready`` at rest that long
before the swing's trigger, the ball placed at its state there). Printed per settle: the largest differences of the
encoders' reading at the trigger (the first control tick at or after it) and at the contact, and of the landing
points, over the strikes that were late started; and the share of strikes late started.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from ttrobot import episode
from ttrobot.config import load_config, with_launcher
from ttrobot.sim.world import World
from ttrobot.strike.striker import Striker, estimator_source, random_omega_rule, strike_streams, tracking_source

SETTLES_S = (0.0021, 0.005, 0.01, 0.02, 0.04)
_STARTED = [0]


class _Recording(Striker):
    """The striker, recording the encoders' reading at the first control tick at or after its trigger."""

    at_trigger: list[Any] = []

    def control(self, t_s: float, samples: Any, joints: Any) -> np.ndarray:
        s = self.ctrl.schedule_
        if s is not None and t_s >= s.t_trigger_s and self.ctrl.swing_started_s is None:
            _Recording.at_trigger.append((joints.q_rad.copy(), joints.qd_rad_s.copy()))
        return super().control(t_s, samples, joints)


def _play(cfg: Any, world: World, seeds: range, source: Any, late: bool) -> list[tuple[Any, Any]]:
    """Each strike's outcome and the reading at its trigger (None where the swing did not run)."""
    out = []
    real = episode._late_start

    def counted(*args: Any) -> Any:
        got = real(*args)
        _STARTED[0] += got is not None
        return got

    episode._late_start = counted if late else (lambda *_a: None)  # type: ignore[assignment]
    try:
        for s in seeds:
            _Recording.at_trigger.clear()
            o = episode.strike_episode(cfg, world, s, random_omega_rule(cfg, strike_streams(s)[2]), source)
            out.append((o, _Recording.at_trigger[0] if _Recording.at_trigger else None))
    finally:
        episode._late_start = real  # type: ignore[assignment]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--strikes", type=int, default=40)
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--estimator", type=Path, default=Path("models/paper/residual"))
    a = ap.parse_args()
    episode.Striker = _Recording  # type: ignore[misc]
    seeds = range(a.seed * 100_000, a.seed * 100_000 + a.strikes)
    for launcher in ("ranges", "whole_table"):
        cfg = with_launcher(load_config(None), launcher)
        source = tracking_source(cfg) if launcher == "whole_table" else estimator_source(a.estimator, cfg)
        with World(cfg, with_arm=True) as world:
            full = _play(cfg, world, seeds, source, late=False)
            moved = max(float(np.abs(r[0] - o.q_ready_rad).max()) for o, r in full if r is not None)
            print(f"{launcher}: {len(full)} strikes; from the launch, |q - q_ready| at the trigger <= {moved:.1e} rad")
            for settle in SETTLES_S:
                episode.LATE_START_SETTLE_S = settle
                _STARTED[0] = 0
                late = _play(cfg, world, seeds, source, late=True)
                dq = dqd = dqdc = dland = 0.0
                n = 0
                for (o1, r1), (o2, r2) in zip(full, late):
                    if r1 is None or r2 is None:
                        continue
                    n += 1
                    dq, dqd = max(dq, float(np.abs(r1[0] - r2[0]).max())), max(dqd, float(np.abs(r1[1] - r2[1]).max()))
                    if o1.contact and o2.contact:
                        dqdc = max(dqdc, float(np.abs(o1.qd_contact_rad_s - o2.qd_contact_rad_s).max()))
                    if o1.landing_kind != "none" and o2.landing_kind != "none":
                        dland = max(dland, float(np.linalg.norm(o1.p_landing_m - o2.p_landing_m)))
                print(f"  settle {1e3 * settle:5.1f} ms: at the trigger max |dq| {dq:.1e} rad, |dqd| {dqd:.1e} rad/s; "
                      f"at the contact |dqd| {dqdc:.1e} rad/s; landings <= {1e3 * dland:.1e} mm "
                      f"({n} swings, {_STARTED[0]} late started)")


if __name__ == "__main__":
    main()
