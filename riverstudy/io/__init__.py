"""File formats: particle sequences (H5Part), tables (CSV, Markdown, LaTeX), atomic writes, provenance.

The names below are imported on first use: the light modules (``paths``, ``atomic``) are read by
the config loader and every stage's start-up, which must not pay for h5py.
"""

import importlib

_NAMES = {
    "atomic_output": "riverstudy.io.atomic",
    "Frame": "riverstudy.io.particles",
    "ParticleFileError": "riverstudy.io.particles",
    "ParticleSequenceReader": "riverstudy.io.particles",
    "ParticleSequenceWriter": "riverstudy.io.particles",
    "read_sequence": "riverstudy.io.particles",
    "provenance_attrs": "riverstudy.io.provenance",
}

__all__ = sorted(_NAMES)


def __getattr__(name):
    if name in _NAMES:
        return getattr(importlib.import_module(_NAMES[name]), name)
    raise AttributeError(f"module 'riverstudy.io' has no attribute {name!r}")
