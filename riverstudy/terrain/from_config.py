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


def height_map_settings(config: dict, name: str) -> dict | None:
    """The ``height_map`` settings of terrain ``name`` (a deformation's over the base's), or None
    for the procedural terrains."""
    base = config["terrain"].get("height_map") or {}
    if "heights" not in base:  # the procedural terrain (the section's defaults alone)
        return None
    if name == "base":
        return dict(base)
    own = config["deformations"].get(name, {}).get("height_map")
    if own is None:
        raise ConfigError(f"key 'deformations.{name}.height_map' is missing: with terrain.height_map every "
                          "deformed terrain gives its own height map and centerline (heights, centerline)")
    if _is_geotiff(own["heights"]) and not _is_geotiff(base["heights"]):
        # a GeoTIFF's georeferencing is its grid: the base's spacing and origin (an array's or a
        # mesh's) would stretch and move it, so it keeps its own unless its section sets them
        base = {key: value for key, value in base.items() if key not in ("spacing", "origin")}
    return dict(base, **own)


def _is_geotiff(path: str) -> bool:
    from riverstudy.terrain.height_sources import GEOTIFF_SUFFIXES

    return str(path).lower().endswith(GEOTIFF_SUFFIXES)


def terrain_from_config(config: dict, name: str) -> RiverTerrain:
    """The terrain called ``name`` (``base`` or a deformation's name) of a validated config."""
    own = height_map_settings(config, name)
    if own is not None:
        from riverstudy.terrain.heightmap import HeightMapTerrain

        terrain_params(config, name)  # the name must be base or a deformation
        # spacing and origin may come from the file (a GeoTIFF's georeferencing, a mesh's bounds)
        return HeightMapTerrain.from_files(own["heights"], own.get("spacing"), own.get("origin"), own["centerline"],
                                           own["halfwidth"], own["scale"], own["offset"], own["emitter_s"],
                                           own["emitter_height"], own["outlet_margin"], own["fill"], config)
    params = terrain_params(config, name)
    cells = (params["length"] / params["grid_spacing"] + 1) * (params["width"] / params["grid_spacing"] + 1)
    check_memory(f"terrain {name!r}'s height field of {cells:,.0f} cells", cells * TERRAIN_CELL_BYTES, config,
                 "raise terrain.grid_spacing (or lower terrain.length and terrain.width)")
    return RiverTerrain(params)
