"""Table 1 of the paper reproduced: our wall times and speed-ups next to the paper's.

Rows: method A, method B (with its target simulation and fit as sub-rows), the high-res
re-simulation, then the study's extra variants and baselines, for one terrain (default: the
first deformation). Writes ``STEM.csv`` (with provenance comment lines), ``STEM.md`` and
``STEM.tex``.
"""

from __future__ import annotations

import argparse
import logging

from riverstudy.stage import StageError
from riverstudy.io.provenance import provenance_header
from riverstudy.io.tables import read_table, write_renderings
from riverstudy.metrics.summary import read_summary
from riverstudy.metrics.timing import read_benchmark
from riverstudy.report.table1 import DISPLAY_COLUMNS, caption, table1
from riverstudy.stage import INPUT, NAMED_INPUT, OUTPUT, add_config_argument, load_stage_config, split_assignment

log = logging.getLogger(__name__)


def configure(parser: argparse.ArgumentParser) -> None:
    add_config_argument(parser)
    parser.add_argument("--summary", required=True, type=INPUT, help="study summary table (CSV from 'riverstudy summarize')")
    parser.add_argument("--timings", type=INPUT, help="stage timings table (CSV from 'riverstudy summarize --timings'): "
                                          "method B's split into target simulation and fit")
    parser.add_argument("--stage", action="append", default=[], metavar="NAME=TSV", type=NAMED_INPUT,
                        help="method B's split given as Snakemake benchmark files, in order (repeatable), e.g. "
                             "'low-res target simulation=benchmarks/simulate/bend/low-seed3.tsv'; overrides --timings")
    parser.add_argument("--terrain", help="terrain (default: the first of the config's deformations)")
    parser.add_argument("--out", required=True, type=OUTPUT.stem(".csv", ".md", ".tex"),
                        help="output stem: STEM.csv, STEM.md and STEM.tex are written")


def run(args: argparse.Namespace) -> None:
    config = load_stage_config(args)
    if not args.terrain and not config["deformations"]:
        raise StageError(f"{args.config}: no deformations, so no terrain for Table 1 (give --terrain)")
    terrain = args.terrain or next(iter(config["deformations"]))  # the first one the config lists
    summary = read_summary(args.summary, ["frames", "cost_stages"])
    timings = read_table(args.timings, ["stage", "wall_time_s"]) if args.timings else None
    split = None
    if args.stage:
        split = []
        for item in args.stage:
            name, path = split_assignment("--stage", item, "NAME=TSV")
            split.append((name, read_benchmark(path).wall_time))
    frames = config["simulation"]["frames"]
    table = table1(summary, timings, terrain, frames=frames, split=split)
    header = provenance_header(config, config["study"]["seed"], stage="table1", config_file=args.config,
                               summary=args.summary, timings=args.timings or "", split=" ".join(args.stage),
                               terrain=terrain)
    paths = write_renderings(args.out, table.rename(columns=DISPLAY_COLUMNS), caption=caption(terrain, frames),
                             label="tab:timings", header=header)
    log.info("Table 1 (%d rows, terrain %s) -> %s", len(table), terrain, ", ".join(str(p) for p in paths))
