"""Stability: error (``render.stability_error``, noise-floor multiples, log) of each method
against the deformation strength, the breakdown threshold (``metrics.breakdown_multiple``)
drawn, the points where a method breaks down marked with the reason (above the threshold, no
result, or the sweep's ``reason``, e.g. degenerate groups). ``--points`` also writes the
per-point breakdown table (CSV with provenance lines).
"""

from __future__ import annotations

import argparse
import logging

from riverstudy.metrics.tables import write_table
from riverstudy.stage import add_config_argument, load_stage_config
from riverstudy.viz.metadata import figure_metadata
from riverstudy.viz.sweep_plot import first_breakdown, read_sweep, stability_figure

log = logging.getLogger(__name__)


def configure(parser: argparse.ArgumentParser) -> None:
    add_config_argument(parser)
    parser.add_argument("--sweep", required=True, help="sweep results table with a 'strength' column (CSV)")
    parser.add_argument("--title", default="", help="figure title")
    parser.add_argument("--out", required=True, help="figure (PNG)")
    parser.add_argument("--points", help="also write the breakdown of every point (CSV)")


def run(args: argparse.Namespace) -> None:
    config = load_stage_config(args)
    error = config["render"]["stability_error"]
    table = read_sweep(args.sweep, ["strength", error])
    metadata = figure_metadata(config, "figure-stability", config_file=args.config, sweep=args.sweep)
    points = stability_figure(args.out, table, error, config["metrics"]["breakdown_multiple"], title=args.title,
                              metadata=metadata)
    if args.points:
        write_table(args.points, points, config, stage="figure-stability", sweep=args.sweep, error=error)
    for label, strength in first_breakdown(points).items():
        log.info("%s breaks down at strength %g", label, strength)
    log.info("stability of %d labels -> %s", points["label"].nunique(), args.out)
