"""A backhand strike is the mirror image of a forehand strike: the same ball mirrored, the swing mirrored, the landing mirrored."""

from __future__ import annotations

import dataclasses

import numpy as np

from ttrobot.config import Config
from ttrobot.episode import strike_episode
from ttrobot.planning.hands import Hand
from ttrobot.sim.world import World
from ttrobot.strike.striker import truth_source


def _one_ball(cfg: Config, y: float, vy: float) -> Config:
    lc = dataclasses.replace(cfg.launcher, mode="ranges", x_m=(2.7, 2.7), y_m=(y, y), z_m=(0.55, 0.55),
                             vx_m_s=(-5.8, -5.8), vy_m_s=(vy, vy), vz_m_s=(0.1, 0.1))
    return dataclasses.replace(cfg, launcher=lc)


def test_backhand_strike_lands_at_the_mirror_of_the_forehand_strike(cfg: Config) -> None:
    c = cfg.arm.base_xyz_m[1]
    fore_cfg, back_cfg = _one_ball(cfg, 1.10, 0.05), _one_ball(cfg, 2 * c - 1.10, -0.05)
    omega = np.array([13.0, -1.0, 0.0])  # a forehand's velocities; the backhand swings their mirror
    out = {}
    for name, c_ in (("fore", fore_cfg), ("back", back_cfg)):
        with World(c_, with_arm=True) as w:
            out[name] = strike_episode(c_, w, 5, lambda _v, _p: omega.copy(), truth_source())
    f, b = out["fore"], out["back"]
    assert f.hand is Hand.FOREHAND and b.hand is Hand.BACKHAND
    assert f.status == b.status == "ok" and f.contact and b.contact
    assert np.allclose(b.omega_requested_rad_s, omega * [-1.0, 1.0, -1.0])
    assert f.on_opponent_half and b.on_opponent_half
    # Bullet's contact solver is not bit-for-bit mirror-symmetric (measured: 0.02 mm apart); a millimetre covers it,
    # against landings ~0.05 m apart for 1 rad/s of J5
    assert abs(b.p_landing_m[0] - f.p_landing_m[0]) < 0.001
    assert abs(b.p_landing_m[1] - (2 * c - f.p_landing_m[1])) < 0.001
