"""Method C: carry a stored high-res reference onto a low-res target simulated on the new terrain.

Per frame, an optimal transport plan between the two sets' volumes moves the reference's water to
where the target's is, smoothed by method A's Laplace lattice; velocities are the target's large
scales plus the reference's small scales (``riverstudy.deform.transfer.method``). Writes the
carried sequence and a diagnostics JSON (timings, bins and plan per frame, volume change of the
map, provenance); the target simulation's time is measured by the workflow. With ``--correct``
every frame is corrected for incompressibility before it is written (variant C+, in this
process; ``riverstudy.deform.stage``).
"""

from __future__ import annotations

import argparse
import json
import logging
import time

from riverstudy.deform import stage as deform_stage
from riverstudy.deform.transfer.method import TransferSettings
from riverstudy.deform.transfer.sequence import METHOD, transfer_diagnostics, transfer_sequence
from riverstudy.io.atomic import atomic_outputs
from riverstudy.io.provenance import provenance_attrs, provenance_json
from riverstudy.stage import INPUT, OUTPUT, add_config_argument, load_stage_config

log = logging.getLogger(__name__)

STAGE = "deform-transfer"


def configure(parser: argparse.ArgumentParser) -> None:
    add_config_argument(parser)
    deform_stage.add_sequence_input(parser, "--reference", "high-res particle sequence on the base terrain")
    deform_stage.add_sequence_input(parser, "--target",
                                    "low-res particle sequence on the deformed terrain, as many frames")
    parser.add_argument("--deformed-terrain", type=INPUT,
                        help="terrain file the target was simulated on (needed by --correct)")
    deform_stage.add_sequence_output(parser, "carried particle sequence", "--reference")
    parser.add_argument("--diagnostics", required=True, type=OUTPUT,
                        help="timings, bins and plans per frame, volume change, provenance (JSON)")
    deform_stage.add_correct_argument(parser)


def run(args: argparse.Namespace) -> None:
    config = load_stage_config(args)
    settings = TransferSettings.from_config(config["method_c"], config["method_a"])
    written = deform_stage.written_method(METHOD, args.correct)
    start = time.perf_counter()
    seed = config["study"]["seed"]
    inputs = {"reference": args.reference, "target": args.target, "deformed_terrain": args.deformed_terrain or ""}
    provenance = provenance_attrs(config, seed, stage=STAGE, method=written, inputs=inputs)
    out = deform_stage.output_target(args, "--reference")
    with deform_stage.open_input(args, "--reference", config) as reference, \
            deform_stage.open_input(args, "--target", config) as target, \
            atomic_outputs(out.file, args.diagnostics) as (file_tmp, diagnostics_tmp), out.staged(file_tmp) as out_tmp:
        with deform_stage.derived_writer(out, out_tmp, reference, provenance, "reference") as writer:
            front = deform_stage.correcting_writer(args, config, writer, args.deformed_terrain, None)
            transfer_run = transfer_sequence(reference, target, front or writer, settings,
                                             config["study"]["memory_budget_mb"])
            timings = dict(transfer_run.timings,
                           apply_s=deform_stage.method_seconds(transfer_run.timings["apply_s"], front),
                           total_s=time.perf_counter() - start)
            if front:
                timings["correction"] = front.timings
            writer.set_attrs(timings=json.dumps(timings))
        diagnostics = dict(transfer_diagnostics(transfer_run, timings, settings), stage=STAGE,
                           method_c=config["method_c"],
                           particle_radius={"reference": reference.particle_radius, "target": target.particle_radius},
                           provenance=provenance_json(provenance))
        deform_stage.write_method_diagnostics(diagnostics_tmp, diagnostics, front, config, METHOD, provenance,
                                              STAGE, args.out)
    log.info("method C: %d frames, transport %.2f s, apply %.2f s -> %s", len(transfer_run.frames),
             timings["transport_s"], timings["apply_s"], args.out)
