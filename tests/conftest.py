"""Shared fixtures: the validated configs, small terrains and the tiny study run once per session."""

from __future__ import annotations

from pathlib import Path

import pytest

from riverstudy.config import load_config, validate_config
from riverstudy.terrain.from_config import terrain_from_config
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
    return terrain_from_config(default_config, "base")


@pytest.fixture(scope="session")
def tiny_study(tmp_path_factory) -> Path:
    """The whole tiny study (with its two-point sweep), run once through the Python API.

    Shared by the workflow tests and the reliability tests (determinism, interrupted runs):
    the suite pays for one tiny study, not one per folder.
    """
    from tests.workflow.helpers import run_workflow_api

    workdir = tmp_path_factory.mktemp("tiny")
    run_workflow_api(workdir, CONFIG_DIR / "tiny.yaml")
    return workdir
