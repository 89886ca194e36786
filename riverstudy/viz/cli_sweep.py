"""Parameter sweeps: error (noise-floor multiples) and wall time of each method against each
swept parameter (one row of panels per parameter; errors from ``render.accuracy_errors``).

Input: the sweep results table (one row per (sweep point, label); the swept parameters as
columns plus the summary columns; see ``riverstudy.viz.sweep_plot``).
"""

from __future__ import annotations

import argparse
import logging

from riverstudy.stage import INPUT, OUTPUT, add_config_argument, load_stage_config
from riverstudy.viz.metadata import figure_metadata
from riverstudy.viz.sweep_plot import read_sweep, sweep_figure

log = logging.getLogger(__name__)


def configure(parser: argparse.ArgumentParser) -> None:
    add_config_argument(parser)
    parser.add_argument("--sweep", required=True, type=INPUT, help="sweep results table (CSV)")
    parser.add_argument("--title", default="", help="figure title")
    parser.add_argument("--out", required=True, type=OUTPUT, help="figure (PNG)")


def run(args: argparse.Namespace) -> None:
    config = load_stage_config(args)
    errors = config["render"]["accuracy_errors"]
    table = read_sweep(args.sweep, errors + ["wall_time_s"])
    metadata = figure_metadata(config, "figure-sweep", config_file=args.config, sweep=args.sweep)
    parameters = sweep_figure(args.out, table, errors, config["metrics"]["breakdown_multiple"], title=args.title,
                              metadata=metadata)
    log.info("sweep of %s -> %s", ", ".join(parameters), args.out)
