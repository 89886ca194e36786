"""The PDF report: HTML printed by WeasyPrint, atomically, with a clear error without the toolchain."""

from __future__ import annotations

import base64
import sys

import pytest

from riverstudy.cli import main
from riverstudy.report import pdf
from riverstudy.stage import StageError


def _problem_or_skip():
    try:
        import weasyprint  # noqa: F401
    except OSError as error:  # installed, but the system has no Pango: a machine matter, not ours
        pytest.skip(f"WeasyPrint cannot load Pango here: {error}")
    # ImportError propagates: the README's install (extra 'test') must bring WeasyPrint


def _png_bytes(tmp_path) -> bytes:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(2, 2))
    ax.plot([0, 1], [0, 1])
    fig.savefig(tmp_path / "plot.png")
    plt.close(fig)
    return (tmp_path / "plot.png").read_bytes()


def test_html_with_an_embedded_figure_prints_to_a_pdf(tmp_path):
    _problem_or_skip()
    image = base64.b64encode(_png_bytes(tmp_path)).decode()
    rows = "".join(f"<p>paragraph {k}</p>" for k in range(200))  # more than one page
    html = tmp_path / "study.html"
    html.write_text(f"<html><body><h1>Study</h1><img src='data:image/png;base64,{image}'>{rows}</body></html>")
    pages = pdf.html_to_pdf(html, tmp_path / "out" / "study.pdf")
    data = (tmp_path / "out" / "study.pdf").read_bytes()
    assert data[:5] == b"%PDF-" and pages >= 2
    assert b"/Subtype /Image" in data or b"/Image" in data  # the figure went in
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["study.pdf"]  # no temporary left


def test_cli_reports_a_missing_html_and_writes_nothing(tmp_path):
    _problem_or_skip()
    from pathlib import Path

    tiny = Path(__file__).resolve().parents[2] / "workflows" / "config" / "tiny.yaml"
    out = tmp_path / "study.pdf"
    assert main(["report-pdf", "--config", str(tiny), "--html", str(tmp_path / "none.html"), "--out", str(out)]) == 2
    assert not out.exists()


def test_without_weasyprint_the_problem_is_named_and_nothing_is_written(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "weasyprint", None)  # import fails as if not installed
    problem = pdf.toolchain_problem()
    assert problem and "pip install" in problem and "pdf" in problem
    html = tmp_path / "study.html"
    html.write_text("<html><body>x</body></html>")
    with pytest.raises(StageError, match="WeasyPrint is not installed"):
        pdf.html_to_pdf(html, tmp_path / "study.pdf")
    assert not (tmp_path / "study.pdf").exists()


def _chart(path, width: float, height: float) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(width, height))
    ax.plot([0, 1], [0, 1])
    fig.savefig(path, dpi=150)
    plt.close(fig)


def test_printed_pages_keep_headings_figures_and_table_rows_whole(tmp_path):
    """A write-up with a long table, tall and wide figures and headings before each: on the
    printed pages no heading is left alone or at a page end, every figure has its caption on its
    page and fits it, and the long table repeats its header and splits no row."""
    _problem_or_skip()
    import pandas as pd

    from riverstudy.report.build import ReportContext, build_report

    rows = pd.DataFrame({"label": [f"bend/method {k} with a long name to wrap" for k in range(70)],
                         "chamfer_x_floor": [1.0 + k / 7 for k in range(70)], "wall_time_s": [3.0] * 70})
    rows.to_csv(tmp_path / "rows.csv", index=False)
    figures = {}
    for name, size in (("tall", (6.8, 11.0)), ("wide", (6.8, 2.0)), ("square", (6.8, 6.8))):
        _chart(tmp_path / f"{name}.png", *size)
        figures[name] = tmp_path / f"{name}.png"
    prose = " ".join(["The words of a paragraph that fills some of the page."] * 12)
    template = tmp_path / "t.md.j2"
    template.write_text("# A study\n\n" + "".join(
        f"## Section {k}\n\n{prose}\n\n{{{{ figure('{name}', 'Figure {k}. What it shows, at length.') }}}}\n\n"
        for k, name in enumerate(["square", "tall", "wide", "square", "wide"]))
        + "## The table\n\n{{ table('rows', caption='A long table. One row per method.') }}\n\n## After\n\nEnd.\n")
    context = ReportContext({"rows": tmp_path / "rows.csv"}, figures)
    build_report(template, context, tmp_path / "s.md", tmp_path / "s.html", "t")
    document = pdf.render_document(tmp_path / "s.html")
    assert len(document.pages) >= 5
    assert pdf.layout_problems(document) == []
    headers = []
    for page in document.pages:
        cells = [box for box in page._page_box.descendants() if box.element_tag == "th"]
        headers.append(bool(cells))
    table_pages = [k for k, page in enumerate(document.pages)
                   if any(box.element_tag == "td" for box in page._page_box.descendants())]
    assert len(table_pages) >= 2 and all(headers[k] for k in table_pages)  # the header on every page of it


def test_layout_problems_are_found(tmp_path):
    """The checker itself: a heading at a page end, a figure alone on a page, a split row."""
    _problem_or_skip()
    _chart(tmp_path / "tall.png", 6.8, 9.0)
    image = base64.b64encode((tmp_path / "tall.png").read_bytes()).decode()
    long_cell = "<br/>".join(["a long cell"] * 90)
    (tmp_path / "bad.html").write_text(  # forced breaks: the faults a page layout must not make
        f"<html><body><p>text</p><h2 style='break-after: page'>Orphan</h2>"
        f"<figure style='break-after: page'><img style='width:100%' src='data:image/png;base64,{image}'/></figure>"
        f"<h2>Next</h2><table><tr><td>{long_cell}</td></tr></table></body></html>")
    problems = pdf.layout_problems(pdf.render_document(tmp_path / "bad.html"))
    assert any("ends with the heading 'Orphan'" in p for p in problems), problems
    assert any("holds only a figure" in p for p in problems), problems
    assert any("table row is split" in p for p in problems), problems
