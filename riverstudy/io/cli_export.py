"""Export a particle sequence for Blender, Houdini or Omniverse: PLY points per frame, a USD
point cache, or the water surface of every frame as OBJ / PLY meshes (``riverstudy.io.export``);
or method A's field (its HDF5 file) as VTK image data for ParaView (``field-vti``).

The input is any particle sequence ``riverstudy.io.formats`` reads (an H5Part file, or a folder
or pattern of per-frame .vtp / .ply files). ``--out`` is a folder for the per-frame kinds and
a ``.usd`` / ``.usda`` / ``.usdc`` file for ``points-usd``; per-frame folders are complete only
when the stage succeeds (written under a temporary name, then renamed).
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from riverstudy.io.atomic import atomic_folder, atomic_output, save_mesh
from riverstudy.io.export import KINDS, export_points_ply, export_points_usd, export_surfaces
from riverstudy.io.formats import open_sequence
from riverstudy.io.provenance import provenance_attrs
from riverstudy.stage import INPUT, OUTPUT_FOLDER, add_config_argument, load_stage_config
from riverstudy.viz.surface import surface_settings

log = logging.getLogger(__name__)

STAGE = "export"
USD_SUFFIXES = (".usd", ".usda", ".usdc")
FIELD_KIND = "field-vti"  # method A's field: not a particle sequence, so not one of export's KINDS


def configure(parser: argparse.ArgumentParser) -> None:
    add_config_argument(parser)
    parser.add_argument("--input", required=True, type=INPUT,
                        help="particle sequence: H5Part file, or folder/pattern of .vtp/.ply")
    parser.add_argument("--kind", required=True, choices=KINDS + (FIELD_KIND,), help="what to export")
    # a folder role: a per-frame export's output is a folder (replaced when the export succeeds)
    parser.add_argument("--out", required=True, type=OUTPUT_FOLDER, help="folder (per-frame kinds) or .usd file")
    parser.add_argument("--particle-radius", type=float, help="particle radius (m) of .vtp/.ply frames that lack it")
    parser.add_argument("--frame-rate", type=float, default=None, help="frames per second of .vtp/.ply frames")


def run(args: argparse.Namespace) -> None:
    config = load_stage_config(args)
    out = Path(args.out)
    if args.kind == FIELD_KIND:
        export_field_vti(args.input, out)
        return
    frame_rate = args.frame_rate or config["simulation"]["frame_rate"]
    with open_sequence(args.input, args.particle_radius, frame_rate,
                       config["simulation"]["rest_density"]) as reader:
        if args.kind == "points-usd":
            if out.suffix.lower() not in USD_SUFFIXES:
                raise ValueError(f"--out {out}: a USD point cache needs a {', '.join(USD_SUFFIXES)} file name")
            count = export_points_usd(reader, out, provenance_attrs(config, config["study"]["seed"], stage=STAGE,
                                                                    input=str(args.input)))
        else:
            # the folder appears under its name only when every frame is written
            with atomic_folder(out) as staging:
                if args.kind == "points-ply":
                    count = export_points_ply(reader, staging)
                else:
                    count = export_surfaces(reader, staging, args.kind.split("-")[1],
                                            surface_settings(config["render"], reader.particle_radius))
    log.info("export %s: %d frames of %s -> %s", args.kind, count, args.input, out)


def export_field_vti(field_file, out: Path) -> None:
    """Method A's field file as VTK image data: an export of its own (the optional rule
    ``export_field``), so method A's stage does not pay pyvista's import and the write."""
    from riverstudy.deform.field.sequence import field_image, read_field

    if out.suffix.lower() != ".vti":
        raise ValueError(f"--out {out}: the field as VTK image data needs a .vti file name")
    image = field_image(*read_field(field_file))
    with atomic_output(out) as tmp:
        save_mesh(image, tmp)
    log.info("export %s: method A's field on %s nodes of %s -> %s", FIELD_KIND, image.dimensions, field_file, out)
