"""Build the study write-up: a Jinja2 Markdown template in ``paper/`` filled from results/.

Nothing in the write-up is typed by hand: the template refers to tables (CSV files,
rendered as Markdown tables), numbers (looked up in those tables) and figures (PNG files,
embedded as data URIs so the HTML is one self-contained file).
"""

from __future__ import annotations

import base64
import html
import os
import re
from pathlib import Path

import jinja2
import numpy as np
import pandas as pd
from markdown_it import MarkdownIt

from riverstudy.io.atomic import write_text_atomic
from riverstudy.io.tables import markdown_table, read_table, significant
from riverstudy.report.columns import SUMMARY_APPENDIX, SUMMARY_MAIN, header
from riverstudy.report.findings import ERRORS, onset_counts, terrain_findings

# The screen page: a text column of about 64 characters' measure, figures as wide as the column
# (they are drawn for it: riverstudy.viz.plots.FIGURE_WIDTH), tables scrolled sideways rather
# than cut if a window is narrower than they are. The printed page adds PRINT_STYLE.
STYLE = """
body { font-family: Georgia, 'Times New Roman', serif; max-width: 64rem; margin: 2rem auto; padding: 0 1rem;
       line-height: 1.5; color: #222; }
h1, h2, h3 { font-family: Helvetica, Arial, sans-serif; line-height: 1.25; }
.table-block { overflow-x: auto; margin: 1rem 0 1.4rem; }
table { border-collapse: collapse; margin: 0.3rem 0; font-size: 0.85rem; font-variant-numeric: tabular-nums; }
th, td { border: 1px solid #bbb; padding: 0.25rem 0.5rem; text-align: right; }
th { background: #f0f0f0; vertical-align: bottom; font-family: Helvetica, Arial, sans-serif; font-weight: 600;
     font-size: 0.8rem; }
td:first-child, th:first-child { text-align: left; white-space: nowrap; }
figure { margin: 1.2rem 0 1.6rem; }
img { max-width: 100%; height: auto; display: block; margin: 0.5rem auto; }
figcaption, .caption { font-size: 0.9rem; color: #333; line-height: 1.4; }
figcaption { text-align: left; margin: 0.3rem 0 0; }
.caption { margin: 0 0 0.3rem; }
code { background: #f5f5f5; padding: 0 0.2rem; }
"""

KEEP_ROWS = 30  # tables up to this many rows stay on one page; longer ones split between rows
# The printed page (a print style sheet after STYLE; WeasyPrint's PDF uses it): A4 portrait like a paper.
# Headings stay with what follows them, figures with their captions, table captions with
# their tables; a table that does not fit the rest of a page starts on the next one, and a
# table longer than a page repeats its header row and never splits a row. Figures are drawn
# at the text width (riverstudy.viz.plots.FIGURE_WIDTH, 6.8 in) and capped in height so a
# figure, its caption and the heading above it fit one page; wide tables are split by column
# in the template (the accuracy table's appendix) and set small enough to fit the width.
PRINT_STYLE = """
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
figure.tall img { max-height: 215mm; }
figcaption, .caption { font-size: 8.5pt; }
.caption { break-after: avoid; }
.table-block { overflow: visible; margin: 6pt 0 10pt; }
.table-block.keep { break-inside: avoid; }
table { font-size: 7.5pt; max-width: 100%; }
td:first-child, th:first-child { white-space: normal; }  /* on paper a long row label wraps, never widens the table past the page */
thead { display: table-header-group; }
tr, th, td { break-inside: avoid; }
th, td { padding: 1.5pt 4pt; }
pre, code { white-space: pre-wrap; }
"""


class ReportContext:
    """What a template may use: ``table(name)``, ``figure(name, caption)``, ``value(...)``.

    Figures are embedded as data URIs (one self-contained HTML file) unless ``figure_links``
    names the folder, relative to the rendered page, that holds them as ``<name>.png``: then a
    figure is a Markdown image link (the pages under ``docs/``, read on a repository host).
    """

    def __init__(self, tables: dict[str, str | os.PathLike], figures: dict[str, str | os.PathLike],
                 facts: dict | None = None, figure_links: str | None = None):
        self._tables = {name: Path(path) for name, path in tables.items()}
        self._figures = {name: Path(path) for name, path in figures.items()}
        self.facts = facts or {}
        self.figure_links = figure_links
        self._cache: dict[str, pd.DataFrame] = {}

    def frame(self, name: str) -> pd.DataFrame:
        if name not in self._tables:
            raise KeyError(f"report template asks for table {name!r}; available: {sorted(self._tables)}")
        if name not in self._cache:
            self._cache[name] = read_table(self._tables[name])
        return self._cache[name]

    def table(self, name: str, columns: list[str] | None = None, caption: str = "", headers: str = "columns",
              digits: int = 3, notes: tuple[str, ...] = (), drop_labels: str | None = None) -> str:
        """A table of the write-up: the ``columns`` there are (all by default), headed by words and
        units (``report.columns``), every number with ``digits`` significant digits, followed by
        its interval where the table has one that is not the value itself (``with_intervals``);
        ``caption`` above it, its first sentence in bold. In the ``notes`` columns a sentence (a fit's reason
        for refusing) becomes a numbered note below the table, so it does not stretch its row over
        half a page. ``drop_labels``: a regular expression; rows whose ``label`` it matches are left out
        (the further noise-floor pairs of a study with several seeds: their spread is the intervals)."""
        full = self.frame(name)
        if drop_labels:
            full = full[~full["label"].astype(str).str.contains(drop_labels, regex=True)]
        frame = full[[c for c in columns if c in full.columns]] if columns else full
        frame = with_intervals(frame, full, digits)
        frame, texts = as_notes(frame, [column for column in notes if column in frame.columns])
        frame = frame.rename(columns={column: header(column, headers) for column in frame.columns})
        table = markdown_table(frame, digits=digits)
        if self.figure_links is not None:  # a repository's Markdown page: no HTML
            listed = "".join(f"\n\n[{number}] {text}" for number, text in enumerate(texts, 1))
            return (f"{_lead(caption, '**')}\n\n{table}" if caption else table) + listed
        lead = f'<p class="caption">{_lead(html.escape(caption), "b")}</p>\n\n' if caption else ""
        listed = "".join(f'\n<p class="caption">[{number}] {html.escape(text)}</p>' for number, text in enumerate(texts, 1))
        keep = " keep" if len(frame) <= KEEP_ROWS else ""  # a short table is never split over pages
        return f'<div class="table-block{keep}">\n\n{lead}{table}\n{listed}</div>'

    def value(self, name: str, column: str, where: dict | None = None, fmt: str = ".3g") -> str:
        """One number from a table: the row matching ``where`` (column -> value)."""
        frame = self.frame(name)
        for key, wanted in (where or {}).items():
            frame = frame[frame[key] == wanted]
        if len(frame) != 1:
            raise KeyError(f"report: table {name!r} has {len(frame)} rows matching {where}, expected 1")
        number = frame[column].iloc[0]
        return format(number, fmt) if isinstance(number, (int, float)) else str(number)

    def rows(self, name: str, where: dict | None = None) -> list[dict]:
        """Rows of a table (matching ``where``) for loops in the template."""
        frame = self.frame(name)
        for key, wanted in (where or {}).items():
            frame = frame[frame[key] == wanted]
        return frame.to_dict("records")

    def figure(self, name: str, caption: str = "", tall: bool = False) -> str:
        """A figure with its caption below it (first sentence in bold); ``tall``: one that may take
        most of a printed page (a grid of many panel rows) rather than be shrunk to the usual cap."""
        if name not in self._figures:
            raise KeyError(f"report template asks for figure {name!r}; available: {sorted(self._figures)}")
        caption = " ".join(caption.split())
        if self.figure_links is not None:
            return f"![{name}]({self.figure_links}/{name}.png)\n\n{_lead(caption, '**')}" if caption else \
                f"![{name}]({self.figure_links}/{name}.png)"
        data = base64.b64encode(self._figures[name].read_bytes()).decode()
        kind = ' class="tall"' if tall else ""
        return (f'<figure{kind}><img alt="{html.escape(name)}" '
                f'src="data:image/png;base64,{data}"/>'
                f"<figcaption>{_lead(html.escape(caption), 'b')}</figcaption></figure>")

    def findings(self, terrain: str) -> dict:
        """What the summary table says about ``terrain`` (``report.findings.terrain_findings``)."""
        return terrain_findings(self.frame("summary"), terrain)

    def onsets(self) -> dict:
        """How well the stability sweep brackets its onsets (``report.findings.onset_counts``)."""
        return onset_counts(self.frame("stability_brackets"))

    def has_figure(self, name: str) -> bool:
        return name in self._figures

    def has_table(self, name: str) -> bool:
        return name in self._tables


def with_intervals(frame: pd.DataFrame, full: pd.DataFrame, digits: int) -> pd.DataFrame:
    """``frame`` with every column ``c`` whose interval ``c_lo``, ``c_hi`` the table ``full`` holds
    written as "value [lo–hi]" in the rows where the interval is not the value itself (several
    seeds: the summary's noise-floor pairs and replicates). A row with one seed keeps its bare
    number, so a single-seed study's tables are unchanged. (Such a column is text, so it is set
    left-aligned.)"""
    frame = frame.copy()
    for column in frame.columns:
        ends = [f"{column}_lo", f"{column}_hi"]
        if not set(ends) <= set(full.columns) or not pd.api.types.is_numeric_dtype(frame[column]):
            continue
        value = frame[column].to_numpy(dtype=float)
        low, high = (full.loc[frame.index, end].to_numpy(dtype=float) for end in ends)
        spread = np.isfinite(low) & np.isfinite(high) & ((low != value) | (high != value))
        if not spread.any():
            continue
        frame[column] = [f"{significant(v, digits)} [{significant(lo, digits)}–{significant(hi, digits)}]"
                         if wide else significant(v, digits)
                         for v, lo, hi, wide in zip(value, low, high, spread)]
    return frame


NOTE_LENGTH = 12  # a cell of a notes column longer than this ('ok', 'constant' are not) becomes a note


def as_notes(frame: pd.DataFrame, columns: list[str]) -> tuple[pd.DataFrame, list[str]]:
    """``frame`` with each long text in ``columns`` replaced by its note number ('[1]', ...; one
    number per distinct text, in order of appearance), and the texts in that order."""
    texts: list[str] = []
    frame = frame.copy()
    for column in columns:
        def marker(value):
            if not isinstance(value, str) or len(value) <= NOTE_LENGTH:
                return value
            if value not in texts:
                texts.append(value)
            return f"[{texts.index(value) + 1}]"

        frame[column] = frame[column].map(marker)
    return frame, texts


def _lead(text: str, emphasis: str) -> str:
    """``text`` with its first sentence set off: in Markdown ``**...**``, in HTML ``<b>...</b>``."""
    match = re.match(r"(.+?[.:])(\s|$)", text)
    if not match:
        return text
    head, rest = match.group(1), text[match.end(1):]
    if emphasis == "**":
        return f"**{head}**{rest}"
    return f"<{emphasis}>{head}</{emphasis}>{rest}"


def render_markdown(template_path: str | os.PathLike, context: ReportContext) -> str:
    template_path = Path(template_path)
    environment = jinja2.Environment(
        loader=jinja2.FileSystemLoader(template_path.parent),
        undefined=jinja2.StrictUndefined,  # a missing result is an error, never a blank
        keep_trailing_newline=True,
    )
    environment.filters["sig"] = significant  # {{ x | sig }}: 3 significant digits, {{ x | sig(2) }}: 2
    template = environment.get_template(template_path.name)
    return template.render(table=context.table, figure=context.figure, value=context.value, rows=context.rows,
                           has_figure=context.has_figure, has_table=context.has_table, facts=context.facts,
                           findings=context.findings, onsets=context.onsets, error_names=ERRORS, summary_main=SUMMARY_MAIN,
                           summary_appendix=SUMMARY_APPENDIX)


def markdown_to_html(markdown: str, title: str) -> str:
    body = MarkdownIt("commonmark", {"html": True}).enable("table").render(markdown)
    return (f"<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"/>"
            f"<title>{html.escape(title)}</title><style>{STYLE}</style>\n<style media=\"print\">{PRINT_STYLE}</style>"
            f"</head>\n<body>\n{body}</body></html>\n")


def build_report(template_path, context: ReportContext, out_markdown, out_html, title: str) -> None:
    markdown = render_markdown(template_path, context)
    write_text_atomic(out_markdown, markdown)
    write_text_atomic(out_html, markdown_to_html(markdown, title))
