"""File formats: particle sequences (H5Part), tables (CSV, Markdown, LaTeX), atomic writes, provenance."""

from riverstudy.io.atomic import atomic_output
from riverstudy.io.particles import (
    Frame,
    ParticleFileError,
    ParticleSequenceReader,
    ParticleSequenceWriter,
    read_sequence,
)
from riverstudy.io.provenance import provenance_attrs

__all__ = [
    "Frame",
    "ParticleFileError",
    "ParticleSequenceReader",
    "ParticleSequenceWriter",
    "atomic_output",
    "provenance_attrs",
    "read_sequence",
]
