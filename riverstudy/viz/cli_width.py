"""Width and depth profiles along s of every label of one terrain (the paper's "too narrow").

Inputs: the ``*_profile.csv`` tables of ``riverstudy metrics`` (``--profiles``, one per label)
and optionally the noise floor's (``--noise-floor``), drawn as the band a re-simulation would
fall in.
"""

from __future__ import annotations

import argparse
import logging

from riverstudy.stage import INPUT, OUTPUT, add_config_argument, load_stage_config
from riverstudy.viz.metadata import figure_metadata
from riverstudy.viz.width_plot import read_profiles, select_terrain, width_figure

log = logging.getLogger(__name__)


def configure(parser: argparse.ArgumentParser) -> None:
    add_config_argument(parser)
    parser.add_argument("--profiles", nargs="+", required=True, type=INPUT, help="width profile tables (CSV), one per label")
    parser.add_argument("--noise-floor", type=INPUT, help="the noise floor's width profile table (CSV)")
    parser.add_argument("--terrain", help="terrain to plot (default: the only one in the profiles)")
    parser.add_argument("--title", default="", help="figure title")
    parser.add_argument("--out", required=True, type=OUTPUT, help="figure (PNG)")


def run(args: argparse.Namespace) -> None:
    config = load_stage_config(args)
    profiles = select_terrain(read_profiles(args.profiles), args.terrain)
    terrain = profiles["terrain"].iloc[0]
    floor = select_terrain(read_profiles([args.noise_floor]), terrain) if args.noise_floor else None
    title = args.title or f"width and depth along the channel: {terrain}"
    metadata = figure_metadata(config, "figure-width", config_file=args.config, profiles=" ".join(args.profiles),
                               noise_floor=args.noise_floor or "", terrain=args.terrain or "")
    width_figure(args.out, profiles, floor, title=title, metadata=metadata)
    log.info("width profiles of %d labels -> %s", profiles["label"].nunique(), args.out)
