# Stage 4: every candidate against the high-res ground truth on the same terrain, the
# noise floor (the two ground-truth seeds against each other), and the study summary.


rule metrics:
    input:
        candidate=lambda wc: candidate_run(wc.deformation, wc.label),
        truth=lambda wc: truth_run(wc.deformation),
        terrain=RESULTS / "terrain" / "{deformation}.h5",
        diagnostics=lambda wc: method_diagnostics(wc.deformation, wc.label),
    output:
        table=RESULTS / "metrics" / "{deformation}" / "{label}.csv",
        profile=RESULTS / "metrics" / "{deformation}" / "{label}_profile.csv",
    params:
        config=STUDY_CONFIG,
        fingerprint=config_hash("study", "simulation", "metrics"),
        label=lambda wc: label_of(wc.deformation, wc.label),
        terrain=lambda wc: display(wc.deformation),
        diagnostics=lambda wc, input: f"--method-diagnostics {input.diagnostics}" if input.diagnostics else "",
    log:
        log_path("metrics", "{deformation}/{label}"),
    benchmark:
        benchmark_path("metrics", "{deformation}/{label}")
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
        **summarize_inputs(STUDY_COMPARISONS),
        floors=[metrics_table(d, "floor") for d in DEFORMATIONS],
    output:
        summary=RESULTS / "tables" / "summary.csv",
        markdown=RESULTS / "tables" / "summary.md",
        timings=RESULTS / "tables" / "stage_timings.csv",
    params:
        config=STUDY_CONFIG,
        fingerprint=config_hash("study", "metrics"),
        costs=summarize_arguments(STUDY_COMPARISONS),
    log:
        log_path("summarize", "study"),
    benchmark:
        benchmark_path("summarize", "study")
    threads: 1
    resources:
        mem_mb=1000,
    conda:
        ENV
    shell:
        "riverstudy summarize --config {params.config} --comparisons {input.comparisons} "
        "--noise-floor {input.floors} {params.costs} "
        "--out {output.summary} --markdown {output.markdown} --timings {output.timings} > {log} 2>&1"
