"""Generate a river terrain (``base`` or a named deformation) as HDF5 plus a .vtp mesh."""

from __future__ import annotations

import argparse
import logging

from riverstudy.io.atomic import atomic_output
from riverstudy.stage import add_config_argument, load_stage_config
from riverstudy.terrain.from_config import terrain_from_config
from riverstudy.terrain.generate import save_terrain, terrain_mesh

log = logging.getLogger(__name__)


def configure(parser: argparse.ArgumentParser) -> None:
    add_config_argument(parser)
    parser.add_argument("--name", required=True, help="'base' or a key of the config's 'deformations'")
    parser.add_argument("--out", required=True, help="terrain HDF5 file")
    parser.add_argument("--mesh", help="also write the surface mesh (.vtp) here")


def run(args: argparse.Namespace) -> None:
    config = load_stage_config(args)
    terrain = terrain_from_config(config, args.name)
    save_terrain(terrain, args.out, config=config, seed=config["study"]["seed"], name=args.name)
    log.info("terrain %s: channel length %.3f m -> %s", args.name, terrain.length, args.out)
    if args.mesh:
        with atomic_output(args.mesh) as tmp:
            terrain_mesh(terrain).save(tmp)
