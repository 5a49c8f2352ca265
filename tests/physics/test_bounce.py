"""The table bounce law, and the simulated table held to it."""

from __future__ import annotations

import numpy as np

from ttrobot.config import Config
from ttrobot.physics.bounce import TableBounce


def test_restitution_and_coulomb_friction() -> None:
    b = TableBounce(0.75, 0.5, 0.02, rolling_cap=False)
    v, _ = b.apply(np.array([-5.0, 0.0, -3.0]))
    assert np.allclose(v, [-5.0 + 0.5 * 1.75 * 3.0, 0.0, 2.25])
    # with the rolling cap (a real table), the slip stops where the contact point rolls: v_t / kappa off
    v, w = TableBounce(0.75, 0.5, 0.02).apply(np.array([-5.0, 0.0, -3.0]))
    assert np.allclose(v[0], -5.0 + 5.0 / 2.5)
    assert np.isclose(v[0] - 0.02 * w[1], 0.0)  # rolling: the contact point at rest


def test_the_simulated_table_bounces_by_the_model(cfg: Config) -> None:
    from ttrobot.sim.world import World

    model = TableBounce.from_config(cfg)
    with World(cfg, with_arm=False) as w:
        for v0 in (np.array([-5.0, 0.2, -2.5]), np.array([-4.0, -0.3, -3.2])):
            w.launch_ball(np.array([1.0, 0.7, 0.25]), v0)
            hist = []
            while w.t < 0.2:
                w.step()
                hist.append(w.ball_truth())
            j = int(np.argmin([p[2] for p, _ in hist]))
            g = cfg.sim.gravity_m_s2 / cfg.sim.physics_hz
            v_in, v_out = hist[j - 3][1].copy(), hist[j + 3][1].copy()
            v_in[2] -= 3 * g
            v_out[2] += 3 * g
            # 0.05 m/s: linear drag over the 6 steps and the contact's step phase (measured spread 0.02)
            assert np.allclose(model.apply(v_in)[0], v_out, atol=0.05), (model.apply(v_in)[0], v_out)
