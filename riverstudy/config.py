"""Study configuration: load YAML, validate against the JSON schema, fill defaults.

The same schema (``workflows/schemas/config.schema.yaml``) serves the Snakefile and the
``riverstudy`` CLI, so a stage run by hand accepts exactly what the workflow accepts. The
package ships it as ``riverstudy/schemas/config.schema.yaml`` (in the source tree a symlink
to the workflow's file, in a wheel a copy), so an installed package, editable or not, loads
configs.
Every error names the key, the offending value (a short prefix of it) and what is allowed,
and is raised before any compute. Every number must be finite (YAML's ``.inf`` and ``.nan`` are
numbers to JSON schema) unless its schema says ``allowNonFinite: true``; a config that expands to
more than ``MAX_CONFIG_NODES`` values (YAML aliases nested into a "billion laughs") is refused
before anything walks it.
"""

from __future__ import annotations

import copy
import math
import os
import re
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import Any

import jsonschema
import yaml

from riverstudy.io.paths import missing_reason

SCHEMA_RESOURCE = ("riverstudy.schemas", "config.schema.yaml")


class ConfigError(ValueError):
    """A study config is malformed or violates the schema."""


MAX_CONFIG_NODES = 100_000  # values (mappings, lists, scalars) of a config, aliases expanded
QUOTE_LENGTH = 80  # characters of a value an error message quotes


def quote(value: Any, limit: int = QUOTE_LENGTH) -> str:
    """``repr(value)`` cut to ``limit`` characters (a message must not repeat a huge value)."""
    if isinstance(value, (dict, list)) and _expanded_size(value, limit) > limit:
        return f"<a {type(value).__name__} of more than {limit} values>"
    text = repr(value)
    return text if len(text) <= limit else f"{text[:limit]}... ({len(text)} characters)"


def _expanded_size(value: Any, limit: int) -> int:
    """How many values ``value`` holds with shared parts (YAML aliases) counted each time they
    appear, counted only up to just past ``limit`` (in time proportional to the distinct parts)."""
    sizes: dict[int, int] = {}

    def size(item: Any) -> int:
        if not isinstance(item, (dict, list)):
            return 1
        key = id(item)
        if key not in sizes:
            sizes[key] = limit + 1  # a cycle counts as too large
            children = item.values() if isinstance(item, dict) else item
            total = 1
            for child in children:
                total += size(child)
                if total > limit:
                    break
            sizes[key] = min(total, limit + 1)
        return sizes[key]

    return size(value)


def check_size(config: Any, source: str) -> None:
    """Refuse a config that expands to more than ``MAX_CONFIG_NODES`` values (alias bombs)."""
    if _expanded_size(config, MAX_CONFIG_NODES) > MAX_CONFIG_NODES:
        raise ConfigError(
            f"{source}: the config expands to more than {MAX_CONFIG_NODES:,} values (YAML aliases nested into "
            "each other?); a study config holds a few hundred"
        )


def _finite_type(validator, types, instance, schema):
    """JSON schema's ``type`` with every number finite unless the schema allows otherwise."""
    if (isinstance(instance, float) and not math.isfinite(instance) and not schema.get("allowNonFinite")
            and "number" in (types if isinstance(types, list) else [types])):
        yield jsonschema.ValidationError(f"{instance!r} is not a finite number")
        return
    yield from jsonschema.Draft202012Validator.VALIDATORS["type"](validator, types, instance, schema)


FiniteValidator = jsonschema.validators.extend(jsonschema.Draft202012Validator, {"type": _finite_type})


# PyYAML's C parser (libyaml) where it is built in: every stage reads the schema and the config
# before anything else, and the pure-Python parser takes most of a second on the schema alone
# (benchmarks/stage_fixed_cost.py); the objects built are the same (one SafeConstructor).
SAFE_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
# what YAML 1.1 (PyYAML, Snakemake) leaves as text although it is a number: an exponent without a
# '.' in the mantissa (1e-6) or without a sign (1.5e6)
YAML11_TEXT_NUMBER = re.compile(r"[-+]?([0-9]+\.?[0-9]*|\.[0-9]+)[eE][-+]?[0-9]+")


def yaml11_number(value: float) -> str:
    """``value`` written so YAML 1.1 reads a number: 1.0e-06, 1.5e+06."""
    mantissa, exponent = f"{value:e}".split("e")
    mantissa = mantissa.rstrip("0")
    return f"{mantissa}0e{exponent}" if mantissa.endswith(".") else f"{mantissa}e{exponent}"


def load_yaml(text_or_stream):
    """``yaml.safe_load`` with the C parser where available."""
    return yaml.load(text_or_stream, Loader=SAFE_LOADER)


@lru_cache(maxsize=1)
def load_schema() -> dict:
    # Package data, not a path beside the package: a wheel install has no workflows/ folder.
    package, name = SCHEMA_RESOURCE
    return load_yaml(resources.files(package).joinpath(name).read_text(encoding="utf-8"))


def _key_path(error: jsonschema.ValidationError) -> str:
    parts = [str(part) for part in error.absolute_path]
    return ".".join(parts) if parts else "<top level>"


def _describe(error: jsonschema.ValidationError) -> str:
    key = _key_path(error)
    validator = error.validator
    schema = error.schema if isinstance(error.schema, dict) else {}
    value = error.instance
    if validator == "additionalProperties":
        allowed = sorted(schema.get("properties", {}))
        extra = sorted(set(value) - set(allowed)) if isinstance(value, dict) else []
        where = key if key != "<top level>" else "the top level"
        return (
            f"unknown key(s) {', '.join(repr(k) for k in extra)} in {where}; "
            f"allowed keys: {', '.join(allowed)}"
        )
    if validator == "required":
        return f"key '{key}': {error.message}"
    if validator == "type" and isinstance(value, float) and not math.isfinite(value):
        return f"key '{key}': value {value!r} is not a finite number; allowed: finite numbers"
    if validator == "type" and isinstance(value, str) and YAML11_TEXT_NUMBER.fullmatch(value.strip()):
        return (f"key '{key}': value {quote(value)} is text, not a number: YAML reads a number in exponent "
                f"form without a '.' or an exponent sign as text; write it as {yaml11_number(float(value))}")
    if validator == "type":
        return f"key '{key}': value {quote(value)} has the wrong type; expected {schema.get('type')}"
    if validator in ("minimum", "maximum", "exclusiveMinimum", "exclusiveMaximum"):
        bound = {
            "minimum": ">=",
            "maximum": "<=",
            "exclusiveMinimum": ">",
            "exclusiveMaximum": "<",
        }[validator]
        return f"key '{key}': value {quote(value)} is out of range; allowed: {bound} {error.validator_value}"
    if validator == "enum":
        return f"key '{key}': value {quote(value)} is not allowed; allowed values: {error.validator_value}"
    if validator == "pattern":
        allowed = schema.get("patternDescription", f"matching {error.validator_value}")
        return f"key '{key}': value {quote(value)} is not allowed; allowed: {allowed}"
    if validator in ("minLength", "maxLength"):
        bound = "at least" if validator == "minLength" else "at most"
        return (f"key '{key}': value {quote(value)} is not allowed ({len(value)} characters); allowed: {bound} "
                f"{error.validator_value} characters")
    return f"key '{key}': value {quote(value)} is invalid: {quote(error.message, 2 * QUOTE_LENGTH)}"


def _first_per_key(errors) -> list[jsonschema.ValidationError]:
    """The errors by key; a value that is not a finite number gets that error alone (NaN would also
    fail every bound, which would only repeat it)."""
    errors = sorted(errors, key=lambda e: ([str(p) for p in e.absolute_path], e.validator))
    non_finite = {tuple(e.absolute_path) for e in errors
                  if e.validator == "type" and isinstance(e.instance, float) and not math.isfinite(e.instance)}
    return [e for e in errors if tuple(e.absolute_path) not in non_finite or e.validator == "type"]


def _fill_defaults(instance: Any, schema: dict) -> None:
    """Recursively set ``default`` values of missing properties (objects only)."""
    if not isinstance(instance, dict) or schema.get("type") != "object":
        return
    properties = schema.get("properties", {})
    for name, subschema in properties.items():
        if name not in instance and "default" in subschema:
            instance[name] = copy.deepcopy(subschema["default"])
        if name in instance:
            _fill_defaults(instance[name], subschema)
    pattern_schemas = schema.get("patternProperties", {})
    extra = schema.get("additionalProperties")
    for name, value in instance.items():
        if name in properties:
            continue
        for subschema in pattern_schemas.values():
            _fill_defaults(value, subschema)
        if isinstance(extra, dict):
            _fill_defaults(value, extra)


def validate_config(config: dict, source: str = "config") -> dict:
    """Validate ``config`` (a parsed mapping) and return a copy with defaults filled in."""
    if not isinstance(config, dict):
        raise ConfigError(f"{source}: the top level must be a mapping of keys, got {type(config).__name__}")
    check_size(config, source)
    schema = load_schema()
    validator = FiniteValidator(schema)
    errors = _first_per_key(validator.iter_errors(config))
    if errors:
        lines = [_describe(error) for error in errors]
        raise ConfigError(f"{source}: invalid config:\n  - " + "\n  - ".join(lines))
    filled = copy.deepcopy(config)
    _fill_defaults(filled, schema)
    errors = list(validator.iter_errors(filled))
    if errors:  # a default that violates the schema is a bug in the schema itself
        raise ConfigError(f"{source}: defaults violate the schema: {_describe(errors[0])}")
    _check_cross_fields(filled, source)
    return filled


LIBRARY_STUDY = {"name": "library", "seed": 0}  # the study a library call outside a workflow belongs to


def default_config(overrides: dict | None = None, source: str = "library settings") -> dict:
    """The validated config of a library call: the schema's defaults with ``overrides`` applied.

    ``overrides`` maps sections to keys, e.g. ``{"method_a": {"splat": "trilinear"}}``; the
    study section defaults to ``LIBRARY_STUDY``. Errors name the key, the value and what is
    allowed, as for a config file. This is where the settings objects' defaults come from
    (``FieldSettings.defaults`` and the like), so they cannot disagree with the config's.
    """
    config = copy.deepcopy(overrides or {})
    if not isinstance(config, dict):
        raise ConfigError(f"{source}: overrides must map config sections to keys, got {type(config).__name__}")
    config["study"] = dict(LIBRARY_STUDY, **config.get("study", {}))
    config.setdefault("terrain", {})
    return validate_config(config, source)


def _check_cross_fields(config: dict, source: str) -> None:
    """Constraints JSON schema cannot express (relations between keys)."""
    sim = config["simulation"]
    radii = sim["resolutions"]
    if radii["low"] <= radii["high"]:
        raise ConfigError(
            f"{source}: key 'simulation.resolutions.low': value {radii['low']} must be larger than "
            f"'simulation.resolutions.high' ({radii['high']}): low resolution means larger particles"
        )
    terrain = config["terrain"]
    if terrain["channel_width"] >= terrain["width"]:
        raise ConfigError(
            f"{source}: key 'terrain.channel_width': value {terrain['channel_width']} must be smaller "
            f"than the domain width 'terrain.width' ({terrain['width']})"
        )
    lattice = config["method_a"]["lattice_spacing"]
    if lattice >= terrain["channel_width"]:
        raise ConfigError(
            f"{source}: key 'method_a.lattice_spacing': value {lattice} is too coarse to place a node "
            f"inside the water; allowed: < channel width {terrain['channel_width']}"
        )
    correction = config["correction"]
    tolerance = correction["tolerance"] if correction["tolerance"] is not None else sim["density_tolerance"]
    if correction["dead_band"] is not None and correction["dead_band"] > tolerance:
        raise ConfigError(
            f"{source}: key 'correction.dead_band': value {correction['dead_band']} exceeds the correction "
            f"tolerance {tolerance} ('correction.tolerance', or 'simulation.density_tolerance' when that is "
            "null); allowed: 0 <= dead_band <= tolerance, or null for the tolerance itself"
        )
    scaling = config["scaling"]
    levels = scaling["levels"]
    if levels and (len(levels) < 2 or not any(math.isclose(r, radii["high"], rel_tol=1e-9) for r in levels)):
        raise ConfigError(
            f"{source}: key 'scaling.levels': value {levels} must hold at least two radii, one of them "
            f"'simulation.resolutions.high' ({radii['high']}: the study's own level); or [] for no scaling study"
        )
    coarse = [r for r in levels + scaling["cluster_levels"] if r >= radii["low"]]
    if coarse:
        raise ConfigError(
            f"{source}: key 'scaling.levels': radii {coarse} are not finer than the low-res target "
            f"'simulation.resolutions.low' ({radii['low']}); allowed: < {radii['low']}"
        )
    if scaling["cluster_levels"] and not levels:
        raise ConfigError(f"{source}: key 'scaling.cluster_levels': value {scaling['cluster_levels']} needs "
                          "'scaling.levels' (the levels run here) too")
    correspondence_file = config["method_a"].get("correspondence_file")
    missing = missing_reason(correspondence_file) if correspondence_file else None
    if missing:
        raise ConfigError(f"{source}: key 'method_a.correspondence_file': file {quote(correspondence_file)} {missing}")


def apply_overrides(config: dict, overrides: list[str] | None) -> dict:
    """Set dotted keys from ``KEY=VALUE`` strings (VALUE parsed as YAML) on a copy of ``config``.

    Sweeps run the ordinary stages with a few keys changed; the result is validated like
    any config, so an override cannot smuggle in an unknown key or a bad value.
    """
    config = copy.deepcopy(config)
    for override in overrides or []:
        key, sep, text = override.partition("=")
        if not sep or not key:
            raise ConfigError(f"override {quote(override)}: expected KEY=VALUE, e.g. method_b.groups=8")
        try:
            value = load_yaml(text)
        except yaml.YAMLError as err:
            raise ConfigError(f"override {quote(override)}: value is not valid YAML: {err}") from err
        if isinstance(value, str) and YAML11_TEXT_NUMBER.fullmatch(value.strip()):
            value = float(value)  # 1e-6 on a command line means the number (YAML 1.1 reads it as text)
        node = config
        parts = key.split(".")
        for part in parts[:-1]:
            child = node.setdefault(part, {})
            if not isinstance(child, dict):
                raise ConfigError(f"override {quote(override)}: key {quote(part)} holds a value, not a section")
            node = child
        node[parts[-1]] = value
    return config


def load_config(path: str | os.PathLike, overrides: list[str] | None = None) -> dict:
    """Read a YAML study config, apply ``KEY=VALUE`` overrides and validate it.

    Raises ConfigError naming what is wrong."""
    path = Path(path)
    missing = missing_reason(path)
    if missing:
        raise ConfigError(f"config file {str(path)!r} {missing}")
    try:
        text = path.read_text()
    except OSError as err:
        raise ConfigError(f"config file {str(path)!r} is unreadable: {err}") from err
    try:
        config = load_yaml(text)
    except yaml.YAMLError as err:
        raise ConfigError(f"config file {str(path)!r} is not valid YAML: {err}") from err
    if config is None:
        config = {}
    shown = [override if len(override) <= QUOTE_LENGTH else quote(override) for override in overrides or []]
    source = str(path) + (f" (with overrides {', '.join(shown)})" if overrides else "")
    return validate_config(apply_overrides(config, overrides), source=source)
