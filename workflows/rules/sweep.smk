# Stage 5: parameter sweeps over the sweep table (Snakemake Paramspace): each point is the
# ordinary pipeline with a few keys changed, sharing every product it can with the study.


rule sweep_point:
    input:
        unpack(sweep_point_inputs),
    output:
        summary=RESULTS / "sweep" / f"{SWEEP.wildcard_pattern if SWEEP else 'none'}" / "summary.csv",
    params:
        config=STUDY_CONFIG,
        fingerprint=config_hash("study", "metrics", "sweeps"),
        costs=lambda wc: summarize_arguments(sweep_comparisons(wc)),
    log:
        log_path("sweep_point", f"{SWEEP.wildcard_pattern if SWEEP else 'none'}"),
    benchmark:
        benchmark_path("sweep_point", f"{SWEEP.wildcard_pattern if SWEEP else 'none'}")
    threads: 1
    resources:
        mem_mb=1000,
    conda:
        ENV
    shell:
        "riverstudy summarize --config {params.config} --comparisons {input.comparisons} "
        "--noise-floor {input.floor} {params.costs} --out {output.summary} > {log} 2>&1"


rule sweep_table:
    input:
        sweep_summaries(),
    output:
        table=RESULTS / "tables" / "sweep.csv",
    params:
        config=STUDY_CONFIG,
        fingerprint=config_hash("sweeps"),
        root=RESULTS / "sweep",
    log:
        log_path("sweep_table", "study"),
    benchmark:
        benchmark_path("sweep_table", "study")
    threads: 1
    resources:
        mem_mb=1000,
    conda:
        ENV
    shell:
        "riverstudy sweep-table --config {params.config} --root {params.root} --summaries {input} "
        "--out {output.table} > {log} 2>&1"
