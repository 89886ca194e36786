"""The workflow: lint, dry runs, and the tiny study end to end."""

from __future__ import annotations

import pytest

from tests.workflow.helpers import ROOT, run_snakemake_cli, run_workflow_api

CONFIGS = ROOT / "workflows" / "config"


def test_snakefile_lints_cleanly():
    result = run_snakemake_cli("--lint")
    assert "Congratulations, your workflow is in a good condition" in result.stdout + result.stderr


def test_dry_run_of_quick_builds_the_dag(tmp_path):
    result = run_snakemake_cli("--configfile", str(CONFIGS / "quick.yaml"), "-n", "--directory", str(tmp_path))
    out = result.stdout + result.stderr
    assert "terrain" in out and "render_terrain" in out


def test_bad_config_is_rejected_before_any_job(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("study: {name: bad}\nterrain: {}\nmethod_b: {groups: 0}\n")
    result = run_snakemake_cli("--configfile", str(bad), "-n", "--directory", str(tmp_path), check=False)
    assert result.returncode != 0
    assert "key 'method_b.groups': value 0 is out of range; allowed: >= 1" in result.stdout + result.stderr
    assert not (tmp_path / "results" / "bad" / "terrain").exists()


@pytest.mark.slow
def test_tiny_study_runs_end_to_end(tmp_path):
    targets = [f"results/tiny/{kind}" for kind in ("terrain/base.h5", "terrain/bend.h5", "figures/terrain_base.png",
                                                   "figures/terrain_bend.png")]
    run_workflow_api(tmp_path, CONFIGS / "tiny.yaml", targets=targets)
    results = tmp_path / "results" / "tiny"
    for terrain in ("base", "bend"):
        assert (results / "terrain" / f"{terrain}.h5").stat().st_size > 0
        assert (results / "figures" / f"terrain_{terrain}.png").stat().st_size > 10_000
    assert (results / "logs" / "terrain" / "base.log").exists()
    assert (results / "benchmarks" / "terrain" / "base.tsv").exists()


def test_slurm_profile_dry_run(tmp_path):
    result = run_snakemake_cli("--workflow-profile", str(ROOT / "workflows" / "profiles" / "slurm"),
                               "--configfile", str(CONFIGS / "quick.yaml"), "-n", "--directory", str(tmp_path))
    assert "This was a dry-run" in result.stdout + result.stderr
