# Stage 4: every candidate against the high-res ground truth on the same terrain, the
# noise floor (every pair of ground-truth seeds against each other), and the study summary.


rule metrics:
    input:
        candidate=lambda wc: study.candidate_run(wc.deformation, wc.label),
        truth=lambda wc: study.comparison_truth(wc.deformation, wc.label),
        terrain=RESULTS / "terrain" / "{deformation}.h5",
        diagnostics=lambda wc: study.method_diagnostics(wc.deformation, wc.label),
    output:
        table=RESULTS / "metrics" / "{deformation}" / "{label}.csv",
        profile=RESULTS / "metrics" / "{deformation}" / "{label}_profile.csv",
    params:
        config=STUDY_CONFIG,
        code=stage_code_digest("metrics"),
        fingerprint=study.config_hash("study", "simulation", "metrics"),
        label=lambda wc: label_of(wc.deformation, wc.label),
        terrain=lambda wc: display(wc.deformation),
        diagnostics=lambda wc, input: f"--method-diagnostics {input.diagnostics}" if input.diagnostics else "",
    log:
        study.log_path("metrics", "{deformation}/{label}"),
    benchmark:
        study.benchmark_path("metrics", "{deformation}/{label}")
    threads: METRICS_THREADS
    resources:
        mem_mb=4000,
    conda:
        ENV
    shell:
        "riverstudy metrics --config {params.config} --threads {threads} "
        "--candidate {input.candidate} --truth {input.truth} --terrain {input.terrain} "
        "--label '{params.label}' --terrain-name '{params.terrain}' {params.diagnostics} "
        "--out {output.table} --profile {output.profile} > {log} 2>&1"


rule summarize:
    input:
        **study.summarize_inputs(study.comparisons),
        floors=[table for d in study.deformations for table in study.floor_tables(d)],
        replicates=[study.metrics_table(d, stem) for d, stem in study.replicate_comparisons],
    output:
        summary=report(RESULTS / "tables" / "summary.csv", caption="../report/summary.rst", category="Accuracy"),
        markdown=RESULTS / "tables" / "summary.md",
        timings=RESULTS / "tables" / "stage_timings.csv",
    params:
        config=STUDY_CONFIG,
        code=stage_code_digest("summarize"),
        fingerprint=study.config_hash("study", "metrics"),
        costs=study.summarize_arguments(study.comparisons),
    log:
        study.log_path("summarize", "study"),
    benchmark:
        study.benchmark_path("summarize", "study")
    threads: 1
    resources:
        mem_mb=1000,
    conda:
        ENV
    shell:
        "riverstudy summarize --config {params.config} --comparisons {input.comparisons} "
        "--noise-floor {input.floors} --replicates {input.replicates} {params.costs} "
        "--out {output.summary} --markdown {output.markdown} --timings {output.timings} > {log} 2>&1"
