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
from riverstudy.stage import INPUT, OUTPUT, StageError, add_config_argument, load_stage_config

log = logging.getLogger(__name__)

# Figures are as wide as the page; tables may be wider than a portrait page, so landscape.
PAGE_CSS = "@page { size: A4 landscape; margin: 14mm } img { max-width: 100%; height: auto } " \
           "table { font-size: 8pt } pre, code { white-space: pre-wrap }"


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
    parser.add_argument("--html", required=True, type=INPUT, help="the report's self-contained HTML")
    parser.add_argument("--out", required=True, type=OUTPUT, help="PDF to write")


def run(args: argparse.Namespace) -> None:
    load_stage_config(args)  # validated like every stage: a bad config fails before any work
    pages = html_to_pdf(args.html, args.out)
    log.info("%s -> %s (%d pages)", args.html, args.out, pages)
