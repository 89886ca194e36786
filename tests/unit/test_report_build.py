"""The report builder fills every number and figure from result files, never from the template."""

from __future__ import annotations

import base64

import jinja2
import pandas as pd
import pytest

from riverstudy.report.build import ReportContext, build_report, markdown_to_html, render_markdown

PNG = base64.b64decode(
    "iVBORw0KGgoAAAANSUhEUgAAAAEAAAABCAYAAAAfFcSJAAAADUlEQVR42mP8z8BQDwAEhQGAhKmMIQAAAABJRU5ErkJggg=="
)


def _context(tmp_path):
    pd.DataFrame({"label": ["A", "B"], "time_s": [3.0, 34.0]}).to_csv(tmp_path / "t.csv", index=False)
    (tmp_path / "f.png").write_bytes(PNG)
    return ReportContext({"timing": tmp_path / "t.csv"}, {"fig": tmp_path / "f.png"})


def test_values_tables_and_figures_come_from_files(tmp_path):
    template = tmp_path / "study.md.j2"
    template.write_text("# Study\n\nB took {{ value('timing', 'time_s', {'label': 'B'}) }} s.\n\n"
                        "{{ table('timing') }}\n{{ figure('fig', 'a caption') }}\n")
    markdown = render_markdown(template, _context(tmp_path))
    assert "B took 34 s." in markdown
    assert "| A " in markdown and "data:image/png;base64," in markdown
    build_report(template, _context(tmp_path), tmp_path / "s.md", tmp_path / "s.html", "t")
    page = (tmp_path / "s.html").read_text()
    assert "<table>" in page and "<img" in page and "a caption" in page


def test_missing_result_is_an_error_not_a_blank(tmp_path):
    template = tmp_path / "study.md.j2"
    template.write_text("{{ figure('nope') }}")
    with pytest.raises(KeyError, match="figure 'nope'"):
        render_markdown(template, _context(tmp_path))
    template.write_text("{{ undefined_name }}")
    with pytest.raises(jinja2.UndefinedError):
        render_markdown(template, _context(tmp_path))


def test_ambiguous_value_lookup_is_an_error(tmp_path):
    context = _context(tmp_path)
    with pytest.raises(KeyError, match="2 rows"):
        context.value("timing", "time_s")


def test_html_is_self_contained():
    page = markdown_to_html("| a |\n|---|\n| 1 |\n", "t")
    assert "<table>" in page and "http" not in page


def test_named_readme_blocks_are_replaced_independently():
    """Each study writes its own README block (docs.readme_block): the scaling study's summary must not
    touch the default study's, and a README without the block is refused with the markers to add."""
    from riverstudy.report.docs import block_markers, replace_block
    from riverstudy.stage import StageError

    results, scaling = block_markers("results-summary"), block_markers("scaling-summary")
    text = f"intro\n{results[0]}\nold results\n{results[1]}\nmiddle\n{scaling[0]}\nold scaling\n{scaling[1]}\nend\n"
    written = replace_block(text, "new scaling", "README.md", "scaling-summary")
    assert "old results" in written and "old scaling" not in written and "new scaling" in written
    assert written.startswith("intro\n") and written.endswith("end\n")
    assert replace_block(written, "new results", "README.md").count("new scaling") == 1
    with pytest.raises(StageError, match="no other-block block"):
        replace_block(text, "x", "README.md", "other-block")


def test_the_docs_section_of_the_config_is_validated():
    from riverstudy.config import ConfigError, default_config, validate_config

    assert default_config({})["docs"] == {"page": "docs/results.md", "figures": "docs/figures",
                                         "readme_block": "results-summary", "summary_template": "paper/summary.md.j2"}
    with pytest.raises(ConfigError, match="docs.readme_block"):
        validate_config(default_config({"docs": {"readme_block": "Bad Name!"}}))


def test_long_texts_of_a_notes_column_become_numbered_notes_below_the_table(tmp_path):
    refusal = "at least 4 measurements at 3 or more distinct particle counts are needed; this series has 2"
    other = "the exponent is known no better than ±1: held at its mean"
    pd.DataFrame({"series": ["a", "b", "c", "d"], "status": ["ok", refusal, other, refusal]}).to_csv(
        tmp_path / "fits.csv", index=False)
    for links in (None, "figures"):
        context = ReportContext({"fits": tmp_path / "fits.csv"}, {}, figure_links=links)
        text = context.table("fits", notes=("status",))
        rows = [line for line in text.splitlines() if line.startswith("| ")]
        assert [row.split("|")[2].strip() for row in rows[1:]] == ["ok", "[1]", "[2]", "[1]"]  # one number per text
        assert text.count(refusal) == 1 and text.count(other) == 1
        assert text.index(f"[1] {refusal}") < text.index("[2] the exponent")  # listed after the table, in order
        assert text.index(rows[-1]) < text.index(f"[1] {refusal}")
    plain = ReportContext({"fits": tmp_path / "fits.csv"}, {}).table("fits")  # not asked for: the texts in the cells
    assert plain.count(refusal) == 2 and "[1]" not in plain


def test_a_multiple_with_an_interval_is_shown_with_it_and_one_without_stays_bare(tmp_path):
    # row A: several seeds (an interval); row B: one seed (lo = hi = value); row C: no interval known
    pd.DataFrame({"label": ["A", "B", "C"], "chamfer_x_floor": [2.0, 3.0, 4.0],
                  "chamfer_x_floor_lo": [1.5, 3.0, float("nan")], "chamfer_x_floor_hi": [2.75, 3.0, float("nan")],
                  "speedup": [10.0, 20.0, 30.0]}).to_csv(tmp_path / "s.csv", index=False)
    context = ReportContext({"summary": tmp_path / "s.csv"}, {}, figure_links="figures")
    table = context.table("summary", ["label", "chamfer_x_floor", "speedup"])
    lines = table.splitlines()
    row = {line.split("|")[1].strip(): [cell.strip() for cell in line.split("|")[2:-1]] for line in lines[2:]}
    assert row["A"] == ["2.00 [1.50–2.75]", "10"]
    assert row["B"] == ["3.00", "20"] and row["C"] == ["4.00", "30"]
    # the interval columns themselves are not shown, and a table without intervals is unchanged
    assert len(lines[0].split("|")) == 5 and "_lo" not in table
    plain = context.table("summary", ["label", "speedup"])
    assert "–" not in plain


def test_the_error_bar_summary_calls_a_difference_significant_only_when_the_intervals_are_apart(tmp_path):
    from pathlib import Path

    template = Path(__file__).resolve().parents[2] / "paper" / "uncertainty-summary.md.j2"
    # the low-res baseline's width multiple spans [2, 3]; method A's [4, 6] lies above it, B's [2.5, 5] overlaps it
    rows = [("bend/A", 1.5, 5.0, 4.0, 6.0, False), ("bend/B", 1.8, 3.5, 2.5, 5.0, False),
            ("bend/low-res", 1.9, 2.5, 2.0, 3.0, False), ("bend/noise floor", 1.0, 1.0, 0.8, 1.3, True)]
    pd.DataFrame([{"label": label, "terrain": "bend", "is_noise_floor": floor, "floor_pairs": 10, "replicates": 3,
                   "chamfer_x_floor": chamfer, "chamfer_x_floor_lo": chamfer - 0.1, "chamfer_x_floor_hi": chamfer + 0.1,
                   "width_ratio_mad_x_floor": width, "width_ratio_mad_x_floor_lo": low, "width_ratio_mad_x_floor_hi": high}
                  for label, chamfer, width, low, high, floor in rows]).to_csv(tmp_path / "summary.csv", index=False)
    config = {"study": {"name": "u"}, "deformations": {"bend": {}}, "docs": {"page": "docs/u.md"},
              "simulation": {"seeds": {"ground_truth": [1, 2, 3, 4, 5]}}, "metrics": {"interval_percentiles": [0, 100]}}
    context = ReportContext({"summary": tmp_path / "summary.csv"}, {}, facts={"config": config}, figure_links="f")
    text = render_markdown(template, context)
    assert "A 1.5 [1.4–1.6] / 5.0 [4.0–6.0]" in text and "noise floor 1.0" not in text
    significant, overlapping = text.split("(significant):")[1].split("overlapping it:")
    assert significant.strip(" \n;") == "A" and overlapping.strip(" \n.") == "B"


def test_the_further_noise_floor_pairs_can_be_left_out_of_a_table(tmp_path):
    pd.DataFrame({"label": ["bend/A", "bend/noise floor", "bend/noise floor 1-3", "bend/noise floor 2-3"],
                  "chamfer_x_floor": [2.0, 1.0, 0.9, 1.1]}).to_csv(tmp_path / "s.csv", index=False)
    context = ReportContext({"summary": tmp_path / "s.csv"}, {}, figure_links="figures")
    kept = context.table("summary", drop_labels=r"noise floor \d+-\d+$")
    assert "bend/A" in kept and "bend/noise floor " in kept and "1-3" not in kept and "2-3" not in kept
    assert "2-3" in context.table("summary")
