"""Provenance: what every result file records (config, seed, package versions, the code it came
from, the machine it ran on) and the digest of the package code each workflow stage runs (its
rules' rerun trigger)."""

from __future__ import annotations

import ast
import datetime as _dt
import hashlib
import json
import platform
from functools import lru_cache
from importlib import metadata
from pathlib import Path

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


@lru_cache(maxsize=1)
def cpu_model() -> str:
    """The processor's model name (timings differ between machines: Intel and AMD alike)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"


def provenance_attrs(config: dict | None, seed: int | None, **extra) -> dict[str, str | int | float]:
    """Flat attributes for HDF5 roots and CSV side files.

    The config is stored as YAML text so a result can be re-run from its own file.
    """
    attrs: dict[str, str | int | float] = {
        "config": yaml.safe_dump(config or {}, sort_keys=True),
        "seed": -1 if seed is None else int(seed),
        "versions": json.dumps(package_versions(), sort_keys=True),
        "code": package_code_digest(),
        "machine": cpu_model(),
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


# ------------------------------------------------------------------------ code digests
PACKAGE = "riverstudy"
ENTRY_MODULE = "riverstudy.cli"  # the console script every stage runs through
DIGEST_LENGTH = 16


def short_digest(data: bytes, length: int = DIGEST_LENGTH) -> str:
    """A short sha256 hex digest (config sections and code, for Snakemake's ``params`` trigger)."""
    return hashlib.sha256(data).hexdigest()[:length]


def package_root() -> Path:
    """The folder holding the imported ``riverstudy`` package (the code the stages run)."""
    return Path(__file__).resolve().parents[2]


def module_file(module: str, root: Path) -> Path | None:
    """``riverstudy.sph.cli`` -> ``root/riverstudy/sph/cli.py`` (a package: its ``__init__.py``)."""
    base = Path(root).joinpath(*module.split("."))
    for path in (base / "__init__.py", base.with_suffix(".py")):
        if path.is_file():
            return path
    return None


@lru_cache(maxsize=None)
def _imports(source: bytes, module: str, is_package: bool) -> frozenset[str]:
    """Every name ``source`` imports anywhere (module level or inside functions) from the package.

    ``from a import b`` gives ``a`` and ``a.b`` (``b`` may be a submodule); the caller keeps
    the names that are modules. Relative imports are resolved against ``module``.
    """
    found = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                package = module.split(".")[: None if is_package else -1]
                package = package[: len(package) - (node.level - 1)]
                base = ".".join(package + ([node.module] if node.module else []))
            found.add(base)
            found.update(f"{base}.{alias.name}" for alias in node.names)
    return frozenset(name for name in found if name == PACKAGE or name.startswith(PACKAGE + "."))


def code_closure(modules, root: Path | str | None = None) -> list[Path]:
    """The package files that importing ``modules`` runs, sorted: the modules, every package
    module they import (transitively, also inside functions), and the ``__init__.py`` of every
    package on the way. Imports by computed name (``importlib``) are not followed."""
    root = Path(root) if root is not None else package_root()
    for module in modules:
        if module_file(module, root) is None:
            raise ValueError(f"module {module!r} not found under {root}")
    files, seen, todo = set(), set(), list(modules)
    while todo:
        module = todo.pop()
        if module in seen:
            continue
        seen.add(module)
        path = module_file(module, root)
        if path is None:  # a name imported from a module, not a module
            continue
        files.add(path)
        parts = module.split(".")
        todo.extend(".".join(parts[:end]) for end in range(1, len(parts)))
        todo.extend(_imports(path.read_bytes(), module, path.name == "__init__.py"))
    return sorted(files)


def code_digest(modules, root: Path | str | None = None) -> str:
    """Digest of the code ``modules`` run: the closure's paths (relative to ``root``) and contents."""
    root = Path(root) if root is not None else package_root()
    return files_digest(code_closure(modules, root), root)


def files_digest(paths, root: Path) -> str:
    """Digest of files: their paths relative to ``root`` and their contents, in the order given."""
    return short_digest(b"".join(path.relative_to(root).as_posix().encode() + b"\0" + path.read_bytes() + b"\0"
                                 for path in paths))


@lru_cache(maxsize=1)
def package_code_digest() -> str:
    """Digest of every module of the package (recorded in each result file: the code it came from)."""
    root = package_root()
    return files_digest(sorted((root / PACKAGE).rglob("*.py")), root)


def stage_modules(stage: str) -> list[str]:
    """The modules ``riverstudy <stage>`` runs: the command's entry module and the stage's (``cli.STAGES``)."""
    from riverstudy.cli import STAGES

    modules = {name: module for name, module, _ in STAGES}
    if stage not in modules:
        raise ValueError(f"unknown stage {stage!r}; allowed: {', '.join(modules)}")
    return [ENTRY_MODULE, modules[stage]]


def stage_code_digest(stage: str, root: Path | str | None = None) -> str:
    """Digest of the package code ``riverstudy <stage>`` runs: a rule's ``params`` entry, so that
    Snakemake re-runs exactly the stages a code change touches (and what depends on them)."""
    return code_digest(stage_modules(stage), root)
