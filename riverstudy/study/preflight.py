"""Checks the workflow runs on the config before it schedules any job (``workflows/rules/common.smk``).

The schema cannot see geometry: a deformation strength that carries the channel's banks out of
the domain is valid as a number, and the terrain stage refuses it only when its job runs — after
the study has spent its first simulations, and for a sweep point after most of the sweep. The
procedural terrains are analytic and cheap to build (tens of milliseconds), so every terrain the
study and its sweep table name is built here first, and the first that cannot be is an error
naming where it comes from. Terrains from height maps are read by their own stage.

No stage imports this module: it is the workflow's, so editing it re-runs no stage.
"""

from __future__ import annotations

import math

from riverstudy.study.sweeps import FAMILY_COLUMN, point_deformation
from riverstudy.terrain.deform import deformed_params
from riverstudy.terrain.from_config import height_map_settings, terrain_params
from riverstudy.terrain.generate import RiverTerrain


def check_terrains(config: dict, points=(), source: str = "sweep table") -> None:
    """Build the base terrain, each deformation and each sweep point's deformation at its strength
    (``points``: the sweep table's rows as dicts); raise ValueError naming the first that fails."""
    if height_map_settings(config, "base") is not None:
        return
    deformations = config["deformations"]
    wanted = [("terrain 'base'", terrain_params(config, "base"))] + [
        (f"deformation '{name}' (strength {deformations[name]['strength']:g})", terrain_params(config, name))
        for name in sorted(deformations)]
    for row, point in enumerate(points, start=1):
        if "strength" not in point or (isinstance(point["strength"], float) and math.isnan(point["strength"])):
            continue
        family = point_deformation(point, config)
        spec = dict(deformations[family], strength=float(point["strength"]))
        wanted.append((f"{source}, row {row} ({FAMILY_COLUMN} {family}, strength {float(point['strength']):g})",
                       deformed_params(config["terrain"], spec)))
    for where, params in wanted:
        try:
            RiverTerrain(params)
        except ValueError as error:
            raise ValueError(f"{where}: {error}") from None
