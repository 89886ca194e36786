"""Build the study write-up (paper/) from results: a self-contained HTML and its Markdown."""

from __future__ import annotations

import argparse

from riverstudy.report.build import ReportContext, build_report
from riverstudy.stage import INPUT, NAMED_INPUT, OUTPUT, add_config_argument, load_stage_config, named_arguments


def configure(parser: argparse.ArgumentParser) -> None:
    add_config_argument(parser)
    parser.add_argument("--template", required=True, type=INPUT, help="Jinja2 Markdown template (paper/study.md.j2)")
    parser.add_argument("--table", nargs="*", default=[], type=NAMED_INPUT, metavar="NAME=PATH", help="CSV tables the template uses")
    parser.add_argument("--figure", nargs="*", default=[], type=NAMED_INPUT, metavar="NAME=PATH", help="PNG figures the template uses")
    parser.add_argument("--out-markdown", required=True, type=OUTPUT)
    parser.add_argument("--out-html", required=True, type=OUTPUT)


def run(args: argparse.Namespace) -> None:
    config = load_stage_config(args)
    context = ReportContext(named_arguments("--table", args.table, "NAME=PATH"),
                            named_arguments("--figure", args.figure, "NAME=PATH"), facts={"config": config})
    build_report(args.template, context, args.out_markdown, args.out_html,
                 title=f"riverstudy: {config['study']['name']} study")
