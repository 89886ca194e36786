"""Run the workflow from tests: through Snakemake's Python API, in a temporary directory."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parents[2]
SNAKEFILE = ROOT / "Snakefile"


def default_interrupt() -> None:
    """A child's SIGINT back at its default (``preexec_fn``): a test run started in the background
    (``.ci/run &``, ``nohup``) inherits SIGINT ignored, and a stage or Snakemake keeps an ignored SIGINT
    ignored, as a background job should, so a test's Ctrl-C would be ignored (the SLURM test's
    Snakemake then never stopped)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def snakemake_env(**extra: str) -> dict:
    """The environment rules run in: the test interpreter's bin first, so `riverstudy` resolves."""
    env = dict(os.environ)
    env["PATH"] = str(Path(sys.executable).parent) + os.pathsep + env.get("PATH", "")
    env.update(extra)
    return env


def run_snakemake_cli(*args: str, cwd: Path | None = None, check: bool = True,
                      env: dict | None = None, snakefile: Path = SNAKEFILE) -> subprocess.CompletedProcess:
    """Snakemake on the repository's Snakefile (or ``snakefile``); ``env``: extra environment variables."""
    command = [sys.executable, "-m", "snakemake", "--snakefile", str(snakefile), *args]
    result = subprocess.run(command, cwd=cwd or ROOT, env=snakemake_env(**(env or {})), capture_output=True,
                            text=True)
    if check and result.returncode != 0:
        raise AssertionError(f"snakemake {' '.join(args)} failed:\n{result.stdout}\n{result.stderr}")
    return result


def run_workflow_api(workdir: Path, configfile: Path | list[Path], targets: list[str] | None = None, cores: int = 2,
                     config_overrides: dict | None = None) -> None:
    """Run the workflow end to end through Snakemake's Python API (``configfile``: one, or several merged
    in order)."""
    from snakemake.api import SnakemakeApi
    from snakemake.settings.types import (
        ConfigSettings,
        DAGSettings,
        OutputSettings,
        ResourceSettings,
        StorageSettings,
    )

    old_path = os.environ.get("PATH", "")
    os.environ["PATH"] = snakemake_env()["PATH"]
    try:
        with SnakemakeApi(OutputSettings(quiet=None)) as api:
            workflow = api.workflow(
                snakefile=SNAKEFILE,
                workdir=workdir,
                config_settings=ConfigSettings(configfiles=list(configfile) if isinstance(configfile, (list, tuple))
                                               else [configfile], config=config_overrides or {}),
                resource_settings=ResourceSettings(cores=cores),
                storage_settings=StorageSettings(),
            )
            dag = workflow.dag(DAGSettings(targets=set(targets or [])))
            dag.execute_workflow(executor="local")
    finally:
        os.environ["PATH"] = old_path


def planned_jobs(output: str) -> dict[str, int]:
    """The job stats of a dry run's output: rule -> number of jobs (empty when nothing is to be done)."""
    if "Job stats:" not in output:
        assert "Nothing to be done" in output, output
        return {}
    jobs = {}
    for line in output.split("Job stats:", 1)[1].splitlines()[3:]:
        parts = line.split()
        if len(parts) != 2 or parts[0] == "total":
            break
        jobs[parts[0]] = int(parts[1])
    return jobs


def planned_reasons(output: str) -> dict[str, set[str]]:
    """The reasons section of a dry run's output: why -> the rules run for it."""
    reasons: dict[str, set[str]] = {}
    why = None
    for line in output.split("\nReasons:\n", 1)[1].splitlines()[1:]:
        if line.startswith(" " * 8) and why is not None:
            reasons[why] |= {rule.strip() for rule in line.split(",")}
        elif line.startswith(" " * 4) and line.rstrip().endswith(":"):
            why = line.strip().removesuffix(":")
            reasons[why] = set()
        else:
            break
    return reasons


# Columns that measure the run, not the study: wall times, memory, and what is derived from them
# (Table 1's "our time [s]", speed-ups and the correction's share of method B's time; the
# paper's own numbers go with them, harmlessly).
MACHINE_COLUMNS = re.compile(r"wall_time|_s$|rss|memory|speedup|speed-up|time \[s\]|seconds|share|/ method B",
                             re.IGNORECASE)


def comparable_table(path: Path) -> pd.DataFrame:
    """A study CSV without its provenance comment lines and without the columns that measure the machine."""
    table = pd.read_csv(path, comment="#")
    return table[[c for c in table.columns if not MACHINE_COLUMNS.search(c)]]


def study_tables(results: Path) -> list[Path]:
    """Every CSV under a study's ``tables/``, ``metrics/`` and ``sweep/``, relative to ``results/<study>``."""
    folders = [results / "tables", results / "metrics", results / "sweep"]
    return sorted(path.relative_to(results) for folder in folders for path in folder.rglob("*.csv"))


def assert_same_tables(results: Path, expected: Path) -> list[Path]:
    """The same CSVs in both studies, with exactly the same rows and values, timing columns aside."""
    tables = study_tables(expected)
    assert tables == study_tables(results)
    for relative in tables:
        want, got = comparable_table(expected / relative), comparable_table(results / relative)
        assert len(want.columns) > 0 and len(want) > 0, relative
        pd.testing.assert_frame_equal(got, want, check_exact=True, obj=str(relative))
    return tables
