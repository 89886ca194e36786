"""Provenance recorded in every result file: config, seed, package versions."""

from __future__ import annotations

import datetime as _dt
import json
import platform
from importlib import metadata

import yaml

PACKAGES = ("riverstudy", "numpy", "scipy", "numba", "pandas", "h5py", "pyvista", "snakemake")


def package_versions() -> dict[str, str]:
    versions = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = "not installed"
    return versions


def provenance_attrs(config: dict | None, seed: int | None, **extra) -> dict[str, str | int | float]:
    """Flat attributes for HDF5 roots and CSV side files.

    The config is stored as YAML text so a result can be re-run from its own file.
    """
    attrs: dict[str, str | int | float] = {
        "config": yaml.safe_dump(config or {}, sort_keys=True),
        "seed": -1 if seed is None else int(seed),
        "versions": json.dumps(package_versions(), sort_keys=True),
        "created": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
    }
    for key, value in extra.items():
        attrs[key] = value if isinstance(value, (int, float, str)) else json.dumps(value)
    return attrs


JSON_ENCODED_KEYS = ("versions", "inputs")  # provenance_attrs values that are JSON text


def provenance_json(attrs: dict) -> dict:
    """``provenance_attrs`` as an object for a JSON diagnostics file: JSON-text values decoded,
    the config left out (the result file it describes holds it)."""
    return {key: (json.loads(value) if key in JSON_ENCODED_KEYS else value)
            for key, value in attrs.items() if key != "config"}


def provenance_header(config: dict | None, seed: int | None, **extra) -> str:
    """Comment lines (``# key: value``) for text outputs such as CSV tables."""
    attrs = provenance_attrs(config, seed, **extra)
    attrs.pop("config")
    lines = [f"# {key}: {value}" for key, value in attrs.items()]
    return "\n".join(lines) + "\n"


# Root attributes that describe how a file was made: a derived file keeps its source's
# under a prefix (``reference_config``, ``input_seed``, ...) and adds its own.
PROVENANCE_KEYS = ("config", "seed", "versions", "created", "stage", "method", "inputs", "timings")
WRITER_KEYS = ("particle_radius", "frame_rate", "n_frames")  # the sequence writer sets these itself


def derived_attrs(source_attrs: dict, provenance: dict, prefix: str) -> dict:
    """Root attributes of a file derived from another: the source's, its provenance renamed."""
    attrs = {}
    for key, value in source_attrs.items():
        if key in WRITER_KEYS:
            continue
        attrs[f"{prefix}_{key}" if key in PROVENANCE_KEYS else key] = value
    attrs.update(provenance)
    return attrs
