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


class _PathWatch(episode._StrikeWatch):
    """The strike's stop rule, recording the ball's state (step, position, velocity) after every step."""

    paths: list[list[tuple[int, object]]] = []

    def __init__(self, *args: object, **kwargs: object) -> None:
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]
        self.path: list[tuple[int, object]] = []
        _PathWatch.paths.append(self.path)

    def __call__(self, runner: episode.EpisodeRunner) -> bool:
        self.path.append((runner.world.step_count, runner.world.ball_truth_floats()))
        return super().__call__(runner)


@pytest.mark.parametrize("launcher", ["ranges", "whole_table"])
def test_the_late_started_strike_flies_the_full_throws_ball(launcher: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """The strike's arm-world throw started shortly before the swing: the ball's every step before the paddle
    contact is the same floats as in the throw played from the launch, and the strike lands where that one does."""
    from ttrobot.strike.striker import truth_source

    c = with_launcher(load_config(None), launcher)
    monkeypatch.setattr(episode, "_StrikeWatch", _PathWatch)
    late_start = episode._late_start
    with World(c, with_arm=True) as w:
        for seed in (4, 9):
            out = {}
            for mode in ("full", "late"):
                monkeypatch.setattr(episode, "_late_start", late_start if mode == "late" else lambda *_a: None)
                _PathWatch.paths.clear()
                o = episode.strike_episode(c, w, seed, lambda _v, _p: np.array([0.0, -7.5, 2.0]), truth_source())
                assert o.status == "ok" and len(_PathWatch.paths) == 1
                out[mode] = (o, _PathWatch.paths[0])
            (full, full_path), (late, late_path) = out["full"], out["late"]
            assert full.contact and late.contact and full.t_contact_s == late.t_contact_s, seed
            k_contact = round(full.t_contact_s * c.sim.physics_hz)
            k0 = late_path[0][0] - 1  # the late start's step (the first record is after its first step)
            assert full_path[0][0] == 1 and 0 < k0 < k_contact - 20, (seed, k0)  # it did start late, before the swing
            before = dict(full_path)
            late_before = [(k, b) for k, b in late_path if k < k_contact]
            assert late_before and all(before[k] == b for k, b in late_before), seed
            assert np.allclose(full.p_landing_m, late.p_landing_m, rtol=0.0, atol=1e-9), seed
            assert np.allclose(full.qd_contact_rad_s, late.qd_contact_rad_s, rtol=0.0, atol=1e-12), seed


def test_a_spinning_ball_is_struck_from_the_launch() -> None:
    """lab.toml's balls spin at the launch: their look-ahead flies in the arm world, and there is no late start."""
    c = load_config(LAB)
    with World(c, with_arm=True) as w:
        look = episode._look_ahead(c, w, 3, False)
        assert np.any(look.w0 != 0.0) and look.flight is None
        assert episode._late_start(c, w, look.flight, np.zeros(6), 0.4) is None
