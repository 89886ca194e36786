"""Generate a river terrain (``base`` or a named deformation) as HDF5 plus a .vtp mesh."""

from __future__ import annotations

import argparse
import logging

from riverstudy.io.atomic import atomic_outputs, save_mesh
from riverstudy.stage import OUTPUT, add_config_argument, load_stage_config
from riverstudy.terrain.from_config import terrain_from_config
from riverstudy.terrain.generate import save_terrain, terrain_mesh

log = logging.getLogger(__name__)


def configure(parser: argparse.ArgumentParser) -> None:
    add_config_argument(parser)
    parser.add_argument("--name", required=True, help="'base' or a key of the config's 'deformations'")
    parser.add_argument("--out", required=True, type=OUTPUT, help="terrain HDF5 file")
    parser.add_argument("--mesh", type=OUTPUT, help="also write the surface mesh (.vtp) here")


def run(args: argparse.Namespace) -> None:
    config = load_stage_config(args)
    terrain = terrain_from_config(config, args.name)
    with atomic_outputs(args.out, args.mesh) as (out, mesh):
        save_terrain(terrain, out, config=config, seed=config["study"]["seed"], name=args.name)
        if mesh:
            save_mesh(terrain_mesh(terrain), mesh)
    log.info("terrain %s: channel length %.3f m -> %s", args.name, terrain.length, args.out)
