"""The episode loop's quiet ticks (the agent's tracker alone, its call skipped; compiled with the drives' command where
the world's step is) play the same episode as calling the agent at every tick."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

import ttrobot.agent as agent_mod
from ttrobot.agent import Player
from ttrobot.config import load_config


def _less_times(res: Any) -> dict[str, Any]:
    """An episode's result as a dict, less the agent's measured times (which differ from run to run), and whether a
    correction's wall time passed its budget (a measured time too)."""
    d = res.__dict__.copy()
    rec = dict(d.pop("agent"))
    for k in ("timings_ms", "charged_ms", "correction_ms", "correction_cpu_ms", "stage_a_work_ms", "over_budget"):
        rec.pop(k, None)
    d["agent_rest"] = rec
    return d


def _play(player: Player, seed: int, quiet: bool) -> tuple[Any, list[tuple[float, ...]], int]:
    """One episode, the arm's joint angles after every step, and how many ticks were quiet."""
    world = player.world
    states: list[tuple[float, ...]] = []
    ticks = [0, 0]
    ag = player.agent
    calls = ag.control

    def counted(*a: Any) -> Any:
        ticks[1] += 1
        return calls(*a)

    ag.control = counted  # type: ignore[method-assign]
    if not quiet:
        ag._quiet = lambda t_s, n: (-math.inf, True)  # type: ignore[method-assign]
    try:
        res = player.play(seed, on_step=lambda w: states.append(tuple(w.arm.state().q_rad.tolist())))
    finally:
        del ag.control
        if not quiet:
            del ag._quiet
    ticks[0] = math.ceil(world.step_count / 2)
    return res, states, ticks[0] - ticks[1]


def test_quiet_ticks_play_the_same_episode(small_models: tuple[Path, Path]) -> None:
    cfg_path, models = small_models
    cfg = load_config(cfg_path)
    player = Player(cfg, models)
    try:
        for seed in (3, 8):
            loud, s_loud, n_loud = _play(player, seed, quiet=False)
            quiet, s_quiet, n_quiet = _play(player, seed, quiet=True)
            assert n_loud == 0 and n_quiet > 0.3 * len(s_quiet) / 2  # most ticks were quiet (the test could fail)
            assert s_quiet == s_loud  # every step's joint angles, to the last bit
            assert _less_times(loud) == _less_times(quiet)
    finally:
        player.close()


def test_compiled_quiet_stretches_play_the_same_episode(small_models: tuple[Path, Path]) -> None:
    """The plain loop (evaluate's) makes the quiet stretches in compiled loops (:meth:`EpisodeRunner.quiet_steps`):
    the same episode, to the last bit, as the agent called at every tick."""
    from ttrobot.episode import EpisodeRunner

    cfg_path, models = small_models
    cfg = load_config(cfg_path)
    player = Player(cfg, models)
    made = [0]
    orig = EpisodeRunner.quiet_steps

    def counted(self: EpisodeRunner, agent: Any, n_max: int = 512) -> int:
        k = orig(self, agent, n_max)
        made[0] += k
        return k

    try:
        for seed in (3, 8, 21):
            ag = player.agent
            ag._quiet = lambda t_s, n: (-math.inf, True)  # type: ignore[method-assign]
            EpisodeRunner.quiet_steps = lambda self, agent, n_max=512: 0  # type: ignore[method-assign,assignment]
            try:  # the agent called at every tick, every step Python's
                loud = player.play(seed)
            finally:
                del ag._quiet
                EpisodeRunner.quiet_steps = orig  # type: ignore[method-assign]
            q_loud, n_loud = player.world.arm.state().q_rad.tolist(), player.world.step_count
            EpisodeRunner.quiet_steps = counted  # type: ignore[method-assign]
            made[0] = 0
            try:
                quiet = player.play(seed)
            finally:
                EpisodeRunner.quiet_steps = orig  # type: ignore[method-assign]
            assert made[0] > 0.3 * player.world.step_count  # most steps were compiled loops' (the test could fail)
            assert (player.world.arm.state().q_rad.tolist(), player.world.step_count) == (q_loud, n_loud)
            assert _less_times(loud) == _less_times(quiet)
    finally:
        player.close()


def test_a_quiet_window_ends_at_each_stage_clock() -> None:
    """The rule's ends, read from the agent's own clocks (a made-up agent state)."""
    ag = object.__new__(agent_mod.Agent)
    ag._pending, ag.tracks, ag._est = None, True, None
    ag._n_seen, ag._t_next_decision, ag._t_next_correction = 3, 0.5, 0.7
    ag.stage_name = agent_mod.Stage.WAIT
    assert ag._quiet(0.4, 3) == (0.5, False)  # the decision's period holds a new sample back
    assert ag._quiet(0.6, 3) == (math.inf, True)  # then a new sample ends it
    ag._pending = (0.45, None)
    assert ag._quiet(0.4, 3) == (0.45, False)  # a correction's estimate taking effect (outside stage B)
    ag.stage_name, ag._pending = agent_mod.Stage.D, None
    assert ag._quiet(0.4, 3)[0] == -math.inf  # the hitting controller's ticks are never quiet
    ag.stage_name, ag._t_go = agent_mod.Stage.A, 0.42
    assert ag._quiet(0.4, 3) == (0.42, False)
    assert np.isfinite(ag._quiet(0.4, 3)[0])
