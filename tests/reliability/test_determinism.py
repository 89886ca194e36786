"""Issue 9, item 5: the whole tiny study run twice with the same seed gives identical tables.

The first run is the session's ``tiny_study`` (tests/conftest.py, shared with the workflow
tests); the second runs in another directory. Every CSV under ``tables/`` and ``metrics/``
and every sweep-point summary must hold the same rows and the same values, except the columns
that measure the machine rather than the study (wall times, peak memory, speed-ups and costs
derived from them); provenance comment lines (``# created: ...``) are skipped. Values are
compared exactly: the pipeline is deterministic at a fixed thread count.
"""

from __future__ import annotations

import re
from pathlib import Path

import pandas as pd
import pytest

from tests.workflow.helpers import ROOT, run_workflow_api

# Columns that measure the run, not the study: wall times, memory, and what is derived from them
# (Table 1's "our time [s]", speed-ups and the correction's share of method B's time; the
# paper's own numbers go with them, harmlessly).
MACHINE_COLUMNS = re.compile(r"wall_time|_s$|rss|memory|speedup|speed-up|time \[s\]|seconds|share", re.IGNORECASE)


def _comparable(path: Path) -> pd.DataFrame:
    table = pd.read_csv(path, comment="#")
    return table[[c for c in table.columns if not MACHINE_COLUMNS.search(c)]]


def _tables(results: Path) -> list[Path]:
    folders = [results / "tables", results / "metrics", results / "sweep"]
    return sorted(path.relative_to(results) for folder in folders for path in folder.rglob("*.csv"))


@pytest.mark.slow
def test_the_tiny_study_twice_gives_identical_tables(tiny_study, tmp_path):
    second = tmp_path / "second"
    second.mkdir()
    run_workflow_api(second, ROOT / "workflows" / "config" / "tiny.yaml")
    first_results, second_results = tiny_study / "results" / "tiny", second / "results" / "tiny"
    tables = _tables(first_results)
    assert tables == _tables(second_results)
    assert Path("tables/summary.csv") in tables and Path("tables/sweep.csv") in tables
    assert sum(1 for path in tables if path.parts[0] == "metrics") >= 8
    for relative in tables:
        first, again = _comparable(first_results / relative), _comparable(second_results / relative)
        assert len(first.columns) > 0 and len(first) > 0, relative
        pd.testing.assert_frame_equal(again, first, check_exact=True, obj=str(relative))
