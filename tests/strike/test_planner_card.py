"""A strike planner's card lists every file with its SHA-256; without the list, or with a foreign file, it is refused."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from ttrobot.config import Config
from ttrobot.errors import ModelError
from ttrobot.strike.planner import CARD_FILE, ONNX_FILE, SKOPS_FILE, StrikeVelocityPlanner, load_sklearn_forest


def _copy(planner_dir: Path, tmp_path: Path, edit) -> Path:
    d = tmp_path / "m"
    shutil.copytree(planner_dir, d)
    card = json.loads((d / CARD_FILE).read_text())
    edit(card)
    (d / CARD_FILE).write_text(json.dumps(card))
    return d


def test_card_lists_both_files_with_their_hashes(planner_dir: Path) -> None:
    card = json.loads((planner_dir / CARD_FILE).read_text())
    assert sorted(card["files"]) == [ONNX_FILE, SKOPS_FILE]
    assert all(len(h) == 64 for h in card["files"].values())


@pytest.mark.parametrize("edit,match", [
    (lambda c: c.pop("files"), "does not list the model's files"),
    (lambda c: c.update(files=[]), "does not list the model's files"),
    (lambda c: c["files"].pop(ONNX_FILE), f"does not list {ONNX_FILE}"),
], ids=["no files", "empty list", "onnx not listed"])
def test_a_card_without_the_file_list_is_refused(small_cfg: Config, planner_dir: Path, tmp_path: Path, edit, match: str) -> None:
    d = _copy(planner_dir, tmp_path, edit)
    with pytest.raises(ModelError, match=match):
        StrikeVelocityPlanner.load(d, small_cfg)
    with pytest.raises(ModelError, match=match):
        load_sklearn_forest(d, small_cfg)


def test_a_foreign_onnx_is_refused(small_cfg: Config, planner_dir: Path, tmp_path: Path) -> None:
    from skl2onnx import convert_sklearn
    from skl2onnx.common.data_types import FloatTensorType
    from sklearn.linear_model import LinearRegression

    d = _copy(planner_dir, tmp_path, lambda c: None)
    import numpy as np

    lr = LinearRegression().fit(np.zeros((4, 8)) + np.arange(4)[:, None], np.zeros((4, 3)))
    (d / ONNX_FILE).write_bytes(convert_sklearn(lr, initial_types=[("X", FloatTensorType([None, 8]))]).SerializeToString())
    with pytest.raises(ModelError, match="damaged or foreign"):
        StrikeVelocityPlanner.load(d, small_cfg)
