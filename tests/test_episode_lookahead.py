"""The strike's look-ahead in the ball-only world gives the very samples and crossing of the arm world's parked throw."""

from __future__ import annotations

import numpy as np
import pytest

from ttrobot import episode
from ttrobot.config import Config, load_config, with_launcher
from ttrobot.sim.world import World

LAB = "configs/lab.toml"  # the spinning ball (Magnus lift, spin decay)


def _same(a: episode._Lookahead, b: episode._Lookahead) -> bool:
    return (len(a.samples) == len(b.samples)
            and all(x.t_s == y.t_s and np.array_equal(x.p_m, y.p_m) for x, y in zip(a.samples, b.samples))
            and (a.truth is None) == (b.truth is None)
            and (a.truth is None or (np.array_equal(a.truth.p_s_m, b.truth.p_s_m) and a.truth.t_s_s == b.truth.t_s_s))
            and all(np.array_equal(x, y) for x, y in zip((a.p0, a.v0, a.w0), (b.p0, b.v0, b.w0))))


@pytest.mark.parametrize("path,launcher", [(None, "ranges"), (None, "whole_table"), (LAB, "whole_table")])
def test_ball_only_look_ahead_is_the_parked_throw(path: str | None, launcher: str) -> None:
    c = with_launcher(load_config(path), launcher)
    with World(c, with_arm=True) as w:
        for seed in (3, 17):
            for need_truth in (False, True):  # two samples; on to the true crossing (past the bounce)
                fast = episode._look_ahead_ball_only(c, w, seed, need_truth, None)
                slow = episode._look_ahead_parked(c, w, seed, need_truth, None)
                assert len(slow.samples) >= 2 and (slow.truth is not None or not need_truth)
                if path == LAB:  # lab.toml's balls spin at the launch: they keep the arm world (episode.py says why)
                    assert fast is None and np.any(slow.w0 != 0.0)
                else:
                    assert fast is not None and _same(fast, slow), (seed, need_truth)
                    assert _same(episode._look_ahead(c, w, seed, need_truth), slow)


def test_a_ball_near_the_parked_arm_is_thrown_with_the_arm(cfg: Config, monkeypatch: pytest.MonkeyPatch) -> None:
    world, _ = episode._ball_world(cfg)
    everywhere = (-np.inf,) * 3 + (np.inf,) * 3
    monkeypatch.setitem(episode._BALL_WORLDS, cfg.hash(), (world, everywhere))
    with World(cfg, with_arm=True) as w:
        assert episode._look_ahead_ball_only(cfg, w, 5, True, None) is None
        assert _same(episode._look_ahead(cfg, w, 5, True), episode._look_ahead_parked(cfg, w, 5, True))
