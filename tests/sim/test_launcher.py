"""The launcher's two modes: the whole-table launcher's balls are all playable, over the window; ``ranges`` is unchanged."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ttrobot.config import Config, load_config, with_launcher
from ttrobot.errors import ConfigError
from ttrobot.rng import make_rng, throw_seeds
from ttrobot.sim.launcher import Launcher
from ttrobot.sim.throw import run_throw
from ttrobot.sim.validation import unplayable_reason
from ttrobot.sim.world import World

LAB = "src/ttrobot/configs/lab.toml"


def _crossings(cfg: Config, throws: int) -> tuple[list[str], np.ndarray, np.ndarray]:
    reasons, crossings, speeds = [], [], []
    with World(cfg, with_arm=False) as w:
        for s in throw_seeds(11, throws):
            res = run_throw(cfg, make_rng(s), w, stop_after_crossing=True)
            c = res.plane_crossing
            before = [e for e in res.contacts if c is None or e.t_s <= c.t_s]
            reasons.append(unplayable_reason([e.kind for e in before], [e.p_m for e in before if e.kind == "ball-table"],
                                             None if c is None else c.p_m, cfg))
            crossings.append(np.full(3, np.nan) if c is None else c.p_m)
            speeds.append(float(np.linalg.norm(res.v0)))
    return reasons, np.array(crossings), np.array(speeds)


@pytest.mark.parametrize("path", [None, LAB])
def test_whole_table_balls_are_playable_over_the_window(path: str | None) -> None:
    cfg = with_launcher(load_config(path), "whole_table")
    reasons, c, speeds = _crossings(cfg, 16)
    assert reasons == [""] * 16  # in the simulator: no net, one bounce on the robot's half, crossing inside the window
    lc, sw = cfg.launcher, cfg.strike_window
    assert np.all((speeds >= lc.whole_speed_m_s[0]) & (speeds <= lc.whole_speed_m_s[1]))
    # the whole window, not a slice: 16 crossings span most of its width and height (the narrow launcher's: y >= 0.47, z <= 0.30)
    assert np.ptp(c[:, 1]) > 0.6 * (sw.y_max_m - sw.y_min_m)
    assert np.ptp(c[:, 2]) > 0.5 * (sw.z_max_m - sw.z_min_m)
    assert c[:, 1].min() < 0.45 and c[:, 2].max() > 0.32


def test_the_narrow_preset_is_the_papers_launcher(cfg: Config) -> None:
    assert cfg.launcher.mode == "ranges"
    p0, v0, _ = Launcher(cfg).sample(make_rng(3))
    lo = np.array([cfg.launcher.x_m[0], cfg.launcher.y_m[0], cfg.launcher.z_m[0]])
    hi = np.array([cfg.launcher.x_m[1], cfg.launcher.y_m[1], cfg.launcher.z_m[1]])
    assert np.all((p0 >= lo) & (p0 <= hi)) and cfg.launcher.vx_m_s[0] <= v0[0] <= cfg.launcher.vx_m_s[1]
    assert load_config().launcher.mode == "whole_table"  # the default
    assert with_launcher(load_config(), "ranges").world_hash() == load_config().world_hash()  # a condition, not physics


def test_whole_table_needs_the_world_and_a_known_mode() -> None:
    c = load_config()
    with pytest.raises(ConfigError, match="whole config"):
        Launcher(c.launcher)
    with pytest.raises(ConfigError, match="launcher.mode"):
        dataclasses.replace(c.launcher, mode="everywhere")
    with pytest.raises(ConfigError, match="whole_bounce_x_m"):
        dataclasses.replace(c, launcher=dataclasses.replace(c.launcher, whole_bounce_x_m=(0.3, 1.0)))


def test_whole_table_gives_up_with_a_message() -> None:
    c = load_config()
    impossible = dataclasses.replace(c, launcher=dataclasses.replace(c.launcher, whole_speed_m_s=(20.0, 21.0), whole_max_draws=5))
    with pytest.raises(ConfigError, match="no throw in 5 draws"):
        Launcher(impossible).sample(make_rng(0))


@pytest.mark.parametrize(("kinds", "points", "crossing", "why"), [
    (["ball-table"], [(0.9, 0.7, 0.02)], (0.4, 0.7, 0.25), ""),
    (["ball-net", "ball-table"], [(0.9, 0.7, 0.02)], (0.4, 0.7, 0.25), "net"),
    ([], [], (0.4, 0.7, 0.25), "0 bounces before the plane"),
    (["ball-table", "ball-table"], [(1.9, 0.7, 0.02), (0.9, 0.7, 0.02)], (0.4, 0.7, 0.25), "2 bounces before the plane"),
    (["ball-table"], [(1.6, 0.7, 0.02)], (0.4, 0.7, 0.25), "bounce not on the robot's half"),
    (["ball-table"], [(0.9, 0.7, 0.02)], None, "never crossed the plane"),
    (["ball-table"], [(0.9, 0.2, 0.02)], (0.4, 0.25, 0.25), "crossed outside the strike window"),
    (["ball-table"], [(0.9, 0.7, 0.02)], (0.4, 0.7, 0.55), "crossed outside the strike window"),
])
def test_playable_judgement(cfg: Config, kinds: list[str], points: list[tuple[float, float, float]],
                            crossing: tuple[float, float, float] | None, why: str) -> None:
    c = None if crossing is None else np.array(crossing)
    assert unplayable_reason(kinds, [np.array(p) for p in points], c, cfg) == why
