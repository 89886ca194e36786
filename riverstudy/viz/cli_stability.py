"""Stability: one panel per error of ``render.stability_errors`` (noise-floor multiples, log),
each method's error against the deformation strength (one line per terrain family), the breakdown threshold (``metrics.breakdown_multiple``)
drawn, the points where a method breaks down marked with the reason (above the threshold, no
result, or the sweep's ``reason``, e.g. degenerate groups). ``--points`` also writes the
per-point breakdown table (CSV with provenance lines).
"""

from __future__ import annotations

import argparse
import logging

from riverstudy.io.tables import write_table
from riverstudy.metrics.summary import pool_floors
from riverstudy.stage import INPUT, OUTPUT, add_config_argument, load_stage_config
from riverstudy.viz.metadata import figure_metadata
from riverstudy.viz.sweep_plot import (breakdown_brackets, breakdown_onsets, first_breakdown, prepare,
                                      read_sweep_table, stability_figure, terrain_family)

log = logging.getLogger(__name__)


def configure(parser: argparse.ArgumentParser) -> None:
    add_config_argument(parser)
    parser.add_argument("--sweep", required=True, type=INPUT, help="sweep results table with a 'strength' column (CSV)")
    parser.add_argument("--title", default="", help="figure title")
    parser.add_argument("--out", required=True, type=OUTPUT, help="figure (PNG)")
    parser.add_argument("--points", type=OUTPUT, help="also write the breakdown of every point (CSV)")
    parser.add_argument("--onsets", type=OUTPUT, help="also write, per family and method, the strength where each error breaks "
                                         "down (CSV)")
    parser.add_argument("--brackets", type=OUTPUT, help="also write, per family, method and error, the onset, the last "
                                           "holding strength below it and whether the sweep brackets it (CSV)")


def run(args: argparse.Namespace) -> None:
    config = load_stage_config(args)
    errors = config["render"]["stability_errors"]
    family = config["sweeps"]["stability_floor"] == "family"
    table = read_sweep_table(args.sweep, ["strength"] + errors + (["is_noise_floor"] if family else []))
    if family:
        metrics = config["metrics"]
        table = pool_floors(table, terrain_family(table), metrics["breakdown_multiple"], metrics["breakdown_errors"],
                            metrics["interval_percentiles"])
    table = prepare(table)
    metadata = figure_metadata(config, "figure-stability", config_file=args.config, sweep=args.sweep)
    points = stability_figure(args.out, table, errors, config["metrics"]["breakdown_multiple"], title=args.title,
                              metadata=metadata, baseline=config["sweeps"]["stability_baseline"])
    if args.points:
        write_table(args.points, points, config, stage="figure-stability", sweep=args.sweep, errors=",".join(errors))
    criterion = dict(errors=",".join(errors), breakdown_multiple=config["metrics"]["breakdown_multiple"],
                     stability_baseline=config["sweeps"]["stability_baseline"],
                     stability_floor=config["sweeps"]["stability_floor"],
                     breakdown_errors=",".join(config["metrics"]["breakdown_errors"]))
    if args.onsets:
        write_table(args.onsets, breakdown_onsets(points), config, stage="figure-stability", sweep=args.sweep,
                    **criterion)
    if args.brackets:
        write_table(args.brackets, breakdown_brackets(points), config, stage="figure-stability", sweep=args.sweep,
                    **criterion)
    for label, strength in first_breakdown(points).items():
        log.info("%s breaks down at strength %g", label, strength)
    log.info("stability of %d labels -> %s", points["label"].nunique(), args.out)
