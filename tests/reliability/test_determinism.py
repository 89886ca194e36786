"""Issue 9, item 5: the whole tiny study run twice with the same seed gives identical tables.

The first run is the session's ``tiny_study`` (tests/conftest.py, shared with the workflow
tests); the second runs in another directory, up to the tables. Every CSV under ``tables/`` and ``metrics/``
and every sweep-point summary must hold the same rows and the same values, except the columns
that measure the machine rather than the study (wall times, peak memory, speed-ups and costs
derived from them); provenance comment lines (``# created: ...``) are skipped. Values are
compared exactly: the pipeline is deterministic at a fixed thread count.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.workflow.helpers import ROOT, assert_same_tables, run_workflow_api


@pytest.mark.slow
def test_the_tiny_study_twice_gives_identical_tables(tiny_study, tmp_path):
    second = tmp_path / "second"
    second.mkdir()
    # every table (the renders, figures and report read them and add no number of their own)
    tables = ["summary.csv", "sweep.csv", "table1.csv", "stability.csv"]
    run_workflow_api(second, ROOT / "workflows" / "config" / "tiny.yaml",
                     [f"results/tiny/tables/{name}" for name in tables])
    tables = assert_same_tables(second / "results" / "tiny", tiny_study / "results" / "tiny")
    assert Path("tables/summary.csv") in tables and Path("tables/sweep.csv") in tables
    assert sum(1 for path in tables if path.parts[0] == "metrics") >= 8
