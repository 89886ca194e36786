"""Incompressibility correction of a deformed particle sequence (variants A+ and B+).

Moves the particles of every frame of ``--input`` until no interior particle is denser than
the rest density (unilateral position-based density projection with the terrain of
``--terrain`` as a hard boundary, ``riverstudy.deform.correction.method``) and writes the same frames
and ids with corrected positions, the method's velocities and the SPH densities at the
corrected positions. Root attributes: the input's, plus this stage's provenance and
``method = <input method> + "+"`` (the input's own config/seed/... are kept as ``input_<key>``).
The diagnostics JSON holds timings (``correct_s``: the correction's own work, setup and frames;
``stage_s``: the whole stage after start-up), per-frame and overall compression before/after,
how far particles moved, iterations and the particles pushed out of the terrain. The method
stages correct in their own process with ``--correct`` (A+ and B+ of the study) and write the
same diagnostics; the workflow corrects method C's stored output with this stage (C+), passing C's
diagnostics with ``--method-diagnostics`` so that C+'s diagnostics hold them as the in-process
variants' do.
"""

from __future__ import annotations

import argparse
import json
import logging
import time

from riverstudy.deform import stage as deform_stage
from riverstudy.deform.correction.sequence import FrameCorrector, correct_sequence, write_correction_diagnostics
from riverstudy.io.atomic import atomic_outputs
from riverstudy.io.json_files import read_json_object
from riverstudy.io.provenance import provenance_attrs
from riverstudy.stage import INPUT, OUTPUT, StageError, add_config_argument, load_stage_config

log = logging.getLogger(__name__)

STAGE = "correct"


def configure(parser: argparse.ArgumentParser) -> None:
    add_config_argument(parser)
    deform_stage.add_sequence_input(parser, "--input", "deformed particle sequence, e.g. method A or B")
    parser.add_argument("--terrain", required=True, type=INPUT, help="terrain file the input was deformed onto")
    deform_stage.add_sequence_output(parser, "corrected particle sequence", "--input")
    parser.add_argument("--diagnostics", required=True, type=OUTPUT, help="timings, compression before/after, shape change (JSON)")
    parser.add_argument("--method", help="method name of the input if its file has no 'method' attribute "
                                         "(a simulation, or per-frame files); the output is <method>+")
    parser.add_argument("--method-diagnostics", type=INPUT,
                        help="the input method's diagnostics JSON, kept under 'method_diagnostics' in this "
                             "stage's diagnostics (as the method stages' --correct keeps them)")


def input_method(attrs: dict, path: str, override: str | None) -> str:
    method = override or attrs.get("method")
    if isinstance(method, bytes):
        method = method.decode()
    if not method or not isinstance(method, str):
        raise StageError(f"--input {path} has no 'method' root attribute (written by the deform stages); "
                         "pass --method NAME to name it")
    return method


def run(args: argparse.Namespace) -> None:
    start = time.perf_counter()
    config = load_stage_config(args)
    input_diagnostics = (read_json_object(args.method_diagnostics, "--method-diagnostics")
                         if args.method_diagnostics else None)
    out = deform_stage.output_target(args, "--input")
    with deform_stage.open_input(args, "--input", config) as reader, \
            atomic_outputs(out.file, args.diagnostics) as (file_tmp, diagnostics_tmp), out.staged(file_tmp) as out_tmp:
        method = input_method(reader.attrs, args.input, args.method)
        corrected_method = f"{method}+"
        corrector = FrameCorrector.for_terrain_file(config, args.terrain, reader.particle_radius)
        inputs = {"input": args.input, "terrain": args.terrain}
        provenance = provenance_attrs(config, config["study"]["seed"], stage=STAGE, method=corrected_method,
                                      inputs=inputs)
        with deform_stage.derived_writer(out, out_tmp, reader, provenance, "input") as writer:
            front = correct_sequence(reader, writer, corrector)
            timings = dict(front.timings, stage_s=time.perf_counter() - start)
            writer.set_attrs(timings=json.dumps(timings))
        write_correction_diagnostics(diagnostics_tmp, front, config, corrected_method, method, provenance, STAGE,
                                     input_diagnostics, args.out, timings)
