"""Build the study write-up (paper/) from results: a self-contained HTML and its Markdown, and
(``--out-config``) a copy of the effective config it was made from, for ``snakemake --report``."""

from __future__ import annotations

import argparse
import shutil

from riverstudy.io.atomic import atomic_output
from riverstudy.report.build import ReportContext, build_report
from riverstudy.stage import add_config_argument, load_stage_config, named_arguments


def configure(parser: argparse.ArgumentParser) -> None:
    add_config_argument(parser)
    parser.add_argument("--template", required=True, help="Jinja2 Markdown template (paper/study.md.j2)")
    parser.add_argument("--table", nargs="*", default=[], metavar="NAME=PATH", help="CSV tables the template uses")
    parser.add_argument("--figure", nargs="*", default=[], metavar="NAME=PATH", help="PNG figures the template uses")
    parser.add_argument("--out-markdown", required=True)
    parser.add_argument("--out-html", required=True)
    parser.add_argument("--out-config", help="copy of the effective config (--config) to write beside the report")


def run(args: argparse.Namespace) -> None:
    config = load_stage_config(args)
    context = ReportContext(named_arguments("--table", args.table, "NAME=PATH"),
                            named_arguments("--figure", args.figure, "NAME=PATH"), facts={"config": config})
    build_report(args.template, context, args.out_markdown, args.out_html,
                 title=f"riverstudy: {config['study']['name']} study")
    if args.out_config:
        with atomic_output(args.out_config) as tmp:
            shutil.copyfile(args.config, tmp)
