"""The terrains a study config names: ``base`` (its ``terrain`` section) or a deformation's name."""

from __future__ import annotations

from riverstudy.budget import check_memory
from riverstudy.config import ConfigError
from riverstudy.terrain.deform import deformed_params
from riverstudy.terrain.generate import RiverTerrain


def terrain_params(config: dict, name: str) -> dict:
    """Parameters of the terrain called ``name``: ``base`` or a deformation's name."""
    if name == "base":
        return config["terrain"]
    deformations = config["deformations"]
    if name not in deformations:
        raise ConfigError(
            f"terrain name {name!r} is neither 'base' nor a key of 'deformations' "
            f"(allowed: base, {', '.join(sorted(deformations))})"
        )
    return deformed_params(config["terrain"], deformations[name])


TERRAIN_CELL_BYTES = 128  # per height-field cell: heights, channel coordinates, their temporaries


def terrain_from_config(config: dict, name: str) -> RiverTerrain:
    """The terrain called ``name`` (``base`` or a deformation's name) of a validated config."""
    params = terrain_params(config, name)
    cells = (params["length"] / params["grid_spacing"] + 1) * (params["width"] / params["grid_spacing"] + 1)
    check_memory(f"terrain {name!r}'s height field of {cells:,.0f} cells", cells * TERRAIN_CELL_BYTES, config,
                 "raise terrain.grid_spacing (or lower terrain.length and terrain.width)")
    return RiverTerrain(params)
