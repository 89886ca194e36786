"""What the deform stages share: the deformed sequence's writer and, for the method stages,
``--correct`` (variants A+ / B+ corrected in the method's own process) and the diagnostics file.

The correction is imported only when ``--correct`` is given: a method run without it must
not pay for importing it.
"""

from __future__ import annotations

import argparse
import json

from riverstudy.io.atomic import write_text_atomic
from riverstudy.io.particles import ParticleSequenceReader, ParticleSequenceWriter
from riverstudy.io.provenance import derived_attrs


def derived_writer(path, source: ParticleSequenceReader, provenance: dict, role: str) -> ParticleSequenceWriter:
    """The output sequence made from ``source``: its particle radius and frame rate, this stage's
    provenance, and the source's own provenance kept as ``<role>_<key>`` attributes."""
    return ParticleSequenceWriter(path, derived_attrs(source.attrs, provenance, role), source.particle_radius,
                                  source.frame_rate)


def add_correct_argument(parser: argparse.ArgumentParser) -> None:
    """``--correct`` of the method stages."""
    parser.add_argument("--correct", action="store_true",
                        help="correct every frame for incompressibility before it is written, in this process "
                             "(variants A+ / B+; terrain: the deformed one); the diagnostics are then the "
                             "correction's, with the method's under 'method_diagnostics'")


def written_method(method: str, correct: bool) -> str:
    """The method name a stage's outputs carry: ``A``, or ``A+`` when corrected."""
    return f"{method}+" if correct else method


def correcting_writer(args: argparse.Namespace, config: dict, writer: ParticleSequenceWriter, terrain_path,
                      terrain):
    """The correction in front of ``writer`` if the stage runs with ``--correct``, else None."""
    if not args.correct:
        return None
    from riverstudy.deform.correction.sequence import CorrectingWriter

    return CorrectingWriter.for_terrain_file(config, writer, terrain_path, terrain)


def method_seconds(streamed_seconds: float, front) -> float:
    """The method's own part of streaming the frames into ``front or writer``: the front's time
    correcting the frames is the correction's."""
    return streamed_seconds - (front.seconds if front else 0.0)


def write_method_diagnostics(path, diagnostics: dict, front, config: dict, method: str, provenance: dict,
                             stage: str, out) -> None:
    """The method stage's diagnostics JSON: the method's own ``diagnostics``, or with ``--correct``
    (``front`` given) the correction's, with the method's under ``method_diagnostics``."""
    if front is None:
        write_text_atomic(path, json.dumps(diagnostics, indent=2, sort_keys=True, default=_plain) + "\n")
        return
    from riverstudy.deform.correction.sequence import write_correction_diagnostics

    write_correction_diagnostics(path, front, config, written_method(method, True), method, provenance, stage,
                                 diagnostics, out)


def _plain(value):
    """JSON for numpy scalars."""
    if hasattr(value, "item"):
        return value.item()
    if hasattr(value, "tolist"):
        return value.tolist()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")
