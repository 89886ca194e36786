"""The study write-up as PDF: the self-contained HTML report printed by WeasyPrint.

The page layout is the HTML's own print style (``report.build.PRINT_STYLE``), so a browser
prints the page alike; ``layout_problems`` says where a rendered document would not read well.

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

HEADINGS = ("h1", "h2", "h3", "h4")
SLACK = 1.0  # CSS px of rounding allowed at a page edge


def _boxes(page):
    return list(page._page_box.descendants())


def _label(element) -> str:
    text = " ".join("".join(element.itertext()).split())
    return (text[:60] + "...") if len(text) > 60 else text


def layout_problems(document) -> list[str]:
    """What a reader would trip over in a rendered ``weasyprint`` document, one sentence each:
    a page holding only a heading or only one figure, a page ending with a heading, a figure
    (image and caption) or a table row split over pages, an image or a table beyond the text
    area of its page. Empty when the layout reads well."""
    problems = []
    pages_of: dict[int, set[int]] = {}
    elements = {}
    for number, page in enumerate(document.pages, start=1):
        box = page._page_box
        left, top = box.content_box_x(), box.content_box_y()
        right, bottom = left + box.width, top + box.height
        body = box.children[0].children[0] if box.children and box.children[0].children else None
        blocks = [child for child in (body.children if body is not None else []) if child.element_tag]
        tags = [child.element_tag for child in blocks]
        if tags and all(tag in HEADINGS for tag in tags):
            problems.append(f"page {number} holds only a heading ({_label(blocks[0].element)!r})")
        if tags == ["figure"]:
            problems.append(f"page {number} holds only a figure ({_label(blocks[0].element)!r})")
        if tags and tags[-1] in HEADINGS and number < len(document.pages):
            problems.append(f"page {number} ends with the heading {_label(blocks[-1].element)!r}")
        for child in _boxes(page):
            tag = child.element_tag
            if tag in ("figure", "tr", "img") and child.element is not None:
                pages_of.setdefault(id(child.element), set()).add(number)
                elements[id(child.element)] = child.element
            if tag == "img" and type(child).__name__ == "InlineReplacedBox":
                if child.position_y + child.margin_height() > bottom + SLACK or \
                        child.position_x + child.margin_width() > right + SLACK:
                    problems.append(f"page {number}: an image runs beyond the text area")
            if tag == "table" and type(child).__name__ == "TableBox":
                if child.position_x + child.margin_width() > right + SLACK:
                    problems.append(f"page {number}: table ({_label(child.element)[:40]!r}) is wider than the "
                                    f"page ({child.margin_width():.0f} > {box.width:.0f} px)")
    for key, numbers in pages_of.items():
        element = elements[key]
        header_row = element.tag == "tr" and len(element) and all(cell.tag == "th" for cell in element)
        if len(numbers) > 1 and element.tag in ("figure", "tr") and not header_row:  # headers repeat by design
            what = "figure" if element.tag == "figure" else "table row"
            problems.append(f"pages {sorted(numbers)}: a {what} is split ({_label(element)!r})")
    return problems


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
    html_path = Path(html_path)
    if not html_path.is_file():
        raise StageError(f"--html {html_path}: no such file")
    document = render_document(html_path)
    for problem in layout_problems(document):
        log.warning("%s: %s", html_path, problem)
    with atomic_output(pdf_path) as tmp:
        document.write_pdf(str(tmp))
    return len(document.pages)


def render_document(html_path: str | Path):
    """The HTML laid out on the printed pages (a ``weasyprint`` document: pages and their boxes)."""
    import weasyprint

    return weasyprint.HTML(filename=str(html_path), media_type="print").render()


def configure(parser: argparse.ArgumentParser) -> None:
    add_config_argument(parser)
    parser.add_argument("--html", required=True, type=INPUT, help="the report's self-contained HTML")
    parser.add_argument("--out", required=True, type=OUTPUT, help="PDF to write")


def run(args: argparse.Namespace) -> None:
    load_stage_config(args)  # validated like every stage: a bad config fails before any work
    pages = html_to_pdf(args.html, args.out)
    log.info("%s -> %s (%d pages)", args.html, args.out, pages)
