# The scaling study (config section `scaling`): the whole comparison at several high-resolution
# radii (variants '@high_radius=r' of the high-res runs and of every method), each level's summary,
# every label and each level's ground truth against the finest level's, and the cost model fitted
# to it all (riverstudy.metrics.scaling).


rule scaling_level:
    input:
        unpack(lambda wc: study.level_inputs(float(wc.radius))),
    output:
        summary=RESULTS / "scaling" / "level-{radius}" / "summary.csv",
    wildcard_constraints:
        radius=r"[0-9.eE+-]+",
    params:
        config=STUDY_CONFIG,
        code=stage_code_digest("summarize"),
        fingerprint=study.config_hash("study", "metrics", "scaling"),
        costs=lambda wc: study.summarize_arguments(study.level_comparisons(float(wc.radius))),
    log:
        study.log_path("scaling_level", "level-{radius}"),
    benchmark:
        study.benchmark_path("scaling_level", "level-{radius}")
    threads: 1
    resources:
        mem_mb=1000,
    conda:
        ENV
    shell:
        "riverstudy summarize --config {params.config} --comparisons {input.comparisons} "
        "--noise-floor {input.floors} {params.costs} --sweep-point high_radius={wildcards.radius} "
        "--out {output.summary} > {log} 2>&1"


rule truth_digest:
    input:
        truth=lambda wc: study.finest_truth(wc.deformation),
        terrain=RESULTS / "terrain" / "{deformation}.h5",
    output:
        digest=RESULTS / "metrics-finest" / "{deformation}" / "truth-digest.h5",
    params:
        config=STUDY_CONFIG,
        code=stage_code_digest("digest-truth"),
        fingerprint=study.config_hash("study", "simulation", "metrics"),
        finest_level=lambda wc: study.finest_level,
        # every comparison with the finest truth is of a coarser level's run (the baselines' are the finest
        # level's own): made for the coarsest level's deposit reach, which the finer levels share while
        # 4 r stays below metrics.occupancy_support_voxels voxels (a level with another reach measures the truth)
        candidate_radius=lambda wc: study.levels[0],
    log:
        study.log_path("truth_digest", "{deformation}"),
    benchmark:
        study.benchmark_path("truth_digest", "{deformation}")
    threads: 1
    resources:
        mem_mb=4000,
    conda:
        ENV
    # the finest truth's own measures, once: each of its comparisons below reads them (benchmarks/README.md,
    # "The finest truth's digest")
    shell:
        "riverstudy digest-truth --config {params.config} --truth {input.truth} --terrain {input.terrain} "
        "--candidate-radius {params.candidate_radius} --out {output.digest} > {log} 2>&1"


rule metrics_finest:
    input:
        candidate=lambda wc: study.candidate_run(wc.deformation, wc.label),
        truth=lambda wc: study.finest_truth(wc.deformation),
        digest=lambda wc: study.finest_truth_digest(wc.deformation),
        terrain=RESULTS / "terrain" / "{deformation}.h5",
        diagnostics=lambda wc: study.method_diagnostics(wc.deformation, wc.label),
    output:
        table=RESULTS / "metrics-finest" / "{deformation}" / "{label}.csv",
        profile=RESULTS / "metrics-finest" / "{deformation}" / "{label}_profile.csv",
    params:
        config=STUDY_CONFIG,
        code=stage_code_digest("metrics"),
        # the finest level's radius, not the whole scaling section: adding a level re-runs only its own
        fingerprint=study.config_hash("study", "simulation", "metrics"),
        finest_level=lambda wc: study.finest_level,
        label=lambda wc: label_of(wc.deformation, wc.label),
        terrain=lambda wc: display(wc.deformation),
        diagnostics=lambda wc, input: f"--method-diagnostics {input.diagnostics}" if input.diagnostics else "",
    log:
        study.log_path("metrics_finest", "{deformation}/{label}"),
    benchmark:
        study.benchmark_path("metrics_finest", "{deformation}/{label}")
    threads: METRICS_THREADS
    resources:
        mem_mb=4000,
    conda:
        ENV
    # the scaling table reads the shape, occupancy and width errors of these comparisons: the candidate's
    # density and the motion metrics are the level's own comparison's (rule metrics), not computed again
    shell:
        "riverstudy metrics --config {params.config} --threads {threads} --no-density --no-motion "
        "--candidate {input.candidate} --truth {input.truth} --truth-digest {input.digest} --terrain {input.terrain} "
        "--label '{params.label}' --terrain-name '{params.terrain}' {params.diagnostics} "
        "--out {output.table} --profile {output.profile} > {log} 2>&1"


rule scaling_table:
    input:
        **study.scaling_inputs(),
    output:
        **{name: report(path, caption="../report/scaling.rst", category="Scaling") if name == "cost_fit" else path
           for name, path in study.scaling_tables().items()},
    params:
        config=STUDY_CONFIG,
        code=stage_code_digest("scaling-table"),
        fingerprint=study.config_hash("study", "simulation", "metrics", "scaling"),
        arguments=study.scaling_arguments(),
    log:
        study.log_path("scaling_table", "study"),
    benchmark:
        study.benchmark_path("scaling_table", "study")
    threads: 1
    resources:
        mem_mb=1000,
    conda:
        ENV
    shell:
        "riverstudy scaling-table --config {params.config} {params.arguments} "
        "--out-scaling {output.scaling} --out-convergence {output.convergence} "
        "--out-order {output.convergence_order} --out-cost {output.cost_fit} "
        "--out-crossover {output.crossover} --out-projected {output.projected_levels} > {log} 2>&1"


rule figure_scaling:
    input:
        scaling=RESULTS / "tables" / "scaling.csv",
        convergence=RESULTS / "tables" / "convergence.csv",
        order=RESULTS / "tables" / "convergence_order.csv",
        cost=RESULTS / "tables" / "cost_fit.csv",
        crossover=RESULTS / "tables" / "crossover.csv",
    output:
        convergence=report(RESULTS / "figures" / "convergence.png", caption="../report/convergence.rst", category="Scaling"),
        speedup=report(RESULTS / "figures" / "speedup_scaling.png", caption="../report/speedup_scaling.rst", category="Scaling"),
    params:
        config=STUDY_CONFIG,
        code=stage_code_digest("figure-scaling"),
        fingerprint=study.config_hash("render", "scaling"),
    log:
        study.log_path("figure_scaling", "study"),
    benchmark:
        study.benchmark_path("figure_scaling", "study")
    threads: 1
    resources:
        mem_mb=1000,
    conda:
        ENV
    shell:
        "riverstudy figure-scaling --config {params.config} --scaling {input.scaling} "
        "--convergence {input.convergence} --order {input.order} --cost {input.cost} --crossover {input.crossover} "
        "--out-convergence {output.convergence} --out-speedup {output.speedup} > {log} 2>&1"
