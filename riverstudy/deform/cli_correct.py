"""Incompressibility correction of a deformed particle sequence (variants A+ and B+).

Moves the particles of every frame of ``--input`` until no interior particle is denser than
the rest density (unilateral position-based density projection with the terrain of
``--terrain`` as a hard boundary, ``riverstudy.deform.correction``) and writes the same frames
and ids with corrected positions, the method's velocities and the SPH densities at the
corrected positions. Root attributes: the input's, plus this stage's provenance and
``method = <input method> + "+"`` (the input's own config/seed/... are kept as ``input_<key>``).
The diagnostics JSON holds timings, per-frame and overall compression before/after, the
Chamfer distance between the frames before and after, displacements, iterations and the
particles pushed out of the terrain.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import math
import time

import h5py
import numpy as np

from riverstudy.stage import StageError
from riverstudy.deform.correction_sequence import FrameCorrector, correct_sequence, summarize
from riverstudy.io.atomic import write_text_atomic
from riverstudy.io.particles import ParticleSequenceReader, ParticleSequenceWriter
from riverstudy.io.provenance import derived_attrs, provenance_attrs, provenance_json
from riverstudy.stage import add_config_argument, load_stage_config
from riverstudy.terrain.generate import load_terrain

log = logging.getLogger(__name__)

STAGE = "correct"


def configure(parser: argparse.ArgumentParser) -> None:
    add_config_argument(parser)
    parser.add_argument("--input", required=True, help="deformed particle sequence (H5Part), e.g. method A or B")
    parser.add_argument("--terrain", required=True, help="terrain file the input was deformed onto")
    parser.add_argument("--out", required=True, help="corrected particle sequence (H5Part)")
    parser.add_argument("--diagnostics", required=True, help="timings, compression before/after, shape change (JSON)")
    parser.add_argument("--method", help="method name of the input if its file has no 'method' attribute "
                                         "(e.g. a simulation); the output is <method>+")


def input_method(attrs: dict, path: str, override: str | None) -> str:
    method = override or attrs.get("method")
    if isinstance(method, bytes):
        method = method.decode()
    if not method or not isinstance(method, str):
        raise StageError(f"--input {path} has no 'method' root attribute (written by the deform stages); "
                         "pass --method NAME to name it")
    return method




def terrain_grid(path: str) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """The height-field grid stored in the terrain file (x, y, height), or None if absent."""
    with h5py.File(path, "r") as handle:
        if not all(name in handle for name in ("x", "y", "height")):
            return None
        return handle["x"][()], handle["y"][()], handle["height"][()]


def run(args: argparse.Namespace) -> None:
    start = time.perf_counter()
    config = load_stage_config(args)
    threads = args.threads or config["study"]["threads"]
    terrain = load_terrain(args.terrain)
    with ParticleSequenceReader(args.input) as reader:
        method = input_method(reader.attrs, args.input, args.method)
        corrected_method = f"{method}+"
        corrector = FrameCorrector.for_terrain(config, terrain, reader.particle_radius, terrain_grid(args.terrain),
                                               workers=threads)
        setup_seconds = time.perf_counter() - start
        inputs = {"input": args.input, "terrain": args.terrain}
        provenance = provenance_attrs(config, config["study"]["seed"], stage=STAGE, method=corrected_method,
                                      inputs=inputs)
        with ParticleSequenceWriter(args.out, derived_attrs(reader.attrs, provenance, "input"), reader.particle_radius,
                                    reader.frame_rate) as writer:
            frames_start = time.perf_counter()
            reports = correct_sequence(reader, writer, corrector)
            timings = {"setup_s": setup_seconds, "frames_s": time.perf_counter() - frames_start,
                       "iterate_s": float(sum(row["seconds"] for row in reports))}
            timings["correct_s"] = time.perf_counter() - start
            writer.set_attrs(timings=json.dumps(timings))
        frames = len(reader)
    summary = summarize(reports)
    log.info("%s: %d frames, mean interior compression %.4g -> %.4g, %d iterations in total, %.2f s -> %s",
             corrected_method, frames, summary.get("mean", {}).get("before_compression_mean", float("nan")),
             summary.get("mean", {}).get("after_compression_mean", float("nan")),
             summary.get("total", {}).get("iterations", 0), timings["correct_s"], args.out)
    diagnostics = {
        "stage": STAGE,
        "method": corrected_method,
        "input_method": method,
        "correction": config["correction"],
        "settings": dataclasses.asdict(corrector.settings),  # as used (tolerance resolved)
        "particle_radius": corrector.particle_radius,
        "boundary_samples": int(len(corrector.boundary.positions)),
        "timings": timings,
        "overall": summary,
        "frames": reports,
        "provenance": provenance_json(provenance),
    }
    write_text_atomic(args.diagnostics, json.dumps(_finite(diagnostics), indent=2, sort_keys=True) + "\n")


def _finite(value):
    """Plain JSON: numpy scalars to Python, NaN/inf to null."""
    if isinstance(value, dict):
        return {key: _finite(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(item) for item in value]
    if hasattr(value, "item") and not isinstance(value, (str, bytes)):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value
