# Stage 5: parameter sweeps over the sweep table (Snakemake Paramspace): each point is the
# ordinary pipeline with a few keys changed, sharing every product it can with the study.


rule sweep_point:
    input:
        unpack(lambda wc: study.sweep_point_inputs(sweep_point(wc))),
    output:
        summary=RESULTS / "sweep" / f"{SWEEP.wildcard_pattern if SWEEP else 'none'}" / "summary.csv",
    params:
        config=STUDY_CONFIG,
        code=stage_code_digest("summarize"),
        fingerprint=study.config_hash("study", "metrics", "sweeps"),
        costs=lambda wc: study.summarize_arguments(study.sweep_comparisons(sweep_point(wc))),
        point=lambda wc: study.sweep_point_arguments(sweep_point(wc)),
    log:
        study.log_path("sweep_point", f"{SWEEP.wildcard_pattern if SWEEP else 'none'}"),
    benchmark:
        study.benchmark_path("sweep_point", f"{SWEEP.wildcard_pattern if SWEEP else 'none'}")
    threads: 1
    resources:
        mem_mb=1000,
    conda:
        ENV
    shell:
        "riverstudy summarize --config {params.config} --comparisons {input.comparisons} "
        "--noise-floor {input.floor} {params.costs} {params.point} --out {output.summary} > {log} 2>&1"


rule sweep_table:
    input:
        sweep_summaries(),
    output:
        table=RESULTS / "tables" / "sweep.csv",
    params:
        config=STUDY_CONFIG,
        code=stage_code_digest("sweep-table"),
        fingerprint=study.config_hash("sweeps"),
    log:
        study.log_path("sweep_table", "study"),
    benchmark:
        study.benchmark_path("sweep_table", "study")
    threads: 1
    resources:
        mem_mb=1000,
    conda:
        ENV
    shell:
        "riverstudy sweep-table --config {params.config} --summaries {input} "
        "--out {output.table} > {log} 2>&1"
