"""Shared fixtures: the validated configs and small terrains."""

from __future__ import annotations

from pathlib import Path

import pytest

from riverstudy.config import load_config, validate_config
from riverstudy.terrain.generate import RiverTerrain

ROOT = Path(__file__).resolve().parent.parent
CONFIG_DIR = ROOT / "workflows" / "config"


@pytest.fixture(scope="session")
def repo_root() -> Path:
    return ROOT


@pytest.fixture(scope="session")
def tiny_config() -> dict:
    return load_config(CONFIG_DIR / "tiny.yaml")


@pytest.fixture(scope="session")
def default_config() -> dict:
    return validate_config({"study": {"name": "test"}, "terrain": {}})


@pytest.fixture(scope="session")
def base_terrain(default_config) -> RiverTerrain:
    return RiverTerrain(default_config["terrain"])
