"""Import a user's terrain: a height map (.npy or 16-bit grayscale PNG) and its channel
centerline (CSV x,y) as a terrain file the stages read like a generated one (HDF5 plus .vtp).

Heights are ``offset + scale * value`` in metres at ``origin + spacing * (column, row)``; the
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
from riverstudy.terrain.heightmap import HeightMapTerrain, read_centerline, read_height_map

log = logging.getLogger(__name__)


def configure(parser: argparse.ArgumentParser) -> None:
    add_config_argument(parser)
    parser.add_argument("--heights", required=True, type=INPUT, help="height map: .npy, or 16-bit grayscale .png")
    parser.add_argument("--spacing", required=True, type=float, nargs="+", metavar="M",
                        help="grid spacing in metres (one value, or x then y)")
    parser.add_argument("--origin", type=float, nargs=2, default=(0.0, 0.0), metavar=("X", "Y"),
                        help="position (m) of the first sample (row 0, column 0)")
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
    if len(args.spacing) not in (1, 2):
        raise ValueError(f"--spacing takes one or two values (x, y), got {len(args.spacing)}")
    terrain = HeightMapTerrain(read_height_map(args.heights, args.scale, args.offset), args.spacing, args.origin,
                               read_centerline(args.centerline), args.halfwidth, args.emitter_s)
    with atomic_outputs(args.out, args.mesh) as (out, mesh):
        save_terrain(terrain, out, config=config, seed=config["study"]["seed"], name=args.name or Path(args.out).stem)
        if mesh:
            save_mesh(terrain_mesh(terrain), mesh)
    log.info("terrain from %s: grid %s, channel %.3f m -> %s", args.heights, terrain.heights.shape, terrain.length,
             args.out)
