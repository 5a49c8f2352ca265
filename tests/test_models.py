"""The one models location: `train` writes MODELS/<what>, `ttrobot models` lists the cards, reproduce trains into it."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from ttrobot.cli import main
from ttrobot.config import load_config
from ttrobot.experiments.reproduce import Sizes, build_steps
from ttrobot.models import list_models


def test_models_lists_both_models_with_their_cards(small_models: tuple[Path, Path], capsys: pytest.CaptureFixture[str]) -> None:
    cfg_path, models = small_models
    entries = list_models(models, load_config(cfg_path))
    assert [e["name"] for e in entries] == ["aim", "residual", "strike"]  # written by `train --models` (the fixture)
    for e in entries:
        assert e["world_matches"] and e["created_utc"].startswith("20") and "parquet" in e["data"]
    assert "landing prediction error" in entries[0]["metrics"]
    assert "MAE z" in entries[1]["metrics"] and "R2" in entries[2]["metrics"]
    assert main(["models", "--models", str(models), "--config", str(cfg_path), "--json"]) == 0
    assert [e["name"] for e in json.loads(capsys.readouterr().out)] == ["aim", "residual", "strike"]


def test_models_in_an_empty_folder_says_how_to_make_them(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["models", "--models", str(tmp_path)]) == 0
    assert "make run" in capsys.readouterr().out


def test_reproduce_trains_into_the_models_folder_that_later_steps_read(tmp_path: Path) -> None:
    steps = build_steps(tmp_path / "out", Sizes.for_throws(100), workers=1, config=None, models=tmp_path / "m")
    train = [s for s in steps if s.argv[:1] == ["train"]]
    m, mp = tmp_path / "m", tmp_path / "m" / "paper"
    # the paper's figures' models (narrow launcher) in MODELS/paper, the default (whole-table) strike and aim planners in MODELS
    assert [s.output for s in train] == [mp / "residual", mp / "strike", mp / "aim", m / "strike", m / "aim"]
    readers = [s for s in steps if "--models" in s.argv]
    assert readers and all(s.argv[s.argv.index("--models") + 1] == str(mp if "ranges" in s.argv else m) for s in readers)
    assert all(s.argv[s.argv.index("--launcher") + 1] in ("ranges", "whole_table") for s in steps)
