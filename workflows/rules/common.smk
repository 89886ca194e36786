# Shared by all rule files (the validated config, the study model and the code digests of the
# stages). The model - products, paths, labels, costs - is riverstudy.study, plain Python; only
# what needs Snakemake or the workflow's own folder is here: the schema check, the effective
# config file, the sweep Paramspace, repository paths and whether the PDF report can be made.
import os
from pathlib import Path

import pandas as pd
from snakemake.utils import Paramspace, validate

from riverstudy.config import validate_config
from riverstudy.io.provenance import stage_code_digest
from riverstudy.study.model import Study
from riverstudy.study.preflight import check_terrains
from riverstudy.study.names import (REPLICATE_PATTERN, VARIANT, core_stem, correct_option, display, label_of,
                                    method_of, set_arguments, split_variant)
from riverstudy.study.sweeps import FAMILY_COLUMN, check_sweep_columns, check_sweep_table

# Our validator first: its errors name the key, the value and what is allowed.
_validated = validate_config(dict(config), source="snakemake config")
validate(config, "../schemas/config.schema.yaml")
config.clear()
config.update(_validated)

study = Study.from_config(config)
RESULTS = study.results
THREADS = config["study"]["threads"]
METRICS_THREADS = config["study"]["metrics_threads"]
# The effective (validated, defaults filled) config every stage CLI reads: results/<study>/configs/
# <digest>.yaml, named by its content and never rewritten, so a second invocation with an edited
# config (even `snakemake -n`) cannot change what the running jobs of the first read. Rules take it
# as params.config, a value Snakemake does not track (riverstudy.study.model.ConfigParam): they
# re-run on changes of the config sections they use (params.fingerprint), not on every change.
STUDY_CONFIG = study.config_param()
ENV = "../envs/riverstudy.yaml"
# The params of each rule carry code=stage_code_digest("<stage>") - the digest of the package code
# its `riverstudy <stage>` runs (riverstudy.io.provenance) - so a code change re-runs exactly the
# stages it touches, and what depends on them.


# ---------------------------------------------------------------------------- sweeps
def repository_path(path):
    """A config path relative to the working directory, or else to the repository."""
    if path is None or Path(path).exists():
        return path
    return str(Path(workflow.basedir) / path)


SWEEP_TABLE = repository_path(config["sweeps"]["table"])
SWEEP = Paramspace(pd.read_csv(SWEEP_TABLE, sep="\t")) if SWEEP_TABLE else None
if SWEEP is not None:
    check_sweep_columns(SWEEP.dataframe.columns, SWEEP.dataframe.get(FAMILY_COLUMN, []), config,
                        f"sweep table {SWEEP_TABLE}")
    check_sweep_table(SWEEP.dataframe.columns, f"sweep table {SWEEP_TABLE}")
# every procedural terrain the study and its sweep name, built before any job runs
check_terrains(config, SWEEP.dataframe.to_dict("records") if SWEEP is not None else (), f"sweep table {SWEEP_TABLE}")


def sweep_point(wildcards):
    """The sweep table's row (a dict) of a sweep-point job."""
    return SWEEP.instance(wildcards)


def sweep_summaries():
    return [study.sweep_summary(pattern) for pattern in SWEEP.instance_patterns] if SWEEP else []


# ---------------------------------------------------------------------- report
def project_file(*parts):
    """A file of this repository for the inputs of jobs: relative to the working directory, since that
    is what Snakemake resolves a relative input against (not ``workflow.basedir``). Its records
    then name the same file in a moved or cloned project (an absolute path would differ, and the
    job would re-run), and the path still resolves when the working directory is elsewhere
    (``--directory``: it climbs out to the repository)."""
    return Path(os.path.relpath(Path(workflow.basedir, *parts), Path.cwd()))


REPORT_TEMPLATE = project_file("paper", "study.md.j2")
# the templates the report's and the README block's templates include: inputs too, so an edit re-renders
REPORT_PARTIALS = [project_file("paper", "truth-resolution.md.j2")]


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


def terrain_source_files(wildcards):
    """A height-map terrain's files (terrain.height_map): the terrain rule's inputs, so editing
    one reruns the terrain and what depends on it (none for the procedural terrains)."""
    from riverstudy.terrain.from_config import height_map_settings

    settings = height_map_settings(config, split_variant(wildcards.terrain)[0])
    return [] if settings is None else [settings["heights"], settings["centerline"]]
