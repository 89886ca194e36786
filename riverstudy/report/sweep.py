"""Collect sweep-point summaries into one table, with why each failing row breaks down.

Each point's summary lies under a Paramspace path ``key~value/key~value/...``; the keys
become columns, so a row is (sweep point, label). ``varied`` names the parameter a
one-at-a-time row changes from the study config (``default`` for the study's own point).
An optional ``deformation`` column names the terrain family a row varies (default
``sweeps.deformation``): strength rows of several families give one stability curve each.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np
import pandas as pd

from riverstudy.metrics.summary import FLOOR_COLUMNS
from riverstudy.io.tables import read_table, write_table
from riverstudy.stage import add_config_argument, load_stage_config

# Swept key -> the config key it sets (one table for the workflow and this module).
SWEEP_KEYS = {
    "strength": "deformations.{deformation}.strength",
    "target_radius": "simulation.resolutions.low",
    "groups": "method_b.groups",
    "lattice_spacing": "method_a.lattice_spacing",
    "correspondences": "method_a.correspondences",
}


FAMILY_COLUMN = "deformation"  # optional sweep-table column: the deformation a row varies


def sweep_deformation(config: dict) -> str:
    """The deformation the sweep rows vary unless they name one (``sweeps.deformation``, else the first)."""
    return config["sweeps"]["deformation"] or sorted(config["deformations"])[0]


def check_sweep_columns(columns, families, config: dict, source: str) -> None:
    """Reject unknown sweep columns and deformation names, naming what is allowed."""
    unknown = sorted(set(columns) - set(SWEEP_KEYS) - {FAMILY_COLUMN})
    if unknown:
        raise ValueError(f"{source}: unknown sweep column(s) {unknown}; allowed: {sorted(SWEEP_KEYS)} "
                         f"and {FAMILY_COLUMN!r}")
    unknown = sorted(set(families) - set(config["deformations"]))
    if unknown:
        raise ValueError(f"{source}: column {FAMILY_COLUMN!r} names unknown deformation(s) {unknown}; "
                         f"allowed: {sorted(config['deformations'])}")


def point_deformation(point: dict, config: dict) -> str:
    return str(point.get(FAMILY_COLUMN, sweep_deformation(config)))


def varied_values(point: dict, config: dict) -> dict[str, float]:
    """The swept values of ``point`` that differ from the study config (its deformation's, for strength)."""
    defaults = sweep_defaults(config, point_deformation(point, config))
    return {key: float(value) for key, value in point.items()
            if key != FAMILY_COLUMN and not math.isclose(float(value), defaults[key], rel_tol=1e-9)}


def sweep_defaults(config: dict, deformation: str) -> dict[str, float]:
    """The study config's value of every swept key (a sweep point differs from these)."""
    defaults = {}
    for key, dotted in SWEEP_KEYS.items():
        node = config
        for part in dotted.format(deformation=deformation).split("."):
            node = node[part]
        defaults[key] = float(node)
    return defaults


def point_parameters(path: Path, root: Path) -> dict[str, float | str]:
    """``root/strength~1.0/groups~8/summary.csv`` -> {'strength': 1.0, 'groups': 8.0}.

    The ``deformation`` component, if any, stays a name.
    """
    parameters = {}
    for part in path.relative_to(root).parent.parts:
        key, sep, value = part.partition("~")
        if not sep:
            raise ValueError(f"{path}: path component {part!r} is not key~value (not a Paramspace path)")
        parameters[key] = value if key == FAMILY_COLUMN else float(value)
    return parameters


def breakdown_reason(row: pd.Series, multiple: float) -> str:
    """Why a method breaks down at this point, or '' where it holds."""
    if row.get("is_noise_floor", False):
        return ""
    multiples = {column: row.get(column, np.nan) for column, _, _ in FLOOR_COLUMNS}
    if all(not np.isfinite(value) for value in multiples.values()):
        return "no result (metrics NaN)"
    worst_column = max((c for c, v in multiples.items() if np.isfinite(v)), key=lambda c: multiples[c])
    if multiples[worst_column] > multiple:
        return f"{worst_column.removesuffix('_x_floor')} {multiples[worst_column]:.1f}x floor > {multiple:g}x"
    return ""


def sweep_table(summaries: list[Path], root: Path, config: dict) -> pd.DataFrame:
    multiple = config["metrics"]["breakdown_multiple"]
    frames = []
    for path in summaries:
        parameters = point_parameters(Path(path), root)
        family = [parameters[FAMILY_COLUMN]] if FAMILY_COLUMN in parameters else []
        check_sweep_columns(parameters, family, config, str(path))
        parameters = {FAMILY_COLUMN: point_deformation(parameters, config),
                      **{k: v for k, v in parameters.items() if k != FAMILY_COLUMN}}
        summary = read_table(path)
        varied = list(varied_values(parameters, config))
        summary.insert(0, "varied", "+".join(varied) if varied else "default")
        for position, (key, value) in enumerate(parameters.items()):
            summary.insert(position, key, value)
        summary["method"] = summary["label"].str.split("/", n=1).str[1].str.split("@").str[0]
        summary["reason"] = summary.apply(breakdown_reason, axis=1, multiple=multiple)
        frames.append(summary)
    if not frames:
        raise ValueError("sweep-table: no sweep summaries given")
    return pd.concat(frames, ignore_index=True)


def configure(parser: argparse.ArgumentParser) -> None:
    add_config_argument(parser)
    parser.add_argument("--root", required=True, help="folder holding the Paramspace point folders")
    parser.add_argument("--summaries", nargs="+", required=True, help="summary.csv of every sweep point")
    parser.add_argument("--out", required=True, help="sweep table (CSV)")


def run(args: argparse.Namespace) -> None:
    config = load_stage_config(args)
    table = sweep_table([Path(p) for p in args.summaries], Path(args.root), config)
    write_table(args.out, table, config, inputs=[str(p) for p in args.summaries])
