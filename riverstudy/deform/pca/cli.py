"""Method B: deform a stored high-res reference to fit a low-res target simulated on the new terrain.

Groups both sets along the flow (straight-line distance from the emitter, or channel arc length
with ``--variant flow``), fits per-group PCA transforms (paper equation 2), blends them and
writes the deformed sequence, a per-group table (CSV) and diagnostics (JSON: timings,
degenerate cases, provenance). The target simulation time is measured by the workflow.

With ``--correct`` every frame is corrected for incompressibility before it is written
(``riverstudy.deform.correction``; variant B+), in this process: the output is the corrected
sequence, the diagnostics are the correction's (as the ``correct`` stage writes them) with the
method's own under ``method_diagnostics`` (``riverstudy.deform.stage``).
"""

from __future__ import annotations

import argparse
import json
import logging
import time

from riverstudy.budget import check_memory
from riverstudy.deform import stage as deform_stage
from riverstudy.deform.pca.method import PcaSettings
from riverstudy.deform.pca.sequence import (
    VARIANTS,
    Correspondence,
    apply_sequence,
    degenerate_reports,
    fit_sequence,
    groups_columns,
)
from riverstudy.io.atomic import atomic_outputs
from riverstudy.io.provenance import provenance_attrs, provenance_header, provenance_json
from riverstudy.io.tables import write_csv
from riverstudy.stage import INPUT, OUTPUT, add_config_argument, load_stage_config
from riverstudy.terrain.generate import load_terrain

log = logging.getLogger(__name__)

STAGE = "deform-pca"
# per group and fit: sums, transforms, blend tables, the groups table's row and the det(S) of the JSON
GROUP_BYTES = 4096


def configure(parser: argparse.ArgumentParser) -> None:
    add_config_argument(parser)
    deform_stage.add_sequence_input(parser, "--reference", "high-res particle sequence on the base terrain")
    deform_stage.add_sequence_input(parser, "--target", "low-res particle sequence on the deformed terrain")
    parser.add_argument("--base-terrain", required=True, type=INPUT, help="terrain file the reference was simulated on")
    parser.add_argument("--deformed-terrain", required=True, type=INPUT, help="terrain file the target was simulated on")
    parser.add_argument("--variant", choices=sorted(VARIANTS), default="standard",
                        help="standard: group by distance from the emitter (B); flow: by channel arc length (B-flow)")
    deform_stage.add_sequence_output(parser, "deformed particle sequence", "--reference")
    parser.add_argument("--groups", required=True, type=OUTPUT, help="per-group table (CSV)")
    parser.add_argument("--diagnostics", required=True, type=OUTPUT,
                        help="timings, degenerate cases, provenance (JSON)")
    deform_stage.add_correct_argument(parser)


def run(args: argparse.Namespace) -> None:
    config = load_stage_config(args)
    settings = PcaSettings.from_config(config["method_b"])
    method = VARIANTS[args.variant]
    written = deform_stage.written_method(method, args.correct)
    start = time.perf_counter()
    base, deformed = load_terrain(args.base_terrain), load_terrain(args.deformed_terrain)
    ref_corr = Correspondence.for_terrain(args.variant, base)
    tgt_corr = Correspondence.for_terrain(args.variant, deformed)
    inputs = {"reference": args.reference, "target": args.target,
              "base_terrain": args.base_terrain, "deformed_terrain": args.deformed_terrain}
    seed = config["study"]["seed"]
    out = deform_stage.output_target(args, "--reference")
    with deform_stage.open_input(args, "--reference", config) as reference, \
            deform_stage.open_input(args, "--target", config) as target, \
            atomic_outputs(out.file, args.groups, args.diagnostics) as (file_tmp, groups_tmp, diagnostics_tmp), \
            out.staged(file_tmp) as out_tmp:
        fits = len(reference) if settings.grouping == "per_frame" else 1
        check_memory(f"method B's {fits} fit(s) of {settings.groups} groups", fits * settings.groups * GROUP_BYTES,
                     config, "method_b.groups" + (" (and the frames: per_frame grouping)" if fits > 1 else ""))
        fitted = fit_sequence(reference, target, ref_corr, tgt_corr, settings)
        fit_seconds = time.perf_counter() - start
        log.info("%s fit: %d fit(s) of %d groups in %.2f s", method, len(fitted.fits), settings.groups, fit_seconds)
        table = groups_columns(fitted)
        provenance = provenance_attrs(config, seed, stage=STAGE, method=written, variant=args.variant,
                                      inputs=inputs)
        with deform_stage.derived_writer(out, out_tmp, reference, provenance, "reference") as writer:
            front = deform_stage.correcting_writer(args, config, writer, args.deformed_terrain, deformed)
            apply_start = time.perf_counter()
            apply_sequence(reference, front or writer, ref_corr, fitted)
            apply_seconds = deform_stage.method_seconds(time.perf_counter() - apply_start, front)
            timings = {"fit_s": fit_seconds, "apply_s": apply_seconds,
                       "total_s": time.perf_counter() - start}
            if front:
                timings["correction"] = front.timings
            writer.set_attrs(timings=json.dumps(timings))
        frames = {"reference": len(reference), "target": len(target)}
        radii = {"reference": reference.particle_radius, "target": target.particle_radius}
        log.info("%s applied to %d frames in %.2f s -> %s", method, frames["reference"], apply_seconds, args.out)

        header = provenance_header(config, seed, stage=STAGE, method=written, variant=args.variant)
        write_csv(groups_tmp, table, header)
        diagnostics = {
            "stage": STAGE,
            "method": method,
            "variant": args.variant,
            "method_b": config["method_b"],
            "timings": timings,
            "frames": frames,
            "particle_radius": radii,
            "particles": {"reference": fitted.ref_particles, "target": fitted.tgt_particles},
            "fits": len(fitted.fits),
            "det_S": {str(frame): fit.det_s.tolist() for frame, fit in zip(fitted.frame_labels, fitted.fits)},
            "degenerate": degenerate_reports(fitted),
            "provenance": provenance_json(provenance),
        }
        deform_stage.write_method_diagnostics(diagnostics_tmp, diagnostics, front, config, method, provenance,
                                              STAGE, args.out)
