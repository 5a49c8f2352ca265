"""`ttrobot evaluate` end to end on tiny models: the JSON's keys, and the same summary with one worker or two."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import pytest
import tomli_w

from ttrobot.cli import main

KEYS = {"throws", "intercepted", "interception_rate", "returned", "return_rate", "landing_error_m", "failures",
        "timing_ms", "collisions", "limit_violations",
        # issue 12: which estimator, the estimate's error against the true crossing, corrections, model conditions
        "estimator", "residual", "hitting_point_error_m", "corrections_per_throw", "timing_ms_extra", "condition_notes",
        # issue 13: playable throws by the simulator's truth (the rates are over them; all_throws: over every throw),
        # and the hands played
        "playable", "unplayable", "all_throws", "hands", "returned_by_hand"}


@pytest.fixture(scope="module")
def small(small_models: tuple[Path, Path]) -> tuple[Path, Path]:
    return small_models


def _evaluate(small: tuple[Path, Path], tmp_path: Path, workers: int, *extra: str) -> dict:
    cfg_path, models = small
    out = tmp_path / f"eval_{workers}{'_'.join(extra)}.json"
    code = main(["evaluate", "--throws", "8", "--seed", "3", "--workers", str(workers), "--models", str(models),
                 "--json", str(out), "--config", str(cfg_path), *extra])
    assert code == 0
    return json.loads(out.read_text())


def test_evaluate_json_has_exactly_the_issue_keys(small: tuple[Path, Path], tmp_path: Path) -> None:
    s = _evaluate(small, tmp_path, 1)
    assert set(s) == KEYS
    assert set(s["timing_ms"]) == {"estimate", "ik", "plan", "strike_velocity", "decision_total", "decision_total_cpu"}
    assert all(set(v) == {"p50", "p99"} for v in s["timing_ms"].values())
    assert set(s["landing_error_m"]) == {"median", "p90", "within_20cm"}
    assert s["throws"] == 8
    assert s["returned"] <= s["intercepted"] <= s["throws"]
    assert s["returned"] + sum(s["failures"].values()) == s["playable"]  # every playable throw is returned or has a reason
    assert 0.0 <= s["interception_rate"] <= 1.0 and s["limit_violations"] == 0 and s["collisions"] == 0
    assert set(s["all_throws"]) == {"interception_rate", "return_rate"} and s["playable"] <= s["throws"]
    assert s["playable"] + sum(s["unplayable"].values()) == s["throws"]


def test_one_worker_and_two_give_the_same_summary(small: tuple[Path, Path], tmp_path: Path) -> None:
    a = _evaluate(small, tmp_path, 1)
    b = _evaluate(small, tmp_path, 2)
    for s in (a, b):
        s.pop("timing_ms")
        s.pop("timing_ms_extra")
    assert a == b


def test_no_residual_ablation_runs_and_missing_models_are_named(small: tuple[Path, Path], tmp_path: Path, capsys) -> None:
    s = _evaluate(small, tmp_path, 1, "--no-residual")
    assert s["throws"] == 8
    cfg_path, _ = small
    code = main(["evaluate", "--throws", "2", "--models", str(tmp_path / "none"), "--config", str(cfg_path),
                 "--estimator", "paper"])
    assert code == 2
    assert "ttrobot train residual" in capsys.readouterr().err
    # the tracking estimator needs no residual (tracking_residual = false): the strike planner is what is missing
    code = main(["evaluate", "--throws", "2", "--models", str(tmp_path / "none"), "--config", str(cfg_path)])
    assert code == 2
    assert "ttrobot train aim" in capsys.readouterr().err


def test_a_model_serves_under_another_camera_and_says_so(small: tuple[Path, Path], tmp_path: Path) -> None:
    cfg_path, models = small
    data = tomllib.loads(cfg_path.read_text())
    data["camera"].update(noise_std_m=0.001, latency_s=0.01)
    noisy = tmp_path / "noisy.toml"
    noisy.write_bytes(tomli_w.dumps(data).encode())
    out = tmp_path / "noisy.json"
    assert main(["evaluate", "--throws", "2", "--seed", "3", "--models", str(models), "--json", str(out),
                 "--config", str(noisy), "--estimator", "paper"]) == 0
    notes = json.loads(out.read_text())["condition_notes"]
    assert "residual model made under camera.noise_std_m: 0.0 -> 0.001" in notes
    assert "strike model made under camera.latency_s: 0.0 -> 0.01" in notes
    data["table"]["restitution"] = 0.8  # physics: refused
    noisy.write_bytes(tomli_w.dumps(data).encode())
    assert main(["evaluate", "--throws", "2", "--models", str(models), "--config", str(noisy)]) == 2


def test_true_crossings_read_from_an_episodes_file_are_those_flown(small: tuple[Path, Path], tmp_path: Path) -> None:
    """The true crossings (each ball flown with no arm) of one evaluation serve another of the same balls, bit for bit:
    the same seed and every config section but the camera; another seed or launcher flies its own."""
    import dataclasses

    from ttrobot.config import load_config, replace
    from ttrobot.experiments import evaluate
    from ttrobot.experiments.episodes import read

    cfg_path, models = small
    cfg = load_config(cfg_path)
    kept = tmp_path / "ev.jsonl"
    evaluate.run(cfg, 3, 4, models_dir=models, episodes_out=kept, show_progress=False)
    head = json.loads(kept.read_text().splitlines()[0])
    assert head["truth_key"] == evaluate.flight_key(cfg, 3)
    flown = [evaluate._true_crossing(cfg, s) for s in evaluate.throw_seeds(3, 4)]
    noisy = replace(cfg, camera=dataclasses.replace(cfg.camera, noise_std_m=0.002))
    assert evaluate.flight_key(noisy, 3) == evaluate.flight_key(cfg, 3)  # the camera does not move the ball
    assert evaluate.load_truths([kept], evaluate.flight_key(noisy, 3), 4) == flown
    (played,) = evaluate.play_many([evaluate.prepare(noisy, models)[0]], 3, 4, show_progress=False, truth_from=[kept])
    assert [(e["crossing_no_arm_m"], e["unplayable_reason"] or "") for e in played] == flown
    assert read(kept, lambda h: True, 4) is not None
    other = dataclasses.replace(cfg, launcher=dataclasses.replace(cfg.launcher, mode="whole_table"))
    assert evaluate.load_truths([kept], evaluate.flight_key(other, 3), 4) is None  # other balls: flown again
    assert evaluate.load_truths([kept], evaluate.flight_key(cfg, 4), 4) is None
    assert evaluate.load_truths([kept], evaluate.flight_key(cfg, 3), 5) is None  # too few kept
