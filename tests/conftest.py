"""Shared fixtures: the default config, loaded once, and small trained models, made once per test session."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest
import tomli_w

from ttrobot.cli import main
from ttrobot.config import DEFAULT_CONFIG_PATH, Config, load_config, with_launcher


@pytest.fixture(scope="session")
def cfg() -> Config:
    """The paper's world with the paper's narrow launcher (``--launcher ranges``): the suite's pinned flights and
    episodes were made with it, and it is what the paper's figures use; whole-table tests build their own."""
    return with_launcher(load_config(), "ranges")


@pytest.fixture(scope="session")
def small_models(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """A config with small training settings (the world unchanged) and models trained on small data: (config, models dir)."""
    d = tmp_path_factory.mktemp("small_models")
    data = tomllib.loads(DEFAULT_CONFIG_PATH.read_text())
    data["estimation"].update(hidden_widths=[16], lbfgs_iterations=200, test_throws=40)
    data["strike"]["n_estimators"] = 20
    # half the 60 strikes at the base pose (the forest's ~25 rows), the aim planner small and quick to fit
    data["strike"].update(aim_base_share=0.5, aim_hidden=16, aim_epochs=300, aim_ensemble=1)
    data["launcher"]["mode"] = "ranges"  # the paper's launcher, as in reproduce's paper steps
    cfg_path = d / "small.toml"
    cfg_path.write_bytes(tomli_w.dumps(data).encode())
    c = ["--config", str(cfg_path)]
    m = d / "models"
    assert main(["collect", "residual", "--throws", "300", "--seed", "0", "--out", str(d / "res.parquet"), *c]) == 0
    assert main(["train", "residual", "--data", str(d / "res.parquet"), "--models", str(m), *c]) == 0
    assert main(["collect", "strike", "--throws", "60", "--seed", "1", "--out", str(d / "strike.parquet"),
                 "--strike-point", "estimator", "--models", str(m), *c]) == 0
    assert main(["train", "strike", "--data", str(d / "strike.parquet"), "--models", str(m), *c]) == 0
    assert main(["train", "aim", "--data", str(d / "strike.parquet"), "--models", str(m), *c]) == 0
    return cfg_path, m
