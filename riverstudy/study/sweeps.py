"""The swept keys (the one list: workflow, sweep table and sweep figures read it) and sweep points.

A sweep is a table (``sweeps.table``) with one column per swept key and optionally
``deformation`` (the terrain family a row varies, default ``sweeps.deformation``); each row
is a point. A point's values that differ from the study config are its variant values.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class SweptKey:
    """A key a sweep may vary: the config key it sets, its axis name, the products that depend on it."""

    name: str
    config_key: str  # dotted path; '{deformation}' stands for the point's deformation
    axis_name: str
    products: tuple[str, ...]  # products whose variant names carry it (see ``names.PRODUCT_KEYS``)

    def config_path(self, deformation: str = "") -> str:
        return self.config_key.format(deformation=deformation)


SWEPT_KEYS = (
    SweptKey("strength", "deformations.{deformation}.strength", "deformation strength", ("terrain",)),
    SweptKey("target_radius", "simulation.resolutions.low", "target particle radius [m]", ("low", "B", "B-flow", "C")),
    SweptKey("groups", "method_b.groups", "method B groups", ("B", "B-flow")),
    SweptKey("lattice_spacing", "method_a.lattice_spacing", "method A lattice spacing [m]", ("A",)),
    SweptKey("correspondences", "method_a.correspondences", "method A correspondences", ("A",)),
    # the scaling study's levels: the high-res runs and everything deformed from the reference
    SweptKey("high_radius", "simulation.resolutions.high", "high-res particle radius [m]",
             ("high", "A", "B", "B-flow", "C")),
)
SWEEP_KEYS = {key.name: key.config_key for key in SWEPT_KEYS}  # swept key -> the config key it sets
PARAMETER_NAMES = {key.name: key.axis_name for key in SWEPT_KEYS}  # swept key -> axis name of figures

FAMILY_COLUMN = "deformation"  # optional sweep-table column: the deformation a row varies
LEVEL_KEY = "high_radius"  # swept by the scaling study's levels (scaling.levels), not by a sweep table


def check_sweep_table(columns, source: str) -> None:
    """A sweep table may not vary the high-res radius: a level needs its own ground truth and noise
    floor, which the scaling study (``scaling.levels``) gives it and a sweep point does not."""
    if LEVEL_KEY in set(columns):
        raise ValueError(f"{source}: column {LEVEL_KEY!r} is not allowed in a sweep table; list the radii "
                         "under scaling.levels (each level is compared with its own ground truth and noise floor)")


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


def sweep_defaults(config: dict, deformation: str) -> dict[str, float]:
    """The study config's value of every swept key (a sweep point differs from these)."""
    defaults = {}
    for key in SWEPT_KEYS:
        node = config
        for part in key.config_path(deformation).split("."):
            node = node[part]
        defaults[key.name] = float(node)
    return defaults


def varied_values(point: dict, config: dict) -> dict[str, float]:
    """The swept values of ``point`` that differ from the study config (its deformation's, for strength)."""
    defaults = sweep_defaults(config, point_deformation(point, config))
    return {key: float(value) for key, value in point.items()
            if key != FAMILY_COLUMN and not math.isclose(float(value), defaults[key], rel_tol=1e-9)}


def variant_values(point: dict, config: dict) -> dict[str, str]:
    """``varied_values`` as they appear in variant names ('%g': 0.5, 8, 0.03)."""
    return {key: format(value, "g") for key, value in varied_values(point, config).items()}
