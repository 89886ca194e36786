"""Write the repository's results page (``docs/results.md``) and the README's summary from results/.

The results page is the study write-up (``paper/study.md.j2``, the same template the HTML
report is built from) with its figures copied beside it (``docs/figures/``) and linked, so a
repository host shows it as it is. The README's short summary is a second template rendered
into the block between two markers of the README; the rest of the README is prose and is
left as it is. Nothing on either page is typed by hand: every number comes from the tables.
"""

from __future__ import annotations

import argparse
import os
import shutil
from pathlib import Path

from riverstudy.io.atomic import atomic_output, write_text_atomic
from riverstudy.report.build import ReportContext, render_markdown
from riverstudy.stage import (INPUT, NAMED_INPUT, OUTPUT, OUTPUT_FOLDER, StageError, add_config_argument,
                              load_stage_config, named_arguments)

DEFAULT_BLOCK = "results-summary"


def block_markers(name: str = DEFAULT_BLOCK) -> tuple[str, str]:
    """The start and end lines of the README block ``name`` (config ``docs.readme_block``)."""
    return (f"<!-- {name}:start (written by `snakemake docs`; edits here are overwritten) -->",
            f"<!-- {name}:end -->")


SUMMARY_START, SUMMARY_END = block_markers()


def configure(parser: argparse.ArgumentParser) -> None:
    add_config_argument(parser)
    parser.add_argument("--template", required=True, type=INPUT, help="Jinja2 Markdown template of the page (paper/study.md.j2)")
    parser.add_argument("--summary-template", type=INPUT, help="Jinja2 Markdown template of the README's summary block")
    parser.add_argument("--table", nargs="*", default=[], type=NAMED_INPUT, metavar="NAME=PATH", help="CSV tables the templates use")
    parser.add_argument("--figure", nargs="*", default=[], type=NAMED_INPUT, metavar="NAME=PATH", help="PNG figures the templates use")
    parser.add_argument("--out", required=True, type=OUTPUT, help="the Markdown page to write (docs/results.md)")
    parser.add_argument("--figures-dir", required=True, type=OUTPUT_FOLDER, help="folder the figures are copied to (docs/figures)")
    parser.add_argument("--readme", type=OUTPUT, help="README whose summary block is rewritten (needs --summary-template)")
    parser.add_argument("--block", default=DEFAULT_BLOCK, help=f"name of that README block (default {DEFAULT_BLOCK})")


def replace_block(text: str, block: str, source: str, name: str = DEFAULT_BLOCK) -> str:
    """``text`` with what stands between the markers of the block ``name`` replaced by ``block``."""
    opening, closing = block_markers(name)
    start, end = text.find(opening), text.find(closing)
    if start < 0 or end < start:
        raise StageError(f"{source}: no {name} block; expected a line {opening!r} followed by a line {closing!r}")
    return text[: start + len(opening)] + "\n" + block.strip() + "\n" + text[end:]


def copy_figures(figures: dict[str, str], folder: Path) -> dict[str, Path]:
    """Copy each figure to ``folder/<name>.png`` (atomically); the copies by name."""
    copies = {}
    for name, path in figures.items():
        copies[name] = folder / f"{name}.png"
        with atomic_output(copies[name]) as tmp:
            shutil.copyfile(path, tmp)
    return copies


def _page_context(tables: dict, figures: dict, config: dict, page: Path, folder: Path) -> ReportContext:
    links = Path(os.path.relpath(folder, page.parent)).as_posix()
    return ReportContext(tables, figures, facts={"config": config}, figure_links=links)


def run(args: argparse.Namespace) -> None:
    config = load_stage_config(args)
    if args.readme and not args.summary_template:
        raise StageError("--readme needs --summary-template (the block written into it)")
    tables = named_arguments("--table", args.table, "NAME=PATH")
    figures = copy_figures(named_arguments("--figure", args.figure, "NAME=PATH"), Path(args.figures_dir))
    page = Path(args.out)
    write_text_atomic(page, render_markdown(args.template, _page_context(tables, figures, config, page,
                                                                          Path(args.figures_dir))))
    if args.readme:
        readme = Path(args.readme)
        summary = render_markdown(args.summary_template, _page_context(tables, figures, config, readme,
                                                                        Path(args.figures_dir)))
        write_text_atomic(readme, replace_block(readme.read_text(), summary, str(readme), args.block))
