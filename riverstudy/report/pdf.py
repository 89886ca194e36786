"""The study write-up as PDF: the self-contained HTML report printed by WeasyPrint.

WeasyPrint (optional extra ``pdf``) needs the Pango system library; ``toolchain_problem``
says why a PDF cannot be made here, so the workflow can build one only where it can
(``render.report_pdf: auto``) or fail up front when one was asked for (``always``).
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from riverstudy.io.atomic import atomic_output
from riverstudy.stage import StageError, add_config_argument, load_stage_config

log = logging.getLogger(__name__)

# The printed page, over the screen style (report.build.STYLE): A4 portrait like a paper.
# Headings stay with what follows them, figures with their captions, table captions with
# their tables; a table that does not fit the rest of a page starts on the next one, and a
# table longer than a page repeats its header row and never splits a row. Figures are drawn
# at the text width (riverstudy.viz.plots.FIGURE_WIDTH, 6.8 in) and capped in height so a
# figure, its caption and the heading above it fit one page; wide tables are split by column
# in the template (the accuracy table's appendix) and set small enough to fit the width.
PAGE_CSS = """
@page { size: A4; margin: 18mm 17mm 20mm;
        @bottom-center { content: counter(page) " / " counter(pages); font: 8pt Helvetica, Arial, sans-serif;
                         color: #666; } }
html { font-size: 10pt; }
body { max-width: none; margin: 0; padding: 0; line-height: 1.4; orphans: 3; widows: 3; }
h1 { font-size: 17pt; margin: 0 0 8pt; }
h2 { font-size: 13pt; margin: 16pt 0 6pt; }
h3 { font-size: 11pt; margin: 12pt 0 4pt; }
h1, h2, h3, h4 { break-after: avoid; break-inside: avoid; }
p, li { orphans: 3; widows: 3; }
figure { break-inside: avoid; margin: 8pt 0 12pt; }
img { max-width: 100%; max-height: 150mm; width: auto; height: auto; image-resolution: 150dpi; }
figcaption, .caption { font-size: 8.5pt; }
.caption { break-after: avoid; }
.table-block { overflow: visible; break-inside: avoid; margin: 6pt 0 10pt; }
table { font-size: 7.5pt; max-width: 100%; }
thead { display: table-header-group; }
tr, th, td { break-inside: avoid; }
th, td { padding: 1.5pt 4pt; }
pre, code { white-space: pre-wrap; }
"""


def toolchain_problem() -> str | None:
    """None if a PDF can be made here, else why not (for logs and error messages)."""
    try:
        import weasyprint  # noqa: F401  (imports Pango through cffi: fails without it)
    except ImportError as error:
        return f"WeasyPrint is not installed ({error}); install the 'pdf' extra: pip install -e '.[pdf]'"
    except OSError as error:
        return f"WeasyPrint cannot load its system libraries (Pango): {error}"
    return None


def html_to_pdf(html_path: str | Path, pdf_path: str | Path) -> int:
    """Print the HTML file to ``pdf_path`` (atomically); returns the page count."""
    problem = toolchain_problem()
    if problem:
        raise StageError(problem)
    import weasyprint

    html_path = Path(html_path)
    if not html_path.is_file():
        raise StageError(f"--html {html_path}: no such file")
    document = weasyprint.HTML(filename=str(html_path)).render(
        stylesheets=[weasyprint.CSS(string=PAGE_CSS)])
    with atomic_output(pdf_path) as tmp:
        document.write_pdf(str(tmp))
    return len(document.pages)


def configure(parser: argparse.ArgumentParser) -> None:
    add_config_argument(parser)
    parser.add_argument("--html", required=True, help="the report's self-contained HTML")
    parser.add_argument("--out", required=True, help="PDF to write")


def run(args: argparse.Namespace) -> None:
    load_stage_config(args)  # validated like every stage: a bad config fails before any work
    pages = html_to_pdf(args.html, args.out)
    log.info("%s -> %s (%d pages)", args.html, args.out, pages)
