"""Summarise a study: one row per compared label with key metrics, noise-floor multiples and cost.

Cost arguments name stages by ``--benchmarks NAME=PATH`` entries or directly by benchmark TSV
paths, joined with ``+`` (wall times add up, the memory peak is the largest):
``--cost bend/B=target_bend+fit_bend`` or ``--cost bend/A=bench/a.tsv``. ``--truth-cost``
gives the ground-truth re-simulation cost, per terrain (``bend=gt_bend``) or for all terrains
(``gt_bend``), for the speed-ups.
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from riverstudy.stage import INPUT, NAMED_INPUT, OUTPUT, StageError
from riverstudy.io.atomic import atomic_outputs, write_text_atomic
from riverstudy.io.tables import check_name, markdown_table, read_table, write_table
from riverstudy.metrics.columns import COMPARISON_COLUMNS
from riverstudy.metrics.summary import MARKDOWN_COLUMNS, stage_timings, summarize
from riverstudy.metrics.timing import StageCost, read_benchmark
from riverstudy.stage import add_config_argument, load_stage_config, named_arguments, split_assignment
from riverstudy.study.sweeps import FAMILY_COLUMN, check_sweep_columns

log = logging.getLogger(__name__)


def configure(parser: argparse.ArgumentParser) -> None:
    add_config_argument(parser)
    parser.add_argument("--comparisons", nargs="+", required=True, type=INPUT, help="comparison tables from 'riverstudy metrics'")
    parser.add_argument("--noise-floor", nargs="+", default=[], type=INPUT,
                        help="comparison table(s) of pairs of ground-truth runs (one or more per terrain: their median is the floor)")
    parser.add_argument("--replicates", nargs="*", default=[], type=INPUT,
                        help="further comparison tables of --comparisons labels, made with other seeds of their own "
                             "random inputs: medians and intervals over all of a label's tables")
    parser.add_argument("--benchmarks", nargs="*", default=[], type=NAMED_INPUT, metavar="NAME=PATH",
                        help="named Snakemake benchmark TSV files (every stage's cost is listed in --timings)")
    parser.add_argument("--cost", nargs="*", default=[], metavar="LABEL=STAGE[+STAGE...]",
                        help="cost of a label: benchmark names or TSV paths joined with '+'")
    parser.add_argument("--truth-cost", nargs="*", default=[], metavar="[TERRAIN=]STAGE[+STAGE...]",
                        help="cost of the ground-truth re-simulation (per terrain, or for all)")
    parser.add_argument("--sweep-point", nargs="*", default=[], metavar="KEY=VALUE",
                        help="the sweep point summarised (swept keys and 'deformation'): leading columns of the "
                             "summary, which 'riverstudy sweep-table' reads")
    parser.add_argument("--out", required=True, type=OUTPUT, help="summary table (CSV)")
    parser.add_argument("--markdown", type=OUTPUT, help="also write a Markdown rendering of the key columns")
    parser.add_argument("--timings", type=OUTPUT, help="also write every --benchmarks stage's wall time and memory (CSV)")


def _resolve_cost(option: str, spec: str, named: dict[str, StageCost]) -> tuple[StageCost, str]:
    """A cost from 'a+b+...' items (benchmark names or paths) and its readable description."""
    items = [item for item in spec.split("+")]
    if any(not item for item in items):
        raise StageError(f"{option} {spec!r}: empty stage between '+' signs")
    total, names = None, []
    for item in items:
        if item in named:
            cost, name = named[item], item
        elif Path(item).suffix.lower() in (".tsv", ".txt") or Path(item).exists():
            cost, name = read_benchmark(item), Path(item).stem
        else:
            raise StageError(f"{option} {spec!r}: {item!r} is neither a --benchmarks name "
                             f"({', '.join(sorted(named)) or 'none given'}) nor a benchmark file")
        total = cost if total is None else total + cost
        names.append(name.replace("#", "_"))
    return total, "+".join(names)


def run(args: argparse.Namespace) -> None:
    config = load_stage_config(args)
    named: dict[str, StageCost] = {}
    for name, path in named_arguments("--benchmarks", args.benchmarks, "NAME=PATH").items():
        named[check_name("--benchmarks name", name)] = read_benchmark(path)
    costs, cost_names = {}, {}
    for label, spec in named_arguments("--cost", args.cost, "LABEL=STAGE[+STAGE...]").items():
        costs[label], cost_names[label] = _resolve_cost("--cost", spec, named)
    truth_costs = {}
    for text in args.truth_cost:
        terrain, spec = split_assignment("--truth-cost", text, "TERRAIN=STAGE[+STAGE...]", name_optional=True)
        if terrain in truth_costs:
            raise StageError(f"--truth-cost: terrain {terrain or '(all)'!r} given twice")
        truth_costs[terrain], _ = _resolve_cost("--truth-cost", spec, named)

    point = named_arguments("--sweep-point", args.sweep_point, "KEY=VALUE")
    check_sweep_columns(point, [point[FAMILY_COLUMN]] if FAMILY_COLUMN in point else [], config, "--sweep-point")

    comparisons = [read_table(path, COMPARISON_COLUMNS) for path in args.comparisons]
    floors = [read_table(path, COMPARISON_COLUMNS) for path in args.noise_floor]
    summary = summarize(comparisons, floors, config["metrics"]["breakdown_multiple"], costs, truth_costs,
                        breakdown_errors=config["metrics"]["breakdown_errors"],
                        interval_percentiles=config["metrics"]["interval_percentiles"],
                        replicates=[read_table(path, COMPARISON_COLUMNS) for path in args.replicates])
    summary.insert(summary.columns.get_loc("wall_time_s"), "cost_stages",
                   summary["label"].map(cost_names).fillna(""))
    for position, (key, value) in enumerate(point.items()):
        summary.insert(position, key, value)

    provenance = dict(stage="summarize", config_file=str(args.config), comparisons=" ".join(args.comparisons),
                      noise_floor=" ".join(args.noise_floor), replicates=" ".join(args.replicates), benchmarks=" ".join(args.benchmarks),
                      cost=" ".join(args.cost), truth_cost=" ".join(args.truth_cost))
    if point:
        provenance["sweep_point"] = " ".join(args.sweep_point)
    with atomic_outputs(args.out, args.timings, args.markdown) as (out, timings, markdown):
        write_table(out, summary, config, table_kind="summary", **provenance)
        if timings:
            write_table(timings, stage_timings(named), config, table_kind="stage_timings", **provenance)
        if markdown:
            columns = [c for c in MARKDOWN_COLUMNS if c in summary.columns]
            write_text_atomic(markdown, markdown_table(summary[columns], aligned=False))
    log.info("summary of %d labels -> %s", len(summary), args.out)
