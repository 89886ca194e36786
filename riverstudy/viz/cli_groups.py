"""Figure 5 style: method B's groups, cross-section axes, per-axis scales and det(S_i).

From the groups table(s) of ``riverstudy deform-pca`` (``--groups`` for B, ``--groups-flow``
for B-flow); with ``--base-terrain``/``--deformed-terrain`` the plan view also shows both
channels' banks. The grouping of all frames superimposed (frame -1) is shown when the table
holds it, else the fit of frame ``render.frame``.
"""

from __future__ import annotations

import argparse
import logging

from riverstudy.stage import INPUT, OUTPUT, StageError
from riverstudy.stage import add_config_argument, load_stage_config
from riverstudy.terrain.generate import load_terrain
from riverstudy.viz.groups_plot import REFERENCE_COLOR, TARGET_COLOR, channel_banks, groups_figure, read_groups
from riverstudy.viz.metadata import figure_metadata

log = logging.getLogger(__name__)


def configure(parser: argparse.ArgumentParser) -> None:
    add_config_argument(parser)
    parser.add_argument("--groups", required=True, type=INPUT, help="method B groups table (CSV from deform-pca)")
    parser.add_argument("--groups-flow", type=INPUT, help="method B-flow groups table (CSV), a second row of panels")
    parser.add_argument("--base-terrain", type=INPUT, help="base terrain T0 (HDF5): its banks in the plan view")
    parser.add_argument("--deformed-terrain", type=INPUT, help="deformed terrain T1 (HDF5): its banks in the plan view")
    parser.add_argument("--title", default="", help="figure title")
    parser.add_argument("--out", required=True, type=OUTPUT, help="figure (PNG)")


def run(args: argparse.Namespace) -> None:
    config = load_stage_config(args)
    variants = [("method B", read_groups(args.groups))]
    if args.groups_flow:
        variants.append(("method B-flow", read_groups(args.groups_flow)))
    if bool(args.base_terrain) != bool(args.deformed_terrain):
        raise StageError("--base-terrain and --deformed-terrain go together (the plan view shows both channels)")
    banks = []
    if args.base_terrain:
        for path, color, name in ((args.base_terrain, REFERENCE_COLOR, "T0"),
                                  (args.deformed_terrain, TARGET_COLOR, "T1")):
            banks.append((channel_banks(load_terrain(path)), {"color": color, "lw": 0.6, "alpha": 0.35}))
    metadata = figure_metadata(config, "figure-groups", config_file=args.config, groups=args.groups,
                               groups_flow=args.groups_flow or "", base_terrain=args.base_terrain or "",
                               deformed_terrain=args.deformed_terrain or "")
    groups_figure(args.out, variants, frame=config["render"]["frame"], banks=banks, title=args.title,
                  metadata=metadata)
    log.info("groups figure (%d variant(s)) -> %s", len(variants), args.out)
