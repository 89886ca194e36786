"""Code digests of the stages (riverstudy.io.provenance): the import closure of a stage, and a
digest that changes exactly for the stages whose code changed (the rules' rerun trigger)."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import pytest

from riverstudy.cli import STAGES
from riverstudy.io.provenance import (code_closure, code_digest, module_file, package_root, stage_code_digest,
                                      stage_modules)

ROOT = package_root()
REPOSITORY = Path(__file__).resolve().parents[2]
STAGE_NAMES = [name for name, _, _ in STAGES]


def closure_names(modules, root=ROOT) -> set[str]:
    return {path.relative_to(root).as_posix() for path in code_closure(modules, root)}


def test_the_simulation_stage_runs_the_solver_and_not_the_renderer():
    files = closure_names(stage_modules("simulate"))
    assert "riverstudy/sph/solver.py" in files
    assert "riverstudy/viz/render.py" not in files
    # the command's entry module and the packages on the way are part of it
    assert {"riverstudy/cli.py", "riverstudy/__init__.py", "riverstudy/sph/__init__.py"} <= files


def test_a_stages_modules_come_from_the_cli_table():
    modules = dict((name, module) for name, module, _ in STAGES)
    for stage in STAGE_NAMES:
        assert stage_modules(stage) == ["riverstudy.cli", modules[stage]]
        assert module_file(modules[stage], ROOT) in code_closure(stage_modules(stage))
    with pytest.raises(ValueError, match="unknown stage 'simulation'; allowed: terrain, "):
        stage_modules("simulation")
    with pytest.raises(ValueError, match="module 'riverstudy.nowhere' not found"):
        code_closure(["riverstudy.nowhere"])


def write_package(root: Path, files: dict[str, str]) -> Path:
    for name, text in files.items():
        path = root / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return root


def test_the_closure_follows_every_kind_of_import(tmp_path):
    root = write_package(tmp_path, {
        "riverstudy/__init__.py": "",
        "riverstudy/a.py": "import numpy\nfrom riverstudy.sub import b, NAME\n",
        "riverstudy/sub/__init__.py": "NAME = 1\n",
        "riverstudy/sub/b.py": "def f():\n    from . import c\n    from .deep.d import g\n",
        "riverstudy/sub/c.py": "",
        "riverstudy/sub/deep/__init__.py": "",
        "riverstudy/sub/deep/d.py": "import riverstudy.e as e\n",
        "riverstudy/e.py": "",
        "riverstudy/unused.py": "",
    })
    assert closure_names(["riverstudy.a"], root) == {
        "riverstudy/__init__.py", "riverstudy/a.py", "riverstudy/sub/__init__.py", "riverstudy/sub/b.py",
        "riverstudy/sub/c.py", "riverstudy/sub/deep/__init__.py", "riverstudy/sub/deep/d.py", "riverstudy/e.py"}


@pytest.fixture(scope="module")
def package_copy(tmp_path_factory) -> Path:
    copy = tmp_path_factory.mktemp("code")
    shutil.copytree(ROOT / "riverstudy", copy / "riverstudy", ignore=shutil.ignore_patterns("__pycache__"))
    return copy


def digests(root) -> dict[str, str]:
    return {stage: stage_code_digest(stage, root) for stage in STAGE_NAMES}


@pytest.mark.parametrize("edited", ["riverstudy/viz/render.py", "riverstudy/sph/solver.py",
                                    "riverstudy/metrics/width.py"])
def test_an_edit_changes_the_digest_of_exactly_the_stages_that_run_the_file(package_copy, edited):
    before = digests(package_copy)
    assert before == digests(ROOT)  # the digest is of the code, not of where it lies
    path = package_copy / edited
    original = path.read_text()
    try:
        path.write_text(original + "\n# an edit\n")
        after = digests(package_copy)
    finally:
        path.write_text(original)
    changed = {stage for stage in STAGE_NAMES if after[stage] != before[stage]}
    runs_it = {stage for stage in STAGE_NAMES if path in code_closure(stage_modules(stage), package_copy)}
    assert changed == runs_it
    assert runs_it and runs_it != set(STAGE_NAMES)
    assert digests(package_copy) == before


def test_digests_are_short_and_stable():
    digest = code_digest(["riverstudy.cli"])
    assert re.fullmatch(r"[0-9a-f]{16}", digest) and code_digest(["riverstudy.cli"]) == digest


def test_every_rule_carries_the_code_digest_of_the_stage_it_runs():
    """A rule's ``code`` param names the stage its shell command runs (a wrong name would not
    re-run the rule when its code changes)."""
    rules = 0
    for path in sorted((REPOSITORY / "workflows" / "rules").glob("*.smk")):
        for chunk in re.split(r"(?m)^(?=rule )", path.read_text()):
            if not chunk.startswith("rule "):
                continue
            rules += 1
            name = chunk.split(":")[0].removeprefix("rule ")
            runs = re.findall(r'"riverstudy ([a-z0-9-]+) ', chunk)
            digests_of = re.findall(r'code=stage_code_digest\("([a-z0-9-]+)"\)', chunk)
            if not runs and "riverstudy" not in chunk.split("shell:", 1)[-1]:
                # a rule that runs no package code (effective_config copies a file) has no digest
                assert not digests_of, f"rule {name} in {path.name} runs no stage but carries a digest"
                continue
            assert len(runs) == 1 and digests_of == runs, f"rule {name} in {path.name}"
            assert runs[0] in STAGE_NAMES
    assert rules >= 19


def test_every_result_file_records_the_code_and_the_machine(tmp_path):
    from riverstudy.io.provenance import files_digest, package_code_digest, provenance_attrs

    attrs = provenance_attrs({"study": {"name": "x"}}, 3, stage="simulate")
    assert attrs["code"] == package_code_digest() and re.fullmatch(r"[0-9a-f]{16}", attrs["code"])
    assert attrs["machine"] and attrs["machine"] != "unknown"
    # the digest is of contents and names: an edit or a rename changes it, a copy elsewhere does not
    copy = tmp_path / "riverstudy"
    shutil.copytree(ROOT / "riverstudy", copy, ignore=shutil.ignore_patterns("__pycache__"))
    files = lambda: sorted(copy.rglob("*.py"))
    assert files_digest(files(), tmp_path) == package_code_digest()
    (copy / "sph" / "solver.py").write_text((copy / "sph" / "solver.py").read_text() + "\n# edited\n")
    assert files_digest(files(), tmp_path) != package_code_digest()
