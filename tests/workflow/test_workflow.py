"""The workflow: lint, dry runs, and the tiny study end to end."""

from __future__ import annotations

import os
import shutil

import pandas as pd
import pytest

from riverstudy.cli import STAGES
from riverstudy.io.provenance import code_closure, module_file, package_root, stage_modules
from tests.workflow.helpers import ROOT, planned_jobs, planned_reasons, run_snakemake_cli

CONFIGS = ROOT / "workflows" / "config"


def test_snakefile_lints_cleanly():
    result = run_snakemake_cli("--lint")
    assert "Congratulations, your workflow is in a good condition" in result.stdout + result.stderr


def test_dry_run_of_quick_builds_the_dag(tmp_path):
    result = run_snakemake_cli("--configfile", str(CONFIGS / "quick.yaml"), "-n", "--directory", str(tmp_path))
    out = result.stdout + result.stderr
    assert "terrain" in out and "render_terrain" in out
    # the bend-back family joins the sweeps (stability map) next to the paper's bend
    assert "sweep/deformation~bendback/strength~0.5" in out and "sweep/deformation~bend/strength~3.0" in out


def test_sweep_row_naming_an_unknown_deformation_is_rejected(tmp_path):
    table = tmp_path / "sweep.tsv"
    table.write_text("deformation\tstrength\nbend\t0.5\nwiggle\t1.0\n")
    config = tmp_path / "config.yaml"
    config.write_text((CONFIGS / "tiny.yaml").read_text().replace("table: workflows/config/sweeps/tiny.tsv",
                                                                  f"table: {table}"))
    result = run_snakemake_cli("--configfile", str(config), "-n", "--directory", str(tmp_path), check=False)
    assert result.returncode != 0
    assert "unknown deformation(s) ['wiggle']; allowed: ['bend']" in result.stdout + result.stderr


def test_the_report_rules_read_the_templates_by_relative_paths(tmp_path):
    """Rule inputs from the repository (the templates) are relative to the working directory:
    the same in a moved or cloned project, so its records do not ask for a rebuild, and they
    still resolve from another working directory (here a temporary one)."""
    import re

    for cwd, directory in ((ROOT, None), (tmp_path, tmp_path)):
        where = ("--directory", str(directory)) if directory else ()
        result = run_snakemake_cli("docs", "report", "-n", "-p", "--forcerun", "docs", "report", *where,
                                   "--configfile", str(CONFIGS / "tiny.yaml"), cwd=cwd)
        commands = result.stdout + result.stderr
        found = re.findall(r"--(template|summary-template) (\S+)", commands)
        assert {kind for kind, _ in found} == {"template", "summary-template"}, commands
        for kind, path in found:
            assert not os.path.isabs(path), (kind, path)
            name = "study.md.j2" if kind == "template" else "summary.md.j2"
            assert (cwd / path).resolve() == ROOT / "paper" / name
        if directory is None:
            shutil.rmtree(ROOT / "results" / "tiny", ignore_errors=True)  # the config the dry run wrote


def test_bad_config_is_rejected_before_any_job(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("study: {name: bad}\nterrain: {}\nmethod_b: {groups: 0}\n")
    result = run_snakemake_cli("--configfile", str(bad), "-n", "--directory", str(tmp_path), check=False)
    assert result.returncode != 0
    assert "key 'method_b.groups': value 0 is out of range; allowed: >= 1" in result.stdout + result.stderr
    assert not (tmp_path / "results" / "bad" / "terrain").exists()


# ``tiny_study`` (the whole tiny study, run once per session) lives in tests/conftest.py.


@pytest.mark.slow
def test_tiny_study_produces_tables_figures_and_report(tiny_study):
    results = tiny_study / "results" / "tiny"
    summary = pd.read_csv(results / "tables" / "summary.csv", comment="#")
    labels = set(summary["label"])
    for method in ("A", "B", "B-flow", "A+", "B+", "low-res", "medium-res", "noise floor"):
        assert f"bend/{method}" in labels
    assert summary.loc[summary["is_noise_floor"].astype(str) == "True", "chamfer_x_floor"].iloc[0] == pytest.approx(1.0)
    assert (summary.loc[~summary["is_noise_floor"].astype(str).eq("True"), "wall_time_s"] > 0).all()
    table1 = pd.read_csv(results / "tables" / "table1.csv", comment="#")
    assert {3.0, 34.0, 124.0} <= set(table1["paper time [s]"].dropna())
    for name in ("fig5_bend", "fig6_bend", "fig7_bend", "width_bend", "speed_accuracy", "sweep", "stability",
                 "terrain_base", "terrain_bend"):
        assert (results / "figures" / f"{name}.png").stat().st_size > 10_000, name
    html = (results / "report" / "study.html").read_text()
    assert "Table 1 reproduced" in html and html.count("data:image/png;base64,") >= 8
    assert "width_ratio_mad_x_floor" not in html.split("<body>")[1]  # headers in words, not code names
    from riverstudy.report.pdf import layout_problems, render_document, toolchain_problem

    if toolchain_problem() is None:  # render.report_pdf: auto
        assert (results / "report" / "study.pdf").read_bytes()[:5] == b"%PDF-"
        # every printed page reads: no orphan heading, no figure without its caption, no cut table
        assert layout_problems(render_document(results / "report" / "study.html")) == []
    assert (results / "logs" / "simulate" / "base" / "high-seed1.log").exists()
    assert (results / "benchmarks" / "simulate" / "base" / "high-seed1.tsv").exists()


@pytest.mark.slow
def test_tiny_sweep_of_two_points(tiny_study):
    sweep = pd.read_csv(tiny_study / "results" / "tiny" / "tables" / "sweep.csv", comment="#")
    points = sweep[["strength", "groups"]].drop_duplicates()
    assert sorted(map(tuple, points.to_numpy())) == [(0.5, 6.0), (1.0, 3.0)]
    assert set(sweep["varied"]) == {"strength", "groups"}
    assert {"bend@strength~0.5/A", "bend/B@groups~3", "bend/low-res"} <= set(sweep["label"])


@pytest.mark.slow
def test_snakemake_report_builds(tiny_study):
    run_snakemake_cli("--configfile", str(CONFIGS / "tiny.yaml"), "--report", "report.html", cwd=tiny_study)
    page = (tiny_study / "report.html").read_text(errors="replace")
    assert "Figure 7 reproduced" in page or "fig7_bend" in page
    # the promised sections: the effective config, the summary tables; the write-up is not embedded
    for name in ("config.yaml", "summary.csv", "stability_onsets.csv", "Configuration"):
        assert name in page, name
    assert "study.html" not in page.replace("report/study.html", "")  # named in the description only


@pytest.mark.slow
def test_a_code_change_reruns_exactly_the_stages_it_touches(tiny_study, tmp_path):
    """Edit a module that only the metrics stage runs, in a copy of the project: with Snakemake's
    rerun triggers the metrics jobs re-run (their ``code`` param changed) and what depends on them,
    exactly as ``--forcerun metrics`` plans; no simulation, terrain or deformation.

    The copy holds the Snakefile too, because Snakemake puts the Snakefile's folder first on
    ``sys.path``: a copy of the package on ``PYTHONPATH`` alone is never imported by the workflow.
    Both dry runs use the copy; its templates have other relative paths than the run recorded, so
    the ``input`` trigger (a changed set of input files) is left out of both (mtimes are kept)."""
    stage = rule = "metrics"
    edited = module_file(dict((name, module) for name, module, _ in STAGES)[stage], package_root())
    assert [name for name, _, _ in STAGES if edited in code_closure(stage_modules(name))] == [stage]
    project = tmp_path / "project"
    ignore = shutil.ignore_patterns("__pycache__", "results", ".snakemake", ".venv", ".git", "*.egg-info")
    project.mkdir()
    for part in ("Snakefile", "riverstudy", "workflows", "paper"):
        source = ROOT / part
        (shutil.copytree(source, project / part, ignore=ignore) if source.is_dir()
         else shutil.copy2(source, project / part))
    copy = project / edited.relative_to(package_root())
    copy.write_text(copy.read_text() + "\n# an edit\n")
    env = {"PYTHONPATH": os.pathsep.join(filter(None, [str(project), os.environ.get("PYTHONPATH")]))}
    dry_run = ("--configfile", str(CONFIGS / "tiny.yaml"), "-n", "--rerun-triggers", "mtime", "params", "code")

    run = run_snakemake_cli(*dry_run, cwd=tiny_study, env=env, snakefile=project / "Snakefile")
    planned = run.stdout + run.stderr
    run = run_snakemake_cli(*dry_run, "--forcerun", rule, cwd=tiny_study, snakefile=ROOT / "Snakefile")
    forced = run.stdout + run.stderr
    jobs = planned_jobs(planned)
    assert jobs == planned_jobs(forced)
    assert jobs[rule] > 1 and {"summarize", "sweep_point", "report"} <= set(jobs)
    assert not {"terrain", "simulate", "deform_field", "deform_pca", "deform_transfer", "render_terrain",
                "figure_scenes"} & set(jobs)
    downstream = set(jobs) - {rule}
    assert planned_reasons(planned) == {"params have changed since last execution": {rule},
                                        "input files updated by another job": downstream}
    assert planned_reasons(forced) == {"forced": {rule}, "input files updated by another job": downstream}


def test_slurm_profile_dry_run(tmp_path):
    result = run_snakemake_cli("--workflow-profile", str(ROOT / "workflows" / "profiles" / "slurm"),
                               "--configfile", str(CONFIGS / "quick.yaml"), "-n", "--directory", str(tmp_path))
    assert "This was a dry-run" in result.stdout + result.stderr


@pytest.mark.slow
def test_docs_target_writes_the_results_page_and_the_readme_summary(tiny_study):
    import re

    from riverstudy.report.docs import SUMMARY_END, SUMMARY_START

    readme = tiny_study / "README.md"
    readme.write_text((ROOT / "README.md").read_text())
    before, after = readme.read_text().split(SUMMARY_START)[0], readme.read_text().split(SUMMARY_END)[1]
    run_snakemake_cli("--configfile", str(CONFIGS / "tiny.yaml"), "--cores", "1", "docs", cwd=tiny_study)
    page = (tiny_study / "docs" / "results.md").read_text()
    assert "## Findings" in page and "Table 1 reproduced" in page and "{{" not in page
    links = re.findall(r"!\[[^]]*\]\(([^)]+)\)", page)
    assert len(links) >= 8 and all((tiny_study / "docs" / link).stat().st_size > 10_000 for link in links)
    text = readme.read_text()
    assert text.startswith(before) and text.endswith(after)  # only the block between the markers changed
    block = text.split(SUMMARY_START)[1].split(SUMMARY_END)[0]
    assert "What the `tiny` study finds" in block
    assert block.count("No deformation beats the low-resolution") + block.count("the low-resolution simulation as it is (at most") >= 1
    summary = pd.read_csv(tiny_study / "results" / "tiny" / "tables" / "table1.csv", comment="#")
    seconds = summary.loc[summary["label"] == "bend/A", "our time [s]"].iloc[0]
    assert f"method A {seconds:.3g} s" in " ".join(block.split())
    for link in re.findall(r"!\[[^]]*\]\(([^)]+)\)", block):
        assert (tiny_study / link).exists()
