"""Run the workflow from tests: through Snakemake's Python API, in a temporary directory."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SNAKEFILE = ROOT / "Snakefile"


def snakemake_env() -> dict:
    """The environment rules run in: the test interpreter's bin first, so `riverstudy` resolves."""
    env = dict(os.environ)
    env["PATH"] = str(Path(sys.executable).parent) + os.pathsep + env.get("PATH", "")
    return env


def run_snakemake_cli(*args: str, cwd: Path | None = None, check: bool = True) -> subprocess.CompletedProcess:
    command = [sys.executable, "-m", "snakemake", "--snakefile", str(SNAKEFILE), *args]
    result = subprocess.run(command, cwd=cwd or ROOT, env=snakemake_env(), capture_output=True, text=True)
    if check and result.returncode != 0:
        raise AssertionError(f"snakemake {' '.join(args)} failed:\n{result.stdout}\n{result.stderr}")
    return result


def run_workflow_api(workdir: Path, configfile: Path, targets: list[str] | None = None, cores: int = 2,
                     config_overrides: dict | None = None) -> None:
    """Run the workflow end to end through Snakemake's Python API."""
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
                config_settings=ConfigSettings(configfiles=[configfile], config=config_overrides or {}),
                resource_settings=ResourceSettings(cores=cores),
                storage_settings=StorageSettings(),
            )
            dag = workflow.dag(DAGSettings(targets=set(targets or [])))
            dag.execute_workflow(executor="local")
    finally:
        os.environ["PATH"] = old_path
