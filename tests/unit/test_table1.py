"""Table 1: our times and speed-ups computed from the summary, next to the paper's constants."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from riverstudy.cli import main
from riverstudy.report import table1 as t1
from tests.unit.figure_data import STAGE_SECONDS, TRUTH_SECONDS, synthetic_stage_timings, synthetic_summary, write_csv

TINY = Path(__file__).resolve().parents[2] / "workflows" / "config" / "tiny.yaml"


def _by_label(table: pd.DataFrame) -> dict:
    return {row["label"]: row for row in table.to_dict("records")}


def test_times_and_speedups_from_the_summary():
    table = t1.table1(synthetic_summary(), synthetic_stage_timings(), "bend")
    rows = _by_label(table)
    truth = TRUTH_SECONDS["bend"]
    assert rows["bend/A"]["time_s"] == 4.0
    assert rows["bend/A"]["speedup"] == pytest.approx(truth / 4.0)
    assert rows["bend/B"]["speedup"] == pytest.approx(truth / 40.0)
    assert rows["bend/ground truth"]["time_s"] == truth and rows["bend/ground truth"]["speedup"] == 1.0
    # the paper's numbers and speed-ups over its 124 s re-simulation
    assert rows["bend/A"]["paper_time_s"] == 3.0 and rows["bend/B"]["paper_time_s"] == 34.0
    assert rows["bend/A"]["paper_speedup"] == pytest.approx(124.0 / 3.0)
    assert rows["bend/B"]["paper_speedup"] == pytest.approx(124.0 / 34.0)
    assert rows["bend/ground truth"]["paper_speedup"] == 1.0


def test_method_b_is_split_into_its_stages_in_order():
    table = t1.table1(synthetic_summary(), synthetic_stage_timings(), "bend")
    labels = table["label"].tolist()
    b = labels.index("bend/B")
    assert labels[b + 1:b + 3] == ["sim_low_bend", "pca_B_bend"]
    parts = table.iloc[b + 1:b + 3]
    assert parts["time_s"].sum() == pytest.approx(table.iloc[b]["time_s"])
    assert parts["time_s"].tolist() == [STAGE_SECONDS["sim_low"], STAGE_SECONDS["pca_B"]]
    assert parts["speedup"].isna().all() and parts["paper_time_s"].isna().all()
    assert parts["result"].str.contains("target simulation").tolist() == [True, False]


def test_extras_follow_with_our_numbers_only():
    table = t1.table1(synthetic_summary(), synthetic_stage_timings(), "narrow", frames=63)
    rows = _by_label(table)
    for method in ("B-flow", "A+", "B+", "low-res", "medium-res"):
        row = rows[f"narrow/{method}"]
        assert np.isnan(row["paper_time_s"]) and row["speedup"] == pytest.approx(150.0 / row["time_s"])
    assert "bend/A" not in rows and (table["frames"] == 63).all()
    assert table["label"].tolist()[:5] == ["narrow/A", "narrow/B", "sim_low_narrow", "pca_B_narrow",
                                           "narrow/ground truth"]


def test_the_corrections_cost_is_the_corrected_variant_minus_its_method():
    rows = _by_label(t1.table1(synthetic_summary(), synthetic_stage_timings(), "bend"))
    for corrected, method, wall in (("A+", "A", 9.0), ("B+", "B", 46.0)):
        row = rows[f"bend/{corrected} - {method}"]
        cost = wall - rows[f"bend/{method}"]["time_s"]
        assert row["time_s"] == pytest.approx(cost) and np.isnan(row["speedup"])
        assert row["share_of_b_percent"] == pytest.approx(100 * cost / 40.0)  # against B's 40 s
        assert row["result"] == f"of which: the correction ({corrected} - {method})"  # no machine numbers in text
    assert np.isnan(rows["bend/B"]["share_of_b_percent"])


def test_missing_labels_and_stages():
    summary = synthetic_summary()
    without_a = summary[summary["label"] != "bend/A"]
    rows = _by_label(t1.table1(without_a, synthetic_stage_timings(), "bend"))
    assert np.isnan(rows["bend/A"]["time_s"]) and rows["bend/A"]["paper_time_s"] == 3.0
    timings = synthetic_stage_timings()
    with pytest.raises(ValueError, match="pca_B_bend"):
        t1.table1(summary, timings[timings["stage"] != "pca_B_bend"], "bend")
    unsplit = t1.table1(summary, None, "bend")
    assert "sim_low_bend" not in set(unsplit["label"]) and "bend/B" in set(unsplit["label"])
    with pytest.raises(ValueError, match="terrain 'wide'"):
        t1.table1(summary, timings, "wide")


def test_cli_writes_three_renderings(tmp_path):
    write_csv(tmp_path / "summary.csv", synthetic_summary())
    write_csv(tmp_path / "timings.csv", synthetic_stage_timings())
    assert main(["table1", "--config", str(TINY), "--summary", str(tmp_path / "summary.csv"),
                 "--timings", str(tmp_path / "timings.csv"), "--out", str(tmp_path / "table1")]) == 0
    text = (tmp_path / "table1.csv").read_text()
    assert text.startswith("# ") and "stage: table1" in text
    table = pd.read_csv(tmp_path / "table1.csv", comment="#")
    b = table[table["label"] == "bend/B"].iloc[0]  # tiny.yaml's first deformation
    assert b["our speed-up"] == pytest.approx(4.0) and b["paper time [s]"] == 34.0
    assert (table["our frames"] == 6).all()
    markdown = (tmp_path / "table1.md").read_text()
    assert "| Fig. 7(b): method B" in markdown and "nan" not in markdown
    latex = (tmp_path / "table1.tex").read_text()
    assert r"sim\_low\_bend" in latex and r"\caption{" in latex and "63 frames" in latex
    assert main(["table1", "--config", str(TINY), "--summary", str(tmp_path / "summary.csv"),
                 "--terrain", "wide", "--out", str(tmp_path / "bad")]) == 2
    assert not list(tmp_path.glob("bad*"))


def test_split_from_benchmark_files(tmp_path, caplog):
    write_csv(tmp_path / "summary.csv", synthetic_summary())
    for name, seconds in (("low", 30.0), ("fit", 10.0)):
        (tmp_path / f"{name}.tsv").write_text(f"s\th:m:s\tmax_rss\n{seconds}\t0:00:30\t100\n{seconds}\t0:00:30\tNA\n")
    arguments = ["table1", "--config", str(TINY), "--summary", str(tmp_path / "summary.csv"),
                 "--stage", f"low-res target simulation={tmp_path / 'low.tsv'}",
                 "--stage", f"fit={tmp_path / 'fit.tsv'}", "--out", str(tmp_path / "table1")]
    assert main(arguments) == 0
    table = pd.read_csv(tmp_path / "table1.csv", comment="#")
    b = table.index[table["label"] == "bend/B"][0]
    assert table["label"].iloc[b + 1:b + 3].tolist() == ["low-res target simulation", "fit"]
    assert table["our time [s]"].iloc[b + 1:b + 3].tolist() == [30.0, 10.0]
    # a split that does not add up is reported
    with caplog.at_level("WARNING"):
        rows = t1.table1(synthetic_summary(), None, "bend", split=[("fit", 1.0)])
    assert "add up to 1 s" in caplog.text and "fit" in set(rows["label"])
    assert main(arguments[:-2] + ["--stage", "no-path", "--out", str(tmp_path / "bad")]) == 2
    assert not list(tmp_path.glob("bad*"))


def test_method_c_is_split_into_its_target_and_its_transport_like_b():
    summary = synthetic_summary()
    carried = dict(summary[summary["label"] == "bend/B"].iloc[0], label="bend/C", wall_time_s=55.0,
                   cost_stages="sim_low_bend+transfer_C_bend")
    summary = pd.concat([summary, pd.DataFrame([carried])], ignore_index=True)
    timings = pd.concat([synthetic_stage_timings(), pd.DataFrame([{"stage": "transfer_C_bend", "wall_time_s": 25.0,
                                                                    "max_rss_mb": 100.0}])], ignore_index=True)
    table = t1.table1(summary, timings, "bend")
    labels = table["label"].tolist()
    c = labels.index("bend/C")
    assert labels[c + 1:c + 3] == ["sim_low_bend", "transfer_C_bend"]
    assert table.iloc[c + 1:c + 3]["time_s"].tolist() == [STAGE_SECONDS["sim_low"], 25.0]  # adds up to C's 55 s
    assert table.iloc[c + 2]["result"] == "of which: transport onto the target and apply"
