"""Import a user's terrain: a height map (.npy, 16-bit grayscale PNG, GeoTIFF) or a height-field
mesh (OBJ, PLY) and its channel centerline (CSV x,y) as a terrain file the stages read like a
generated one (HDF5 plus .vtp).

Heights are ``offset + scale * value`` in metres at ``origin + spacing * (column, row)`` (a
GeoTIFF's georeferencing and a mesh's lower bounds give them unless set; a mesh is resampled
on that grid, ``riverstudy.terrain.height_sources``); the
channel is ``halfwidth`` wide on each side of the centerline, the inflow (the emitter that
method B measures distances from) at arc length ``--emitter-s``.
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from riverstudy.io.atomic import atomic_outputs, save_mesh
from riverstudy.stage import INPUT, OUTPUT, add_config_argument, load_stage_config
from riverstudy.terrain.generate import save_terrain, terrain_mesh
from riverstudy.terrain.heightmap import FILL_RULES, HeightMapTerrain

log = logging.getLogger(__name__)


def configure(parser: argparse.ArgumentParser) -> None:
    add_config_argument(parser)
    parser.add_argument("--heights", required=True, type=INPUT,
                        help="height map (.npy, 16-bit grayscale .png, GeoTIFF .tif) or height-field mesh (.obj, .ply)")
    parser.add_argument("--spacing", type=float, nargs="+", metavar="M",
                        help="grid spacing in metres (one value, or x then y); required but for a georeferenced GeoTIFF")
    parser.add_argument("--origin", type=float, nargs=2, metavar=("X", "Y"),
                        help="position (m) of the first sample (row 0, column 0); default (0, 0), a mesh's lower "
                             "bounds, a GeoTIFF's south-west pixel centre")
    parser.add_argument("--fill", choices=FILL_RULES, default=FILL_RULES[0],
                        help="grid nodes without a height (mesh holes, nodata): refuse the file, or the nearest height")
    parser.add_argument("--scale", type=float, default=1.0, help="metres per height-map unit")
    parser.add_argument("--offset", type=float, default=0.0, help="height (m) of the value 0")
    parser.add_argument("--centerline", required=True, type=INPUT, help="channel centerline CSV, columns x,y")
    parser.add_argument("--halfwidth", required=True, type=float, help="channel half width (m)")
    parser.add_argument("--emitter-s", type=float, default=0.0, help="arc length (m) of the inflow cross-section")
    parser.add_argument("--name", default="", help="terrain name stored in the file (default: the file's stem)")
    parser.add_argument("--out", required=True, type=OUTPUT, help="terrain HDF5 file")
    parser.add_argument("--mesh", type=OUTPUT, help="also write the surface mesh (.vtp) here")


def run(args: argparse.Namespace) -> None:
    config = load_stage_config(args)
    if args.spacing is not None and len(args.spacing) not in (1, 2):
        raise ValueError(f"--spacing takes one or two values (x, y), got {len(args.spacing)}")
    terrain = HeightMapTerrain.from_files(args.heights, args.spacing, args.origin, args.centerline, args.halfwidth,
                                          args.scale, args.offset, args.emitter_s, fill=args.fill, memory_budget=config)
    with atomic_outputs(args.out, args.mesh) as (out, mesh):
        save_terrain(terrain, out, config=config, seed=config["study"]["seed"], name=args.name or Path(args.out).stem)
        if mesh:
            save_mesh(terrain_mesh(terrain), mesh)
    log.info("terrain from %s: grid %s, channel %.3f m -> %s", args.heights, terrain.heights.shape, terrain.length,
             args.out)
