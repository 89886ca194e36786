# Helpers shared by all rule files (config, result paths, fingerprints)
import hashlib
import json
from pathlib import Path

import pandas as pd
import yaml
from snakemake.utils import Paramspace, validate

from riverstudy.config import validate_config
from riverstudy.io.atomic import write_text_atomic
from riverstudy.report.sweep import (FAMILY_COLUMN, SWEEP_KEYS, check_sweep_columns, point_deformation,
                                     sweep_deformation, varied_values)

# Our validator first: its errors name the key, the value and what is allowed.
_validated = validate_config(dict(config), source="snakemake config")
validate(config, "../schemas/config.schema.yaml")
config.clear()
config.update(_validated)

STUDY = config["study"]["name"]
RESULTS = Path("results") / STUDY
THREADS = config["study"]["threads"]
METRICS_THREADS = config["study"]["metrics_threads"]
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
BASELINE_LABELS = {"low": "low-res", "medium": "medium-res", "floor": "noise floor"}

# Variants: a name followed by "@key=value" parts runs the same rule with config keys
# changed (sweeps). Each key is carried only by the products that depend on it, so sweep
# points share every product they can: the terrain carries the strength, the target run
# its radius, method A its lattice, method B its target radius and groups.
VARIANT = r"(@[a-z_]+=[-+0-9.eE]+)*"  # wildcard pattern of the '@key=value' parts
PRODUCT_KEYS = {
    "terrain": ("strength",),
    "low": ("target_radius",),
    "A": ("lattice_spacing", "correspondences"),
    "B": ("target_radius", "groups"),
    "B-flow": ("target_radius", "groups"),
}


def split_variant(name):
    """'B@groups=8@target_radius=0.03' -> ('B', {'groups': '8', 'target_radius': '0.03'})."""
    base, *parts = str(name).split("@")
    return base, dict(part.split("=", 1) for part in parts)


def variant(base, values, product):
    """The name of ``product`` built from ``base`` with the sweep ``values`` it depends on."""
    parts = "".join(f"@{key}={values[key]}" for key in PRODUCT_KEYS[product] if key in values)
    return f"{base}{parts}"


def set_arguments(name, deformation=""):
    """``--set`` options for the overrides a variant name carries."""
    _, values = split_variant(name)
    return " ".join(
        f"--set {SWEEP_KEYS[key].format(deformation=deformation)}={value}" for key, value in values.items()
    )


def sim_path(terrain, resolution, seed, ext="h5"):
    return RESULTS / "sim" / terrain / f"{resolution}-seed{seed}.{ext}"


def reference_run():
    return sim_path("base", "high", REFERENCE_SEED)


def truth_run(deformation, seed=None):
    return sim_path(deformation, "high", TRUTH_SEED if seed is None else seed)


def target_run(deformation, resolution="low"):
    return sim_path(deformation, resolution, TARGET_SEED)


def terrain_file(name):
    return RESULTS / "terrain" / f"{name}.h5"


def deform_path(deformation, stem, suffix=".h5"):
    return RESULTS / "deform" / deformation / f"{stem}{suffix}"


def is_method(stem):
    return split_variant(core_stem(stem))[0] in METHOD_STEMS.values()


def core_stem(stem):
    """The method a corrected variant ('<stem>-plus') runs before correcting."""
    return stem.removesuffix("-plus")


def correct_option(stem):
    return "--correct" if stem.endswith("-plus") else ""


def method_fingerprint(stem, section):
    """A method stage depends on its section; its corrected variant also on what the correction reads."""
    extra = ("simulation", "correction", "metrics") if stem.endswith("-plus") else ()
    return config_hash("study", section, *extra)


def target_of(stem):
    """The low-res target run a method-B variant (or the low baseline) was fitted to."""
    return variant("low", split_variant(core_stem(stem))[1], "low")


# ------------------------------------------------------------- comparisons and costs
COMPARED = [METHOD_STEMS[m] for m in METHODS] + list(BASELINES)


def display(name):
    """Names in tables write overrides as 'key~value' ('=' separates LABEL=VALUE arguments)."""
    return str(name).replace("=", "~")


def label_of(deformation, stem):
    """Display label in tables: '<terrain>/<method or baseline>[@key~value]'."""
    plus = stem.endswith("-plus")
    base, values = split_variant(core_stem(stem))
    name = base + ("+" if plus else "") if is_method(stem) else BASELINE_LABELS[base]
    return display(f"{deformation}/{name}" + "".join(f"@{k}={v}" for k, v in values.items()))


def candidate_run(deformation, stem):
    if is_method(stem):
        return deform_path(deformation, stem)
    base, values = split_variant(stem)
    if base == "low":
        return target_run(deformation, stem)
    if base == "medium":
        return sim_path(deformation, "medium", TARGET_SEED)
    return truth_run(deformation, FLOOR_SEED)


def method_diagnostics(deformation, stem):
    return [deform_path(deformation, stem, ".json")] if is_method(stem) else []


def metrics_table(deformation, stem):
    return RESULTS / "metrics" / deformation / f"{stem}.csv"


def stage_costs(deformation, stem):
    """Benchmark files whose wall times add up to the cost of one label (the reference is stored, free)."""
    d = deformation
    core = core_stem(stem)
    base, _ = split_variant(core)
    if base == "A":  # a corrected variant corrects in the method's own stage
        stages = [benchmark_path("deform_field", f"{d}/{stem}")]
    elif base in ("B", "B-flow"):
        target = target_of(core)
        stages = [benchmark_path("simulate", f"{d}/{target}-seed{TARGET_SEED}"),
                  benchmark_path("deform_pca", f"{d}/{stem}")]
    elif base == "medium":
        stages = [benchmark_path("simulate", f"{d}/medium-seed{TARGET_SEED}")]
    else:  # the low-res baseline: the target run as it is
        stages = [benchmark_path("simulate", f"{d}/{stem}-seed{TARGET_SEED}")]
    return stages


def truth_cost(deformation):
    return benchmark_path("simulate", f"{deformation}/high-seed{TRUTH_SEED}")


def stage_name(path):
    """Readable name of a stage benchmark ('sim_low_bend', 'pca_B_bend'), for the timing tables.

    Variant stages (sweeps) keep their path: their names would carry '=' signs.
    """
    stage, *parts = Path(path).relative_to(RESULTS / "benchmarks").with_suffix("").parts
    if "@" in str(path):
        return None
    if stage == "simulate":
        terrain, run = parts
        return f"sim_{run.split('-seed')[0]}_{terrain}"
    prefix = {"deform_field": "field", "deform_pca": "pca"}[stage]
    terrain, stem = parts
    return f"{prefix}_{terrain}" if stage == "deform_field" and stem == "A" else f"{prefix}_{stem}_{terrain}"


def summarize_arguments(comparisons):
    """--benchmarks, --cost and --truth-cost options for (deformation, stem) comparisons."""
    paths = sorted({str(p) for d, stem in comparisons for p in stage_costs(d, stem)}
                   | {str(truth_cost(d)) for d, _ in comparisons})
    names = {path: stage_name(path) for path in paths}
    named = lambda path: names[str(path)] or str(path)
    costs = [f"'{label_of(d, stem)}={'+'.join(named(p) for p in stage_costs(d, stem))}'" for d, stem in comparisons]
    truths = sorted({f"{display(d)}={named(truth_cost(d))}" for d, _ in comparisons})
    benchmarks = [f"{name}={path}" for path, name in names.items() if name]
    return " ".join(["--benchmarks", *benchmarks, "--cost", *costs, "--truth-cost", *truths])


def summarize_inputs(comparisons):
    return {
        "comparisons": [metrics_table(d, stem) for d, stem in comparisons],
        "benchmarks": sorted({path for d, stem in comparisons for path in stage_costs(d, stem)}
                             | {truth_cost(d) for d, _ in comparisons}),
    }


STUDY_COMPARISONS = [(d, stem) for d in DEFORMATIONS for stem in COMPARED]


# ---------------------------------------------------------------------------- sweeps
def repository_path(path):
    """A config path relative to the working directory, or else to the repository."""
    if path is None or Path(path).exists():
        return path
    return str(Path(workflow.basedir) / path)


SWEEP_TABLE = repository_path(config["sweeps"]["table"])
SWEEP = Paramspace(pd.read_csv(SWEEP_TABLE, sep="\t")) if SWEEP_TABLE else None
SWEEP_DEFORMATION = sweep_deformation(config)
if SWEEP is not None:
    check_sweep_columns(SWEEP.dataframe.columns, SWEEP.dataframe.get(FAMILY_COLUMN, []), config,
                        f"sweep table {SWEEP_TABLE}")


def sweep_values(point):
    """The sweep point's values that differ from the study config (the rest is shared)."""
    return {key: format(value, "g") for key, value in varied_values(point, config).items()}


def sweep_comparisons(wildcards):
    point = SWEEP.instance(wildcards)
    values = sweep_values(point)
    terrain = variant(point_deformation(point, config), values, "terrain")
    stems = []
    for method in config["sweeps"]["methods"]:
        core = method.rstrip("+")
        stem = variant(core, values, core)
        stems.append(f"{stem}-plus" if method.endswith("+") else stem)
    stems.append(variant("low", values, "low"))
    return [(terrain, stem) for stem in stems]


def sweep_point_inputs(wildcards):
    comparisons = sweep_comparisons(wildcards)
    return summarize_inputs(comparisons) | {"floor": metrics_table(comparisons[0][0], "floor")}


def sweep_summaries():
    return [RESULTS / "sweep" / pattern / "summary.csv" for pattern in SWEEP.instance_patterns] if SWEEP else []


# ---------------------------------------------------------------------- figures
def extra_results(deformation):
    """Figure 7's extra panels: the variants beyond the paper's A and B."""
    extras = {m: deform_path(deformation, METHOD_STEMS[m]) for m in ("B-flow", "A+", "B+") if m in METHODS}
    return extras


def profile_tables(deformation):
    return [RESULTS / "metrics" / deformation / f"{stem}_profile.csv" for stem in COMPARED]


FIRST_DEFORMATION = DEFORMATIONS[0]
# per-deformation figures; Figure 5 needs both B variants, Figures 6-7 A and B
FIGURE_KINDS = ["width"] + (["fig6", "fig7"] if {"A", "B"} <= set(METHODS) else []) + (
    ["fig5"] if {"B", "B-flow"} <= set(METHODS) else []
)


def report_tables():
    tables = {"summary": RESULTS / "tables" / "summary.csv", "table1": RESULTS / "tables" / "table1.csv"}
    if SWEEP:
        tables |= {"sweep": RESULTS / "tables" / "sweep.csv", "stability": RESULTS / "tables" / "stability.csv",
                   "stability_onsets": RESULTS / "tables" / "stability_onsets.csv"}
    return tables


def report_figures():
    figures = {"terrain_base": RESULTS / "figures" / "terrain_base.png",
               "speed_accuracy": RESULTS / "figures" / "speed_accuracy.png"}
    for kind in FIGURE_KINDS:
        figures |= {f"{kind}_{d}": RESULTS / "figures" / f"{kind}_{d}.png" for d in DEFORMATIONS}
    if SWEEP:
        figures |= {"sweep": RESULTS / "figures" / "sweep.png", "stability": RESULTS / "figures" / "stability.png"}
    return figures


REPORT_TEMPLATE = Path(workflow.basedir) / "paper" / "study.md.j2"
SUMMARY_TEMPLATE = Path(workflow.basedir) / "paper" / "summary.md.j2"


def report_pdf_wanted():
    """Whether `all` includes the PDF report (render.report_pdf; auto = where WeasyPrint works)."""
    from riverstudy.report.pdf import toolchain_problem

    setting = config["render"]["report_pdf"]
    if setting == "never":
        return False
    problem = toolchain_problem()
    if problem and setting == "always":
        raise ValueError(f"render.report_pdf = 'always', but no PDF can be made here: {problem}; "
                         "allowed: auto, always, never")
    return problem is None


REPORT_PDF = report_pdf_wanted()
