"""Speed versus accuracy from the study summary: error (noise-floor multiples) against wall time.

One panel per ``render.accuracy_errors`` column; points coloured by terrain, each terrain's
Pareto front and ground-truth re-simulation cost marked, the noise floor (1) and the
breakdown multiple (``metrics.breakdown_multiple``) drawn as lines.
"""

from __future__ import annotations

import argparse
import logging

from riverstudy.metrics.summary import read_summary
from riverstudy.stage import INPUT, OUTPUT, add_config_argument, load_stage_config
from riverstudy.viz.accuracy import accuracy_figure
from riverstudy.viz.metadata import figure_metadata

log = logging.getLogger(__name__)


def configure(parser: argparse.ArgumentParser) -> None:
    add_config_argument(parser)
    parser.add_argument("--summary", required=True, type=INPUT, help="study summary table (CSV from 'riverstudy summarize')")
    parser.add_argument("--terrain", action="append", default=[],
                        help="only this terrain (repeatable; default: every terrain, coloured)")
    parser.add_argument("--title", default="", help="figure title")
    parser.add_argument("--out", required=True, type=OUTPUT, help="figure (PNG)")


def run(args: argparse.Namespace) -> None:
    config = load_stage_config(args)
    errors = config["render"]["accuracy_errors"]
    summary = read_summary(args.summary, errors)
    metadata = figure_metadata(config, "figure-accuracy", config_file=args.config, summary=args.summary,
                               terrain=" ".join(args.terrain))
    rows = accuracy_figure(args.out, summary, errors, config["metrics"]["breakdown_multiple"], args.terrain,
                           title=args.title, metadata=metadata, source=args.summary)
    log.info("speed vs accuracy of %d labels -> %s", len(rows), args.out)
