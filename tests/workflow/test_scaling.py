"""The scaling study: its DAG (scaling.yaml, dry run) and a two-level tiny scaling study end to end."""

from __future__ import annotations

import re
import shutil

import numpy as np
import pandas as pd
import pytest

from tests.workflow.helpers import ROOT, planned_jobs, run_snakemake_cli, run_workflow_api

CONFIGS = ROOT / "workflows" / "config"
TINY_SCALING = [CONFIGS / "tiny.yaml", CONFIGS / "tiny-scaling.yaml"]


def test_dry_run_of_the_scaling_study_plans_every_level(tmp_path):
    result = run_snakemake_cli("--configfile", str(CONFIGS / "scaling.yaml"), "-n", "--directory", str(tmp_path))
    jobs = planned_jobs(result.stdout + result.stderr)
    from riverstudy.config import load_config

    scaling = load_config(CONFIGS / "scaling.yaml")["scaling"]
    levels, deformations, labels = len(scaling["levels"]), 1, 9  # 7 methods and 2 baselines
    # per level the reference and two ground-truth seeds per deformation; low and medium once per deformation
    assert jobs["simulate"] == levels * (1 + 2 * deformations) + 2 * deformations
    assert jobs["deform_field"] == levels * deformations * 2 and jobs["deform_pca"] == levels * deformations * 3
    assert jobs["deform_transfer"] == jobs["correct_transfer"] == levels * deformations  # C, and C+ from C's output
    assert jobs["metrics"] == levels * deformations * (labels + 1)  # and the noise floor
    # the 7 methods and the level's own truth; the baselines' runs are the same at every level, so their
    # comparison with the finest truth is the finest level's own
    assert jobs["metrics_finest"] == (levels - 1) * deformations * (labels - 2 + 1)
    assert jobs["scaling_level"] == levels and jobs["scaling_table"] == jobs["figure_scaling"] == 1
    # the cluster level joins when asked for, unchanged otherwise
    result = run_snakemake_cli("--configfile", str(CONFIGS / "scaling.yaml"), str(CONFIGS / "scaling-cluster.yaml"),
                               "-n", "--directory", str(tmp_path))
    assert planned_jobs(result.stdout + result.stderr)["scaling_level"] == levels + len(scaling["cluster_levels"])


@pytest.fixture(scope="module")
def tiny_scaling(tiny_study, tmp_path_factory):
    """The tiny study with a second level (tiny-scaling.yaml), run in a copy of the tiny study's folder:
    its 8 mm level is the tiny study's, so only the finer level and the scaling tables run."""
    workdir = tmp_path_factory.mktemp("tiny-scaling")
    for name in ("results", ".snakemake"):
        shutil.copytree(tiny_study / name, workdir / name, symlinks=True,
                        ignore=shutil.ignore_patterns("locks", "incomplete"))
    dry = run_snakemake_cli("--configfile", *map(str, TINY_SCALING), "-n", cwd=workdir)
    run_workflow_api(workdir, TINY_SCALING)
    return workdir, planned_jobs(dry.stdout + dry.stderr)


@pytest.mark.slow
def test_the_second_level_reuses_the_tiny_study_and_runs_only_what_it_adds(tiny_scaling):
    _, jobs = tiny_scaling
    assert jobs["simulate"] == 3  # the finer level's reference and two ground-truth seeds; low, medium, 8 mm reused
    assert jobs["deform_field"] == 2 and jobs["deform_pca"] == 3
    assert jobs["deform_transfer"] == jobs["correct_transfer"] == 1
    # metrics_finest: the coarser level's 7 methods and its truth (the baselines' comparison is the finer level's own)
    assert jobs["metrics"] == 10 and jobs["metrics_finest"] == 8 and jobs["scaling_level"] == 2
    assert "terrain" not in jobs


@pytest.mark.slow
def test_tiny_scaling_tables_hold_every_level_and_label(tiny_scaling):
    workdir, _ = tiny_scaling
    tables = workdir / "results" / "tiny" / "tables"
    scaling = pd.read_csv(tables / "scaling.csv", comment="#")
    assert sorted(scaling["high_radius"].unique()) == [0.0065, 0.008]
    assert set(scaling["method"]) == {"A", "B", "B-flow", "A+", "B+", "C", "C+", "low-res", "medium-res"}
    assert len(scaling) == 2 * 9
    # the finer level holds more particles, and its re-simulation costs more
    by_level = scaling.groupby("high_radius").first()
    assert by_level.loc[0.0065, "particles"] > 1.3 * by_level.loc[0.008, "particles"]
    # the 8 mm level is the tiny study: its summary row is the same result
    summary = pd.read_csv(tables / "summary.csv", comment="#").set_index("label")
    own = scaling[scaling["high_radius"] == 0.008].set_index("label")
    for label in ("bend/A", "bend/B+", "bend/low-res"):
        assert own.loc[label, "chamfer_x_floor"] == pytest.approx(summary.loc[label, "chamfer_x_floor"])
        assert own.loc[label, "wall_time_s"] == pytest.approx(summary.loc[label, "wall_time_s"])
    # at the finest level the error against the finest truth is the level's own comparison, in mm
    finest = workdir / "results" / "tiny" / "scaling" / "level-0.0065" / "summary.csv"
    level = pd.read_csv(finest, comment="#").set_index("label")
    row = scaling[(scaling["high_radius"] == 0.0065) & (scaling["method"] == "A")].iloc[0]
    assert row["chamfer_vs_finest_mm"] == pytest.approx(1000 * level.loc[row["label"], "chamfer_m"])
    assert row["chamfer_vs_finest_width_fraction"] == pytest.approx(level.loc[row["label"], "chamfer_m"] / 0.24)
    assert np.isfinite(scaling["chamfer_vs_finest_mm"]).all() and (scaling["chamfer_vs_finest_mm"] > 0).all()

    convergence = pd.read_csv(tables / "convergence.csv", comment="#").set_index("high_radius")
    assert convergence.loc[0.0065, "is_finest"] and np.isnan(convergence.loc[0.0065, "truth_chamfer_mm"])
    assert convergence.loc[0.008, "truth_chamfer_mm"] > 0 and convergence.loc[0.008, "truth_iou_error"] > 0
    assert (convergence["floor_chamfer_mm"] > 0).all()
    # the same river in smaller particles is more layers deep
    assert convergence.loc[0.0065, "layers_median"] > convergence.loc[0.008, "layers_median"] > 0
    # one coarser level gives no order: refused with the reason, not a number
    orders = pd.read_csv(tables / "convergence_order.csv", comment="#")
    truth = orders[orders["quantity"] == "truth vs finest"]
    assert truth["order"].isna().all() and truth["status"].str.contains("two or more radii").all()
    floors = orders[orders["quantity"] == "seed floor"]
    assert (floors["status"] == "ok").all() and np.isfinite(floors["order"]).all()

    cost = pd.read_csv(tables / "cost_fit.csv", comment="#")
    results = cost[cost["terrain"].notna()]
    # a result's cost at two levels: two particle counts cannot fix three parameters
    assert results["status"].str.contains("at least 4 measurements at 3 or more distinct").all()
    assert {"stage simulate-high", "stage field-A", "stage pca-B", "stage metrics"} <= set(cost["series"])
    crossover = pd.read_csv(tables / "crossover.csv", comment="#")
    assert set(crossover["method"]) == {"A", "B"} and crossover["status"].str.startswith("no cost fit").all()
    projected = pd.read_csv(tables / "projected_levels.csv", comment="#")
    assert set(projected["high_radius"]) == {0.005}  # the cluster level, not run
    assert (projected["particles"] > by_level.loc[0.0065, "particles"]).all()


@pytest.mark.slow
def test_tiny_scaling_figures_and_report_section(tiny_scaling, tiny_study):
    workdir, _ = tiny_scaling
    results = workdir / "results" / "tiny"
    for name in ("convergence", "speedup_scaling"):
        assert (results / "figures" / f"{name}.png").stat().st_size > 10_000, name
    page = (results / "report" / "study.md").read_text()
    assert "## 7. Scaling: cost and accuracy against resolution" in page and "## 8. Reproduce" in page
    section = re.sub(r"data:image/png;base64,[A-Za-z0-9+/=]+", "", page.split("## 7.")[1].split("## 8.")[0])
    assert "Does the ground truth converge?" in section and "How cost grows" in section
    assert "Finer levels listed for a cluster and not run here:\n5.00 mm" in section  # tiny-scaling's 5 mm
    assert "{{" not in page and "nan" not in section.lower()
    # a study without levels has no such section
    assert "Scaling" not in (tiny_study / "results" / "tiny" / "report" / "study.md").read_text()
