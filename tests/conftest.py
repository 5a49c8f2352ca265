"""Shared fixtures: the default config, loaded once."""

from __future__ import annotations

import pytest

from ttrobot.config import Config, load_config


@pytest.fixture(scope="session")
def cfg() -> Config:
    return load_config()
