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
