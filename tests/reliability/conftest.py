"""Fixtures of the reliability tests: one set of small valid inputs, built once per session."""

from __future__ import annotations

import pytest

from tests.reliability.inputs import Inputs, build_inputs


@pytest.fixture(scope="session")
def inputs(tmp_path_factory) -> Inputs:
    return build_inputs(tmp_path_factory.mktemp("reliability_inputs"))
