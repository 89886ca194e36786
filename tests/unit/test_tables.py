"""The one tables module: CSV with provenance, the Markdown and the LaTeX writer."""

import numpy as np
import pandas as pd
import pytest

from riverstudy.config import load_config
from riverstudy.io.tables import check_name, latex_table, markdown_table, read_table, write_renderings, write_table

SMALL = pd.DataFrame({"label": ["bend/A", "sim_low"], "time_s": [4.3712, np.nan], "frames": [63, 63]})


def test_markdown_aligned_and_plain():
    assert markdown_table(SMALL) == ("| label   |   time_s |   frames |\n"
                                     "|:--------|---------:|---------:|\n"
                                     "| bend/A  |     4.37 |       63 |\n"
                                     "| sim_low |          |       63 |\n")
    assert markdown_table(SMALL, aligned=False) == ("| label | time_s | frames |\n"
                                                    "| --- | --- | --- |\n"
                                                    "| bend/A | 4.37 | 63 |\n"
                                                    "| sim_low |  | 63 |\n")
    assert "| 4.371 |" in markdown_table(SMALL, float_format=".3f", aligned=False)


def test_latex_escapes_labels_and_blanks_nan():
    assert latex_table(SMALL, caption="Times", label="tab:t") == (
        "\\begin{table}[htbp]\n\\caption{Times}\n\\label{tab:t}\n\\begin{tabular}{lrr}\n\\toprule\n"
        "label & time\\_s & frames \\\\\n\\midrule\nbend/A & 4.37 & 63 \\\\\nsim\\_low &  & 63 \\\\\n"
        "\\bottomrule\n\\end{tabular}\n\\end{table}\n")


def test_csv_with_provenance_round_trip(tmp_path):
    config = load_config("workflows/config/tiny.yaml")
    write_table(tmp_path / "t.csv", SMALL, config, stage="test")
    text = (tmp_path / "t.csv").read_text()
    assert text.startswith("# ") and "# stage: test\n" in text and "# config_sha256: " in text
    pd.testing.assert_frame_equal(read_table(tmp_path / "t.csv", ["label", "time_s"]), SMALL)
    with pytest.raises(ValueError, match="missing column"):
        read_table(tmp_path / "t.csv", ["speedup"])
    paths = write_renderings(tmp_path / "r", SMALL, caption="Times", header="# stage: test\n")
    assert [p.name for p in paths] == ["r.csv", "r.md", "r.tex"]
    assert paths[0].read_text() == "# stage: test\n" + SMALL.to_csv(index=False)
    assert paths[1].read_text() == markdown_table(SMALL) and paths[2].read_text() == latex_table(SMALL, "Times")
    with pytest.raises(ValueError, match="bad#name"):
        check_name("--label", "bad#name")


def test_numbers_keep_three_significant_digits_alike():
    from riverstudy.io.tables import significant

    assert [significant(v) for v in (0.66, 0.634, 24.85, 132.89, 9.996, 0.000211, 4.25e-5, 1234.5, 63)] == [
        "0.660", "0.634", "24.9", "133", "10.0", "0.000211", "4.25 × 10⁻⁵", "1234", "63"]
    assert significant(4.25e-5, latex=True) == "$4.25 \\times 10^{-5}$"
    assert [significant(v) for v in (True, np.nan, np.inf, "holds to 3")] == ["yes", "", "∞", "holds to 3"]
    table = pd.DataFrame({"result": ["bend/A", "bend/B"], "a | b": [0.66, 4.25e-5], "frames": [63.0, np.nan],
                          "breaks_down": [True, False]})
    markdown = markdown_table(table, digits=3)
    assert " a \\| b |" in markdown.splitlines()[0]  # a pipe in a header is escaped
    rows = [[cell.strip() for cell in line.split("|")[1:-1]] for line in markdown.splitlines()[2:]]
    assert rows == [["bend/A", "0.660", "63", "yes"], ["bend/B", "4.25 × 10⁻⁵", "", "no"]]
    assert markdown.splitlines()[1].count("---:") == 2  # the number columns right-aligned
    assert "bend/A & 0.660 & 63 & yes" in latex_table(table, digits=3)


def test_rows_are_written_as_pandas_writes_their_frame(tmp_path):
    from riverstudy.io.tables import write_csv

    rows = [{"frame": 0, "time": 0.1, "label": "a, b", "ok": True, "dt": np.float64(1 / 3)},
            {"frame": 1, "time": float("nan"), "label": 'say "x"', "ok": False, "dt": None, "extra": 7},
            {"frame": 2, "time": 1e-17, "label": "", "ok": True, "dt": 2.5e300}]
    header = "# seed: 1\n"
    write_csv(tmp_path / "rows.csv", rows, header)
    write_csv(tmp_path / "frame.csv", pd.DataFrame(rows), header)
    assert (tmp_path / "rows.csv").read_text().startswith(header)
    pd.testing.assert_frame_equal(read_table(tmp_path / "rows.csv"), read_table(tmp_path / "frame.csv"))
    complete = [{"frame": i, "time": i / 30, "n": np.int64(5 * i), "ok": True} for i in range(3)]
    write_csv(tmp_path / "rows.csv", complete)
    write_csv(tmp_path / "frame.csv", pd.DataFrame(complete))
    assert (tmp_path / "rows.csv").read_text() == (tmp_path / "frame.csv").read_text()


def test_columns_are_written_as_pandas_writes_their_frame(tmp_path):
    from riverstudy.io.tables import write_csv

    rng = np.random.default_rng(3)
    columns = {"frame": np.repeat([-1, 0], 3), "group": np.tile(np.arange(3), 2), "valid": rng.random(6) > 0.5,
               "det_S": rng.normal(size=6) * 10.0 ** rng.integers(-8, 8, 6), "flags": np.array(["ok", "too_few"] * 3)}
    write_csv(tmp_path / "columns.csv", columns)
    write_csv(tmp_path / "frame.csv", pd.DataFrame(columns))
    assert (tmp_path / "columns.csv").read_text() == (tmp_path / "frame.csv").read_text()
    with pytest.raises(ValueError, match="columns of different lengths"):
        write_csv(tmp_path / "bad.csv", {"a": [1, 2], "b": [1]})
    assert not (tmp_path / "bad.csv").exists()
