# Helpers shared by all rule files (config, result paths, fingerprints)
import hashlib
import json
from pathlib import Path

import yaml
from snakemake.utils import validate

from riverstudy.config import validate_config
from riverstudy.io.atomic import write_text_atomic

# Our validator first: its errors name the key, the value and what is allowed.
_validated = validate_config(dict(config), source="snakemake config")
validate(config, "../schemas/config.schema.yaml")
config.clear()
config.update(_validated)

STUDY = config["study"]["name"]
RESULTS = Path("results") / STUDY
THREADS = config["study"]["threads"]
DEFORMATIONS = sorted(config["deformations"])
TERRAINS = ["base"] + DEFORMATIONS


def _write_study_config() -> Path:
    """The effective (validated, defaults filled) config every stage CLI reads.

    Rewritten only when its content changes, so its age never triggers re-runs; rules
    re-run on changes of the config sections they use through ``params`` hashes.
    """
    path = RESULTS / "config.yaml"
    text = yaml.safe_dump(config, sort_keys=True)
    if not path.exists() or path.read_text() != text:
        write_text_atomic(path, text)
    return path


STUDY_CONFIG = str(_write_study_config())
ENV = "../envs/riverstudy.yaml"


def config_hash(*sections):
    """Fingerprint of the config sections a rule depends on (a params rerun trigger)."""
    subset = {name: config.get(name) for name in sections}
    return hashlib.sha256(json.dumps(subset, sort_keys=True).encode()).hexdigest()[:16]


def log_path(rule_name, pattern):
    return str(RESULTS / "logs" / rule_name / f"{pattern}.log")


def benchmark_path(rule_name, pattern):
    return str(RESULTS / "benchmarks" / rule_name / f"{pattern}.tsv")


# ------------------------------------------------------------------ study structure
SEEDS = config["simulation"]["seeds"]
REFERENCE_SEED = SEEDS["reference"]
TRUTH_SEED, FLOOR_SEED = SEEDS["ground_truth"]
TARGET_SEED = SEEDS["target"]

# method label -> file stem (labels appear in tables; stems are safe in paths)
METHOD_STEMS = {"A": "A", "B": "B", "B-flow": "B-flow", "A+": "A-plus", "B+": "B-plus"}
METHODS = config["study"]["methods"]
BASELINES = config["study"]["baselines"]
SIM_SECTIONS = ("simulation",)


def sim_path(terrain, resolution, seed, ext="h5"):
    return RESULTS / "sim" / terrain / f"{resolution}-seed{seed}.{ext}"


def reference_run():
    return sim_path("base", "high", REFERENCE_SEED)


def truth_run(deformation, seed=None):
    return sim_path(deformation, "high", TRUTH_SEED if seed is None else seed)


def target_run(deformation):
    return sim_path(deformation, "low", TARGET_SEED)


def terrain_file(name):
    return RESULTS / "terrain" / f"{name}.h5"


def deform_path(deformation, stem, suffix=".h5"):
    return RESULTS / "deform" / deformation / f"{stem}{suffix}"
