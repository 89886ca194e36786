"""Method A: deform a stored particle sequence with a Laplace-smoothed terrain displacement field.

Correspondences come from the two terrain files (``method_a.correspondences`` pairs sampled
with the study seed) or from ``method_a.correspondence_file`` (CSV x0,y0,z0,x1,y1,z1; then
the terrain files are optional). Writes the deformed sequence, the field on its lattice
(HDF5; ``riverstudy export --kind field-vti`` makes VTK image data of it for ParaView; format in ``riverstudy.deform.field.sequence``) and a
diagnostics JSON (timings, clamped particles, volume change det(I + grad v) - 1). All outputs
appear together, only on success. With ``--correct`` every frame is corrected for
incompressibility before it is written (variant A+, in this process; see
``riverstudy.deform.stage``).
"""

from __future__ import annotations

import argparse
import json
import logging
import time

from riverstudy.deform import stage as deform_stage
from riverstudy.deform.field.sequence import (
    METHOD,
    FieldSettings,
    deform_sequence,
    field_diagnostics,
    load_terrains,
    write_field,
)
from riverstudy.io.atomic import atomic_outputs
from riverstudy.io.provenance import provenance_attrs
from riverstudy.stage import INPUT, OUTPUT, add_config_argument, load_stage_config

log = logging.getLogger(__name__)

STAGE = "deform-field"


def configure(parser: argparse.ArgumentParser) -> None:
    add_config_argument(parser)
    deform_stage.add_sequence_input(parser, "--reference", "stored high-resolution particle sequence")
    parser.add_argument("--base-terrain", type=INPUT, help="terrain HDF5 the reference was simulated on (T0)")
    parser.add_argument("--deformed-terrain", type=INPUT, help="deformed terrain HDF5 (T1)")
    deform_stage.add_sequence_output(parser, "deformed particle sequence", "--reference")
    parser.add_argument("--field", required=True, type=OUTPUT, help="the displacement field on its lattice (HDF5)")
    parser.add_argument("--diagnostics", required=True, type=OUTPUT,
                        help="diagnostics JSON (timings, clamping, volume change)")
    deform_stage.add_correct_argument(parser)


def run(args: argparse.Namespace) -> None:
    started = time.perf_counter()
    config = load_stage_config(args)
    settings = FieldSettings.from_config(config["method_a"], config["study"]["seed"])
    given = [path for path in (args.base_terrain, args.deformed_terrain) if path]
    if settings.correspondence_file is None and len(given) != 2:
        raise ValueError(
            "--base-terrain and --deformed-terrain are both required unless method_a.correspondence_file "
            "provides the correspondences"
        )
    terrains = load_terrains(given, settings)
    target = deform_stage.output_target(args, "--reference")
    provenance = provenance_attrs(
        config,
        settings.seed,
        stage=STAGE,
        method=deform_stage.written_method(METHOD, args.correct),
        reference_file=str(args.reference),
        base_terrain_file=str(args.base_terrain or ""),
        deformed_terrain_file=str(args.deformed_terrain or ""),
        correspondence_source=settings.correspondence_source,
    )
    with deform_stage.open_input(args, "--reference", config) as reference, \
            atomic_outputs(target.file, args.field, args.diagnostics) as temporaries, \
            target.staged(temporaries[0]) as out_tmp:
        _, field_tmp, diagnostics_tmp = temporaries
        with deform_stage.derived_writer(target, out_tmp, reference, provenance, "reference") as writer:
            front = deform_stage.correcting_writer(args, config, writer, args.deformed_terrain,
                                                   terrains[-1] if args.deformed_terrain else None)
            field_run = deform_sequence(reference, front or writer, terrains, settings,
                                        config["study"]["memory_budget_mb"])
            apply_seconds = deform_stage.method_seconds(field_run.timings["apply_s"], front)
            timings = dict(field_run.timings, apply_s=apply_seconds)

            write_field(field_tmp, field_run, provenance)
            timings["total_s"] = time.perf_counter() - started
            diagnostics = field_diagnostics(field_run, timings, settings, config, provenance)
            writer.set_attrs(method_a_diagnostics=json.dumps({k: diagnostics[k] for k in ("timings", "volume_change")}))
            if front:
                writer.set_attrs(timings=json.dumps(dict(timings, correction=front.timings)))
        deform_stage.write_method_diagnostics(diagnostics_tmp, diagnostics, front, config, METHOD, provenance,
                                              STAGE, args.out)
    log.info(
        "method A: %d frames, field %.2f s, apply %.2f s, %d clamped -> %s", len(field_run.clamped_per_frame),
        timings["field_build_s"], timings["apply_s"], sum(field_run.clamped_per_frame), args.out,
    )
