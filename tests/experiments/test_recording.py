"""Rerun recordings: ``demo --rerun`` and ``evaluate --record`` write .rrd files that read back with what the issue asks."""

from __future__ import annotations

from pathlib import Path

import pytest

from ttrobot.cli import main
from ttrobot.experiments.recording import read_recording

NEEDED = {
    "/world/table", "/world/net", "/world/strike_window", "/world/ball/truth", "/world/ball/camera",
    "/estimate/p_s", "/estimate/t_s_s", "/world/paddle/executed", "/agent/stage",
    "/world/target", "/episode/outcome",
    *(f"/arm/joints/executed/J{i}" for i in range(1, 7)), *(f"/arm/joints/planned/J{i}" for i in range(1, 7)),
}


def test_demo_recording_reads_back(small_models: tuple[Path, Path], tmp_path: Path) -> None:
    cfg_path, models = small_models
    out = tmp_path / "demo.rrd"
    assert main(["demo", "--seed", "3", "--rerun", str(out), "--models", str(models), "--config", str(cfg_path)]) == 0
    rows = read_recording(out)
    missing = NEEDED - set(rows)
    assert not missing, f"not recorded: {sorted(missing)}"
    assert any(k.startswith("/world/paddle/planned/") for k in rows)  # the contact-ready move (and the return)
    # the ball's truth every physics step of an episode of at least 0.3 s at 960 Hz; the camera at 240 Hz
    assert rows["/world/ball/truth"] >= 0.3 * 960
    assert rows["/world/ball/truth"] / 4 - 2 <= rows["/world/ball/camera"] <= rows["/world/ball/truth"] / 4 + 2
    assert rows["/arm/joints/executed/J4"] == rows["/world/ball/truth"] + 1  # + the static row of the series' style
    assert rows["/agent/stage"] >= 4  # wait, A, B, C, D, ... as they happen


def test_evaluate_records_chosen_episodes_and_refuses_bad_indices(small_models: tuple[Path, Path], tmp_path: Path,
                                                                  capsys: pytest.CaptureFixture[str]) -> None:
    cfg_path, models = small_models
    base = ["evaluate", "--throws", "3", "--seed", "3", "--models", str(models), "--config", str(cfg_path)]
    assert main([*base, "--record", str(tmp_path / "rec"), "--record-episodes", "0,2"]) == 0
    files = sorted((tmp_path / "rec").glob("*.rrd"))
    assert [f.name.split("_seed")[0] for f in files] == ["episode_0000", "episode_0002"]
    assert "/world/ball/truth" in read_recording(files[1])
    assert main([*base, "--record", str(tmp_path / "rec2"), "--record-episodes", "5"]) == 2
    assert "indices must lie in 0..2" in capsys.readouterr().err
