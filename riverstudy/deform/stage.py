"""What the deform stages share: their particle inputs and the deformed sequence's writer (H5Part,
or per-frame .vtp / .ply files: ``riverstudy.io.formats``) and, for the method stages,
``--correct`` (variants A+ / B+ corrected in the method's own process) and the diagnostics file.

The correction is imported only when ``--correct`` is given: a method run without it must
not pay for importing it.
"""

from __future__ import annotations

import argparse
import json
import os

from riverstudy.io.atomic import write_text_atomic
from riverstudy.io.formats import SequenceTarget, is_h5part_name, is_pattern, open_sequence
from riverstudy.io.particles import ParticleSequenceReader, ParticleSequenceWriter
from riverstudy.io.provenance import derived_attrs
from riverstudy.stage import INPUT, PathRole

SEQUENCE_FORMS = "H5Part file, or folder / pattern of per-frame .vtp / .ply files"
SEQUENCE_INPUTS = ("--reference", "--target", "--input")


class SequenceOutputRole(PathRole):
    """``--out`` of a stage writing a particle sequence: ``check_stage_paths`` checks it as an output
    file, but for a pattern or an existing folder not named as an H5Part file (per-frame files, which
    a run replaces), checked by ``output_target`` instead."""

    def paths_of(self, value: str) -> list[str]:
        per_frame = is_pattern(value) or (os.path.isdir(value) and not is_h5part_name(value))
        return [] if per_frame else super().paths_of(value)


OUTPUT_SEQUENCE = SequenceOutputRole("output")


def add_sequence_input(parser: argparse.ArgumentParser, option: str, what: str) -> None:
    """A particle sequence input ``option`` in any format ``open_sequence`` reads, and
    ``<option>-radius`` for per-frame files that do not record their particle radius."""
    parser.add_argument(option, required=True, type=INPUT, help=f"{what} ({SEQUENCE_FORMS})")
    parser.add_argument(f"{option}-radius", type=float,
                        help=f"particle radius (m) of {option}'s per-frame files if they do not record it")


def open_input(args: argparse.Namespace, option: str, config: dict):
    """The reader of the sequence input ``option`` (``add_sequence_input``); per-frame files without
    times are at the config's ``simulation.frame_rate``, without densities at its rest density."""
    dest = _dest(option)
    return open_sequence(getattr(args, dest), getattr(args, f"{dest}_radius"), config["simulation"]["frame_rate"],
                         config["simulation"]["rest_density"])


def add_sequence_output(parser: argparse.ArgumentParser, what: str, like: str) -> None:
    """``--out``, a particle sequence in the format its name gives (``SequenceTarget.of``)."""
    parser.add_argument("--out", required=True, type=OUTPUT_SEQUENCE,
                        help=f"{what}: an H5Part file (.h5), a pattern of per-frame files (out/frame_*.ply, "
                             f"out/frame_*.vtp), or another name, written in the format of {like} (a folder "
                             "for per-frame files)")


def output_target(args: argparse.Namespace, like: str) -> SequenceTarget:
    """Where and how ``--out`` is written (a folder: in the format of the input ``like``, an option),
    refused before any work if it cannot be (``SequenceTarget.check``)."""
    target = SequenceTarget.of(args.out, like=getattr(args, _dest(like)))
    target.check("--out", [getattr(args, _dest(option)) for option in SEQUENCE_INPUTS
                           if getattr(args, _dest(option), None)])
    return target


def _dest(option: str) -> str:
    return option.lstrip("-").replace("-", "_")


def derived_writer(target: SequenceTarget, path, source: ParticleSequenceReader, provenance: dict,
                   role: str) -> ParticleSequenceWriter:
    """The output sequence made from ``source``, written as ``target`` at ``path`` (its temporary):
    its particle radius and frame rate, this stage's provenance, and the source's own provenance
    kept as ``<role>_<key>`` attributes (H5Part only; per-frame files have no place for them)."""
    return target.writer(path, source.particle_radius, source.frame_rate,
                         derived_attrs(source.attrs, provenance, role))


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
