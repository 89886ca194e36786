"""Collect sweep-point summaries into one table, with why each failing row breaks down.

Each point's summary carries the point's values as columns (``riverstudy summarize
--sweep-point``, one column per swept key of ``riverstudy.study.sweeps``); they lead the
table, so a row is (sweep point, label). ``varied`` names the parameter a
one-at-a-time row changes from the study config (``default`` for the study's own point).
An optional ``deformation`` column names the terrain family a row varies (default
``sweeps.deformation``): strength rows of several families give one stability curve each.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pandas as pd

from riverstudy.metrics.summary import FLOOR_COLUMNS, breakdown_columns
from riverstudy.io.tables import read_table, write_table
from riverstudy.stage import INPUT, OUTPUT, add_config_argument, load_stage_config
from riverstudy.study.sweeps import FAMILY_COLUMN, SWEEP_KEYS, check_sweep_columns, point_deformation, varied_values


def point_parameters(summary: pd.DataFrame, path) -> dict[str, float | str]:
    """The sweep point a summary is for, from its point columns (``summarize --sweep-point``):
    {'strength': 1.0, 'groups': 8.0}. The ``deformation`` column, if any, stays a name."""
    columns = [column for column in summary.columns if column == FAMILY_COLUMN or column in SWEEP_KEYS]
    if not columns:
        raise ValueError(f"{path}: no sweep-point column (any of {[FAMILY_COLUMN, *SWEEP_KEYS]}): not the summary "
                         "of a sweep point (riverstudy summarize --sweep-point)")
    parameters = {}
    for column in columns:
        values = summary[column].dropna().unique()
        if len(values) != 1:
            raise ValueError(f"{path}: sweep-point column {column!r} must hold one value, found {list(values)}")
        parameters[column] = str(values[0]) if column == FAMILY_COLUMN else float(values[0])
    return parameters


def breakdown_reason(row: pd.Series, multiple: float, errors=None) -> str:
    """Why a method breaks down at this point, or '' where it holds: the worst of the ``errors``
    floor multiples (``metrics.breakdown_errors``; None: all of ``FLOOR_COLUMNS``) above ``multiple``."""
    if row.get("is_noise_floor", False):
        return ""
    columns = breakdown_columns(errors) if errors is not None else [column for column, _, _ in FLOOR_COLUMNS]
    # the lower end of each multiple's interval (the summary's *_lo; the value itself without one):
    # a breakdown is called only where it is significant
    multiples = {column: row.get(f"{column}_lo", row.get(column, np.nan)) for column in columns}
    if all(not np.isfinite(value) for value in multiples.values()):
        return "no result (metrics NaN)"
    worst_column = max((c for c, v in multiples.items() if np.isfinite(v)), key=lambda c: multiples[c])
    if multiples[worst_column] > multiple:
        return f"{worst_column.removesuffix('_x_floor')} {multiples[worst_column]:.1f}x floor > {multiple:g}x"
    return ""


def sweep_table(summaries: list[Path], config: dict) -> pd.DataFrame:
    multiple = config["metrics"]["breakdown_multiple"]
    frames = []
    for path in summaries:
        summary = read_table(path)
        parameters = point_parameters(summary, path)
        summary = summary.drop(columns=list(parameters))
        family = [parameters[FAMILY_COLUMN]] if FAMILY_COLUMN in parameters else []
        check_sweep_columns(parameters, family, config, str(path))
        parameters = {FAMILY_COLUMN: point_deformation(parameters, config),
                      **{k: v for k, v in parameters.items() if k != FAMILY_COLUMN}}
        varied = list(varied_values(parameters, config))
        summary.insert(0, "varied", "+".join(varied) if varied else "default")
        for position, (key, value) in enumerate(parameters.items()):
            summary.insert(position, key, value)
        summary["method"] = summary["label"].str.split("/", n=1).str[1].str.split("@").str[0]
        summary["reason"] = summary.apply(breakdown_reason, axis=1, multiple=multiple,
                                          errors=config["metrics"]["breakdown_errors"])
        frames.append(summary)
    if not frames:
        raise ValueError("sweep-table: no sweep summaries given")
    return pd.concat(frames, ignore_index=True)


def configure(parser: argparse.ArgumentParser) -> None:
    add_config_argument(parser)
    parser.add_argument("--summaries", nargs="+", required=True, type=INPUT, help="summary.csv of every sweep point")
    parser.add_argument("--out", required=True, type=OUTPUT, help="sweep table (CSV)")


def run(args: argparse.Namespace) -> None:
    config = load_stage_config(args)
    table = sweep_table([Path(p) for p in args.summaries], config)
    write_table(args.out, table, config, inputs=[str(p) for p in args.summaries])
