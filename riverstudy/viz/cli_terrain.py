"""Render a terrain file off-screen (pyvista) to a PNG."""

from __future__ import annotations

import argparse

from riverstudy.stage import INPUT, OUTPUT, add_config_argument, load_stage_config
from riverstudy.terrain.generate import load_terrain
from riverstudy.viz.metadata import figure_metadata
from riverstudy.viz.render import render_scene
from riverstudy.viz.scenes import scene_marks, scene_mesh


def configure(parser: argparse.ArgumentParser) -> None:
    add_config_argument(parser)
    parser.add_argument("--terrain", required=True, type=INPUT, help="terrain HDF5 file")
    parser.add_argument("--title", default="")
    parser.add_argument("--out", required=True, type=OUTPUT, help="PNG file")


def run(args: argparse.Namespace) -> None:
    config = load_stage_config(args)
    terrain = load_terrain(args.terrain)
    render_scene(args.out, scene_mesh(terrain), title=args.title, window_size=config["render"]["window_size"],
                 metadata=figure_metadata(config, "render-terrain", terrain=args.terrain), marks=scene_marks(terrain))
