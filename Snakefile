# riverstudy: deform stored high-resolution river SPH data to fit a changed terrain.
# Table of contents; every stage is one rule file under workflows/rules/, every knob is
# in the config (validated against workflows/schemas/config.schema.yaml).
import os

from snakemake.utils import min_version

min_version("8.0")


# The default study; a --configfile replaces it (rather than being merged into it).
if not workflow.overwrite_configfiles:

    configfile: os.path.join(workflow.basedir, "workflows", "config", "quick.yaml")



report: "workflows/report/workflow.rst"


include: "workflows/rules/common.smk"


wildcard_constraints:
    terrain=rf"[A-Za-z0-9_-]+{VARIANT}",
    deformation=rf"[A-Za-z0-9_-]+{VARIANT}",


include: "workflows/rules/terrain.smk"
include: "workflows/rules/simulate.smk"
include: "workflows/rules/deform.smk"
include: "workflows/rules/metrics.smk"
include: "workflows/rules/sweep.smk"
include: "workflows/rules/scaling.smk"
include: "workflows/rules/figures.smk"
include: "workflows/rules/docs.smk"
include: "workflows/rules/export.smk"


rule all:
    default_target: True
    input:
        expand(RESULTS / "terrain" / "{terrain}.h5", terrain=study.terrains),
        expand(RESULTS / "figures" / "terrain_{terrain}.png", terrain=study.terrains),
        RESULTS / "report" / "study.html",
        RESULTS / "report" / "config.yaml",
        [RESULTS / "report" / "study.pdf"] if REPORT_PDF else [],
        RESULTS / "tables" / "summary.csv",
        RESULTS / "tables" / "table1.csv",
        RESULTS / "figures" / "speed_accuracy.png",
        expand(RESULTS / "figures" / "{kind}_{deformation}.png", kind=study.figure_kinds,
               deformation=study.deformations),
        [RESULTS / "figures" / "sweep.png", RESULTS / "figures" / "stability.png"] if SWEEP else [],
        list(study.scaling_figures().values()) if study.has_scaling else [],


# The solver's validation scenes (hydrostatic tank, dam break): `snakemake validation`.
rule validation:
    input:
        expand(RESULTS / "validation" / "{scene}.h5", scene=["tank", "dambreak"]),
