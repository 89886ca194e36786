"""Figures 6 and 7 of the paper: terrains, reference and target runs, and the deformed results.

Figure 6 (2 x 2): (a) base terrain, (b) the high-res reference run on it, (c) the deformed
terrain, (d) the low-res target run on (c). Figure 7: method A, method B and the ground truth
on the deformed terrain, then every ``--extra LABEL=PATH`` (e.g. B-flow, A+, B+), water drawn as
the surface reconstructed from the particles. The frame shown is ``render.frame`` (-1 = last).
"""

from __future__ import annotations

import argparse
import logging

from riverstudy.stage import INPUT, NAMED_INPUT, OUTPUT, add_config_argument, load_stage_config, named_arguments
from riverstudy.terrain.generate import load_terrain
from riverstudy.viz.metadata import figure_metadata
from riverstudy.viz.scenes import (METHOD_TITLES, channel_view_points, figure6, figure7, panel_name, read_water_frame,
                                   scene_marks, scene_mesh)

log = logging.getLogger(__name__)


def configure(parser: argparse.ArgumentParser) -> None:
    add_config_argument(parser)
    parser.add_argument("--base-terrain", required=True, type=INPUT, help="base terrain T0 (HDF5)")
    parser.add_argument("--deformed-terrain", required=True, type=INPUT, help="deformed terrain T1 (HDF5)")
    parser.add_argument("--reference", required=True, type=INPUT, help="high-res reference run on T0 (H5Part)")
    parser.add_argument("--target", required=True, type=INPUT, help="low-res target run on T1 (H5Part)")
    parser.add_argument("--method-a", required=True, type=INPUT, help="method A result on T1 (H5Part)")
    parser.add_argument("--method-b", required=True, type=INPUT, help="method B result on T1 (H5Part)")
    parser.add_argument("--truth", required=True, type=INPUT, help="high-res ground-truth run on T1 (H5Part)")
    parser.add_argument("--extra", action="append", default=[], type=NAMED_INPUT, metavar="LABEL=PATH",
                        help="a further Figure 7 panel (repeatable), e.g. B-flow=B-flow.h5")
    parser.add_argument("--fig6", required=True, type=OUTPUT, help="Figure 6 PNG")
    parser.add_argument("--fig7", required=True, type=OUTPUT, help="Figure 7 PNG")


def run(args: argparse.Namespace) -> None:
    config = load_stage_config(args)
    render = config["render"]
    extras = named_arguments("--extra", args.extra, "LABEL=PATH")
    # read everything before drawing anything: a bad input writes no figure
    base, deformed = load_terrain(args.base_terrain), load_terrain(args.deformed_terrain)
    frame = render["frame"]
    reference = read_water_frame(args.reference, frame)
    target = read_water_frame(args.target, frame)
    results = [(title, read_water_frame(path, frame))
               for title, path in zip(METHOD_TITLES, (args.method_a, args.method_b, args.truth))]
    results += [(panel_name(label), read_water_frame(path, frame)) for label, path in extras.items()]
    base_mesh, deformed_mesh = scene_mesh(base), scene_mesh(deformed)
    # one camera for both figures, framing both channels (panels compare across figures too)
    view = channel_view_points([base, deformed], render["view_margin"])
    inputs = dict(config_file=args.config, base_terrain=args.base_terrain, deformed_terrain=args.deformed_terrain,
                  reference=args.reference, target=args.target, method_a=args.method_a, method_b=args.method_b,
                  truth=args.truth, extra=" ".join(args.extra), frame=frame)
    figure6(args.fig6, base_mesh, deformed_mesh, reference, target, render, view,
            figure_metadata(config, "figure-scenes", figure="6", **inputs), marks=scene_marks(base))
    log.info("Figure 6 -> %s", args.fig6)
    figure7(args.fig7, deformed_mesh, results, render, view, figure_metadata(config, "figure-scenes", figure="7", **inputs),
            marks=scene_marks(deformed))
    log.info("Figure 7 (%d panels) -> %s", len(results), args.fig7)
