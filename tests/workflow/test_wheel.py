"""A non-editable install (a wheel in a fresh venv) loads configs and runs the stages.

The package used to read its config schema from ``workflows/`` beside the package, which a
wheel does not have; these tests build the wheel from this checkout, install it into a
temporary venv and run it from a folder outside the source tree, with no PYTHONPATH.
"""

from __future__ import annotations

import os
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import h5py
import pytest

ROOT = Path(__file__).resolve().parents[2]
TINY = ROOT / "workflows" / "config" / "tiny.yaml"

pytestmark = pytest.mark.slow


def _run(command: list[str], cwd: Path, env: dict | None = None) -> subprocess.CompletedProcess:
    result = subprocess.run(command, cwd=cwd, env=env, capture_output=True, text=True)
    if result.returncode != 0:
        raise AssertionError(f"{' '.join(map(str, command))} failed ({result.returncode}):\n{result.stdout}\n{result.stderr}")
    return result


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> tuple[Path, dict, Path, Path]:
    """(venv python, environment without PYTHONPATH, working folder outside the source tree, wheel)."""
    root = tmp_path_factory.mktemp("wheel")
    # no PYTHONPATH anywhere: it would show pip the source tree's riverstudy.egg-info as an
    # installed riverstudy (and skip the wheel), and the venv the source tree's package
    env = {key: value for key, value in os.environ.items() if key != "PYTHONPATH"}
    # --no-build-isolation: the test runs offline, with the build backend already installed
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(root / "dist"),
          str(ROOT)], cwd=root, env=env)
    (wheel,) = (root / "dist").glob("riverstudy-*.whl")
    venv = root / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", str(venv)], cwd=root)
    python = venv / "bin" / "python"
    site = Path(_run([str(python), "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"], cwd=root)
                .stdout.strip())
    _run([sys.executable, "-m", "pip", "--python", str(python), "install", "--no-deps", "--no-index", "-q",
          str(wheel)], cwd=root, env=env)
    # The dependencies (numpy, numba, ...) come from the test interpreter's site-packages, as a
    # plain path after the venv's own: its .pth files, among them an editable riverstudy, are
    # not processed. (Written after the install, which would otherwise see that editable
    # riverstudy as already installed and skip the wheel.)
    (site / "dependencies.pth").write_text(sysconfig.get_path("purelib") + "\n")
    env["PATH"] = str(venv / "bin") + os.pathsep + env.get("PATH", "")
    env["NUMBA_NUM_THREADS"] = "1"
    work = root / "work"
    work.mkdir()
    return python, env, work, wheel


def test_wheel_ships_the_schema_as_a_file(installed):
    *_, wheel = installed
    with zipfile.ZipFile(wheel) as archive:
        shipped = archive.read("riverstudy/schemas/config.schema.yaml")
    assert shipped == (ROOT / "workflows" / "schemas" / "config.schema.yaml").read_bytes()


def test_installed_package_is_the_wheel_and_loads_the_tiny_config(installed):
    python, env, work, _ = installed
    script = (
        "import riverstudy, riverstudy.config as c\n"
        "print(riverstudy.__file__)\n"
        f"config = c.load_config({str(TINY)!r})\n"
        "print(config['study']['name'], config['method_b']['range_trim'])\n"
        "try:\n"
        "    c.validate_config({'study': {'name': 't', 'seed': 1}, 'method_b': {'groups': 0}})\n"
        "except c.ConfigError as err:\n"
        "    print('refused:', err)\n"
    )
    out = _run([str(python), "-c", script], cwd=work, env=env).stdout.splitlines()
    assert Path(out[0]).is_relative_to(python.parent.parent), out[0]  # not the source tree's package
    assert out[1].split()[1] == "0.001"  # schema defaults filled in
    assert out[2].startswith("refused:") and "method_b.groups" in "\n".join(out[2:])


def test_installed_console_script_runs_help_and_a_stage(installed):
    python, env, work, _ = installed
    script = python.parent / "riverstudy"
    help_text = _run([str(script), "--help"], cwd=work, env=env).stdout
    assert "deform-field" in help_text and "deform-pca" in help_text
    out = work / "base.h5"
    _run([str(script), "terrain", "--config", str(TINY), "--name", "base", "--out", str(out)], cwd=work, env=env)
    with h5py.File(out) as handle:
        assert "config" in handle.attrs and len(handle.keys()) > 0


@pytest.mark.wheel_study
def test_the_tiny_study_runs_from_the_wheel_and_gives_the_editable_installs_tables(installed, tiny_study):
    """The whole tiny study with the wheel's package: Snakemake in the wheel's venv (the workflow's
    own imports) and every rule's ``riverstudy`` command from its console script. Its tables equal
    the session's tiny study, run from the source tree. Deselected from the README's command (a
    fresh install compiles every Numba kernel: minutes); .ci/run runs it as a step of its own,
    ``pytest -m wheel_study``."""
    from tests.workflow.helpers import assert_same_tables

    python, env, work, _ = installed
    resolved = _run(["sh", "-c", "command -v riverstudy"], cwd=work, env=env).stdout.strip()
    assert Path(resolved) == python.parent / "riverstudy"  # the rules' command is the wheel's
    where = _run([str(python), "-c", "import riverstudy; print(riverstudy.__file__)"], cwd=work, env=env)
    assert Path(where.stdout.strip()).is_relative_to(python.parent.parent)
    _run([str(python), "-m", "snakemake", "--snakefile", str(ROOT / "Snakefile"), "--cores", "2",
          "--configfile", str(TINY)], cwd=work, env=env)
    tables = assert_same_tables(work / "results" / "tiny", tiny_study / "results" / "tiny")
    assert Path("tables/summary.csv") in tables and Path("tables/table1.csv") in tables
    assert (work / "results" / "tiny" / "report" / "study.html").stat().st_size > 10_000
