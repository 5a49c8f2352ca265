"""The reproduction's steps as a graph: a step starts when its inputs are done, never more slots busy than workers."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from ttrobot.config import Config
from ttrobot.errors import TTRobotError
from ttrobot.experiments.reproduce import Sizes, Step, build_steps, run_step
from ttrobot.experiments.schedule import critical_path_s, pick, priorities, run_graph, width


def _simulate(steps: list[Step], slots: int) -> dict[str, tuple[float, float]]:
    """Start and end of each step with the scheduler's own choices and made-up durations (a step's CPU over its width)."""
    prio = priorities(steps, slots)
    t, pending, done, running, at = 0.0, list(steps), set(), [], {}
    while pending or running:
        while True:
            ready = [s for s in pending if all(n in done for n in s.needs)]
            busy = sum(width(s, slots) for _, s in running)
            assert busy <= slots
            nxt = pick(ready, slots - busy, slots, prio)
            if nxt is None:
                break
            pending.remove(nxt)
            running.append((t + 1.0 + len(nxt.name) / width(nxt, slots), nxt))
            at[nxt.name] = (t, running[-1][0])
        running.sort(key=lambda x: x[0])
        t, s = running.pop(0)
        done.add(s.name)
    return at


def test_every_step_waits_for_its_inputs_and_one_process_steps_pair_up(tmp_path: Path) -> None:
    steps = build_steps(tmp_path, Sizes.for_throws(1000), workers=2, config=None)
    w = {s.name: width(s, 2) for s in steps}
    assert w["train aim planner"] == w["Table I"] == 1 and w["evaluate with the residual"] == w["train residual predictor"] == 2
    at = _simulate(steps, 2)
    for s in steps:
        assert all(at[n][1] <= at[s.name][0] for n in s.needs), s.name
    overlaps = [(a, b) for a in at for b in at if a < b and at[a][0] < at[b][1] and at[b][0] < at[a][1]]
    assert overlaps and all(w[a] == w[b] == 1 for a, b in overlaps)  # only one-process steps side by side
    assert max(priorities(steps, 2), key=priorities(steps, 2).get) == "collect residual data"  # the critical path's head


def test_the_critical_path_follows_the_inputs() -> None:
    a, b, c = Step("a", [], Path("a"), seconds=2.0), Step("b", [], Path("b"), seconds=5.0), Step("c", [], Path("c"), seconds=1.0)
    c.needs = ["a"]
    assert critical_path_s([a, b, c]) == (5.0, ["b"])
    c.seconds = 4.0
    assert critical_path_s([a, b, c]) == (6.0, ["a", "c"])


def _throw(tmp_path: Path, name: str, seed: int) -> Step:
    out = tmp_path / f"{name}.json"
    return Step(name, ["throw", "--seed", str(seed), "--json", str(out)], out)


def test_steps_run_side_by_side_keep_their_markers_and_redo_what_reads_a_redone_step(cfg: Config, tmp_path: Path) -> None:
    a, b, c = _throw(tmp_path, "a", 1), _throw(tmp_path, "b", 2), _throw(tmp_path, "c", 3)
    c.needs = ["a"]
    run_graph([a, b, c], cfg, slots=2, force=False, logs=tmp_path / "logs", say=lambda _: None, warm_up=False)
    assert all(s.output.is_file() and not s.skipped and s.cpu_seconds is not None for s in (a, b, c))
    assert a.start_s is not None and b.start_s is not None and a.end_s is not None and c.start_s is not None
    assert b.start_s < a.end_s <= c.start_s  # a and b beside each other, c after a
    serial = _throw(tmp_path / "serial", "a", 1)
    serial.output.parent.mkdir()
    run_step(serial, cfg, force=False)
    assert json.loads(serial.output.read_text()) == json.loads(a.output.read_text())  # the same step either way
    again = [_throw(tmp_path, n, k) for n, k in (("a", 1), ("b", 2), ("c", 3))]
    again[2].needs = ["a"]
    again[0].argv[2] = "1"
    run_graph(again, cfg, slots=2, force=False, logs=tmp_path / "logs", say=lambda _: None, warm_up=False)
    assert all(s.skipped for s in again)
    (tmp_path / ".done-a.json.json").unlink()
    redo = [_throw(tmp_path, n, k) for n, k in (("a", 1), ("b", 2), ("c", 3))]
    redo[2].needs = ["a"]
    run_graph(redo, cfg, slots=2, force=False, logs=tmp_path / "logs", say=lambda _: None, warm_up=False)
    assert [s.skipped for s in redo] == [False, True, False]  # c reads a, made again


def test_a_failed_step_is_named_with_its_log_and_the_others_finish(cfg: Config, tmp_path: Path) -> None:
    bad = Step("bad", ["evaluate", "--throws", "1", "--models", str(tmp_path / "missing"), "--json", str(tmp_path / "m")],
               tmp_path / "m")
    good = _throw(tmp_path, "good", 1)
    with pytest.raises(TTRobotError, match="step 'bad'.*logs"):
        run_graph([bad, good], cfg, slots=2, force=False, logs=tmp_path / "logs", say=lambda _: None, warm_up=False)
    assert good.output.is_file() and not (tmp_path / "m").exists()
    assert "missing" in next((tmp_path / "logs").glob("*bad.log")).read_text()
