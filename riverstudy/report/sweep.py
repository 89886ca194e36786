"""Collect sweep-point summaries into one table, with why each failing row breaks down.

Each point's summary lies under a Paramspace path ``key~value/key~value/...``; the keys
become columns, so a row is (sweep point, label). ``varied`` names the parameter a
one-at-a-time row changes from the study config (``default`` for the study's own point).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np
import pandas as pd

from riverstudy.metrics.summary import FLOOR_COLUMNS
from riverstudy.metrics.tables import read_table, write_table
from riverstudy.stage import add_config_argument, load_stage_config

# Swept key -> the config key it sets (one table for the workflow and this module).
SWEEP_KEYS = {
    "strength": "deformations.{deformation}.strength",
    "target_radius": "simulation.resolutions.low",
    "groups": "method_b.groups",
    "lattice_spacing": "method_a.lattice_spacing",
    "correspondences": "method_a.correspondences",
}


def sweep_defaults(config: dict, deformation: str) -> dict[str, float]:
    """The study config's value of every swept key (a sweep point differs from these)."""
    defaults = {}
    for key, dotted in SWEEP_KEYS.items():
        node = config
        for part in dotted.format(deformation=deformation).split("."):
            node = node[part]
        defaults[key] = float(node)
    return defaults


def point_parameters(path: Path, root: Path) -> dict[str, float]:
    """``root/strength~1.0/groups~8/summary.csv`` -> {'strength': 1.0, 'groups': 8.0}."""
    parameters = {}
    for part in path.relative_to(root).parent.parts:
        key, sep, value = part.partition("~")
        if not sep:
            raise ValueError(f"{path}: path component {part!r} is not key~value (not a Paramspace path)")
        parameters[key] = float(value)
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


def sweep_table(summaries: list[Path], root: Path, config: dict, deformation: str) -> pd.DataFrame:
    defaults = sweep_defaults(config, deformation)
    multiple = config["metrics"]["breakdown_multiple"]
    frames = []
    for path in summaries:
        parameters = point_parameters(Path(path), root)
        unknown = sorted(set(parameters) - set(defaults))
        if unknown:
            raise ValueError(f"{path}: unknown sweep parameter(s) {unknown}; allowed: {sorted(defaults)}")
        summary = read_table(path)
        varied = [k for k, v in parameters.items() if not math.isclose(v, defaults[k], rel_tol=1e-9)]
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
    deformation = config["sweeps"]["deformation"] or sorted(config["deformations"])[0]
    table = sweep_table([Path(p) for p in args.summaries], Path(args.root), config, deformation)
    write_table(args.out, table, config, inputs=[str(p) for p in args.summaries])
