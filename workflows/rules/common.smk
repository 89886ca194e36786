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


# ------------------------------------------------------------- comparisons and costs
# label stem -> display label in tables
LABELS = {stem: label for label, stem in METHOD_STEMS.items()} | {"low": "low-res", "medium": "medium-res", "floor": "noise floor"}
COMPARED = [METHOD_STEMS[m] for m in METHODS] + list(BASELINES)


def candidate_run(deformation, stem):
    if stem in LABELS and stem in METHOD_STEMS.values():
        return deform_path(deformation, stem)
    return {
        "low": target_run(deformation),
        "medium": sim_path(deformation, "medium", TARGET_SEED),
        "floor": truth_run(deformation, FLOOR_SEED),
    }[stem]


def method_diagnostics(deformation, stem):
    return [deform_path(deformation, stem, ".json")] if stem in METHOD_STEMS.values() else []


def metrics_table(deformation, stem):
    return RESULTS / "metrics" / deformation / f"{stem}.csv"


def stage_benchmarks(deformation):
    """Named benchmark files of every stage whose cost a table reports, for one terrain."""
    d = deformation
    named = {
        f"sim_low_{d}": benchmark_path("simulate", f"{d}/low-seed{TARGET_SEED}"),
        f"sim_high_{d}": benchmark_path("simulate", f"{d}/high-seed{TRUTH_SEED}"),
    }
    if "medium" in BASELINES:
        named[f"sim_medium_{d}"] = benchmark_path("simulate", f"{d}/medium-seed{TARGET_SEED}")
    if "A" in METHODS or "A+" in METHODS:
        named[f"field_{d}"] = benchmark_path("deform_field", d)
    for variant in ("B", "B-flow"):
        if variant in METHODS or (variant == "B" and "B+" in METHODS):
            named[f"pca_{variant}_{d}"] = benchmark_path("deform_pca", f"{d}/{variant}")
    for method in ("A", "B"):
        if f"{method}+" in METHODS:
            named[f"correct_{method}_{d}"] = benchmark_path("correct", f"{d}/{method}")
    return named


def label_costs(deformation):
    """What producing each label costs, as sums of stage benchmarks (the reference run is stored, free)."""
    d = deformation
    costs = {
        "A": f"field_{d}",
        "B": f"sim_low_{d}+pca_B_{d}",
        "B-flow": f"sim_low_{d}+pca_B-flow_{d}",
        "A-plus": f"field_{d}+correct_A_{d}",
        "B-plus": f"sim_low_{d}+pca_B_{d}+correct_B_{d}",
        "low": f"sim_low_{d}",
        "medium": f"sim_medium_{d}",
    }
    return {f"{d}/{LABELS[stem]}": costs[stem] for stem in COMPARED}


def summarize_arguments():
    benchmarks, costs, truth = [], [], []
    for d in DEFORMATIONS:
        benchmarks += [f"{name}={path}" for name, path in stage_benchmarks(d).items()]
        costs += [f"'{label}={spec}'" for label, spec in label_costs(d).items()]
        truth.append(f"{d}=sim_high_{d}")
    return " ".join(
        ["--benchmarks", *benchmarks, "--cost", *costs, "--truth-cost", *truth]
    )
