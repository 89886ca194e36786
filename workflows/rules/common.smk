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
