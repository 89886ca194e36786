"""Convert a particle sequence between H5Part and per-frame .vtp / .ply files.

The method stages read and write per-frame caches themselves; this converts between the
formats (``--out seq.h5``), e.g. a result back in the format a cache came in (``--like <the
original cache>``), or in the ``--format`` given. ``riverstudy.io.formats`` says which attributes are read and
written; frames without a particle radius or time need ``--particle-radius`` / ``--frame-rate``.
"""

from __future__ import annotations

import argparse
import logging

from riverstudy.io.atomic import atomic_outputs
from riverstudy.io.formats import FRAME_WRITERS, SequenceTarget, format_of, open_sequence
from riverstudy.io.provenance import provenance_attrs
from riverstudy.stage import INPUT, OUTPUT_FOLDER, add_config_argument, load_stage_config

log = logging.getLogger(__name__)

STAGE = "convert"
FORMATS = ("h5part",) + tuple(FRAME_WRITERS)


def configure(parser: argparse.ArgumentParser) -> None:
    add_config_argument(parser)
    parser.add_argument("--input", required=True, type=INPUT,
                        help="H5Part file, or folder/pattern of per-frame .vtp/.ply files")
    # a folder role: the output is an H5Part file or a folder of frames (replaced when all are written)
    parser.add_argument("--out", required=True, type=OUTPUT_FOLDER,
                        help="H5Part file (.h5), folder of per-frame files, or pattern (out/frame_*.ply)")
    target = parser.add_mutually_exclusive_group()
    target.add_argument("--format", choices=FORMATS, help="output format (default: from --out: .h5 is h5part)")
    target.add_argument("--like", type=INPUT, help="write in the format of this sequence (e.g. the cache a result came from)")
    parser.add_argument("--particle-radius", type=float, help="particle radius (m) of frames that do not record it")
    parser.add_argument("--frame-rate", type=float, help="frames per second of frames without times "
                                                          "(default: simulation.frame_rate)")


def output_target(args: argparse.Namespace) -> SequenceTarget:
    file_format = format_of(args.like) if args.like else args.format
    return SequenceTarget.of(args.out, file_format=file_format,
                             hint=f"; give --format ({', '.join(FORMATS)}) or --like for a folder of frames")


def run(args: argparse.Namespace) -> None:
    config = load_stage_config(args)
    target = output_target(args)
    frame_rate = args.frame_rate or config["simulation"]["frame_rate"]
    with open_sequence(args.input, args.particle_radius, frame_rate, config["simulation"]["rest_density"]) as reader:
        attrs = provenance_attrs(config, config["study"]["seed"], stage=STAGE, input=str(args.input))
        with atomic_outputs(target.file) as (file_tmp,), target.staged(file_tmp) as staging, \
                target.writer(staging, reader.particle_radius, reader.frame_rate, attrs) as writer:
            for frame in reader:
                writer.write(frame)
        log.info("convert: %d frames of %s -> %s (%s)", len(reader), args.input, target.path, target.format)
