"""Landing targets: the opponent's half is accepted, everything else refused; experiments draw inside the margin."""

from __future__ import annotations

import numpy as np
import pytest

from ttrobot.config import Config
from ttrobot.errors import InputError
from ttrobot.strike.targets import check_target, opponent_half, target_region


def test_opponent_half_accepted(cfg: Config) -> None:
    half = opponent_half(cfg)
    for p in ([half.x_min_m + 1e-6, 0.0], [cfg.table.length_m, cfg.table.width_m], [2.0, 0.7]):
        assert np.array_equal(check_target(cfg, p), np.asarray(p, float))


@pytest.mark.parametrize("p,msg", [([0.5, 0.7], "own half"), ([1.35, 0.7], "own half"), ([2.8, 0.7], "off the table"),
                                   ([2.0, -0.01], "off the table"), ([np.inf, 0.7], "finite")])
def test_refused_with_a_clear_message(cfg: Config, p: list[float], msg: str) -> None:
    with pytest.raises(InputError, match=msg):
        check_target(cfg, p)


def test_targets_drawn_inside_the_margin(cfg: Config) -> None:
    region = target_region(cfg)
    pts = region.sample(np.random.default_rng(0), 2000)
    m = cfg.strike.target_margin_m
    assert pts[:, 0].min() >= cfg.table.length_m / 2 + m and pts[:, 0].max() <= cfg.table.length_m - m
    assert pts[:, 1].min() >= m and pts[:, 1].max() <= cfg.table.width_m - m
    for p in pts[:50]:
        check_target(cfg, p)
