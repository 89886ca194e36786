"""River terrains: height fields with a carved meandering channel, and their deformations."""

from riverstudy.terrain.generate import RiverTerrain, load_terrain, save_terrain
from riverstudy.terrain.deform import (
    correspondence_map,
    deformed_params,
    sample_correspondences,
)
from riverstudy.terrain.from_config import terrain_from_config, terrain_params

__all__ = [
    "RiverTerrain",
    "correspondence_map",
    "deformed_params",
    "load_terrain",
    "sample_correspondences",
    "save_terrain",
    "terrain_from_config",
    "terrain_params",
]
