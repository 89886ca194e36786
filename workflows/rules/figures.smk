# Stage 6: tables and figures — the paper's Table 1 and Figures 5-7, speed versus accuracy,
# width profiles, sweeps and stability maps.


rule figure_scenes:
    input:
        base=study.terrain_file("base"),
        deformed=RESULTS / "terrain" / "{deformation}.h5",
        reference=study.reference_run(),
        target=lambda wc: study.target_run(wc.deformation),
        method_a=RESULTS / "deform" / "{deformation}" / "A.h5",
        method_b=RESULTS / "deform" / "{deformation}" / "B.h5",
        truth=lambda wc: study.truth_run(wc.deformation),
        extras=lambda wc: list(study.extra_results(wc.deformation).values()),
    output:
        fig6=report(RESULTS / "figures" / "fig6_{deformation}.png", caption="../report/fig6.rst", category="Figures 6-7"),
        fig7=report(RESULTS / "figures" / "fig7_{deformation}.png", caption="../report/fig7.rst", category="Figures 6-7"),
    params:
        config=STUDY_CONFIG,
        code=stage_code_digest("figure-scenes"),
        fingerprint=study.config_hash("render"),
        extras=lambda wc: " ".join(f"--extra {m}={p}" for m, p in study.extra_results(wc.deformation).items()),
    log:
        study.log_path("figure_scenes", "{deformation}"),
    benchmark:
        study.benchmark_path("figure_scenes", "{deformation}")
    threads: 1
    resources:
        mem_mb=4000,
    conda:
        ENV
    shell:
        "riverstudy figure-scenes --config {params.config} --base-terrain {input.base} "
        "--deformed-terrain {input.deformed} --reference {input.reference} --target {input.target} "
        "--method-a {input.method_a} --method-b {input.method_b} --truth {input.truth} {params.extras} "
        "--fig6 {output.fig6} --fig7 {output.fig7} > {log} 2>&1"


rule figure_groups:
    input:
        groups=RESULTS / "deform" / "{deformation}" / "B-groups.csv",
        flow=RESULTS / "deform" / "{deformation}" / "B-flow-groups.csv",
        base=study.terrain_file("base"),
        deformed=RESULTS / "terrain" / "{deformation}.h5",
    output:
        report(RESULTS / "figures" / "fig5_{deformation}.png", caption="../report/fig5.rst", category="Method B"),
    params:
        config=STUDY_CONFIG,
        code=stage_code_digest("figure-groups"),
        fingerprint=study.config_hash("render"),
    log:
        study.log_path("figure_groups", "{deformation}"),
    benchmark:
        study.benchmark_path("figure_groups", "{deformation}")
    threads: 1
    resources:
        mem_mb=1000,
    conda:
        ENV
    shell:
        "riverstudy figure-groups --config {params.config} --groups {input.groups} --groups-flow {input.flow} "
        "--base-terrain {input.base} --deformed-terrain {input.deformed} "
        "--title 'method B groups: {wildcards.deformation}' --out {output} > {log} 2>&1"


rule figure_width:
    input:
        profiles=lambda wc: study.profile_tables(wc.deformation),
        floor=RESULTS / "metrics" / "{deformation}" / "floor_profile.csv",
    output:
        report(RESULTS / "figures" / "width_{deformation}.png", caption="../report/width.rst", category="Accuracy"),
    params:
        config=STUDY_CONFIG,
        code=stage_code_digest("figure-width"),
        fingerprint=study.config_hash("render"),
    log:
        study.log_path("figure_width", "{deformation}"),
    benchmark:
        study.benchmark_path("figure_width", "{deformation}")
    threads: 1
    resources:
        mem_mb=1000,
    conda:
        ENV
    shell:
        "riverstudy figure-width --config {params.config} --profiles {input.profiles} "
        "--noise-floor {input.floor} --terrain {wildcards.deformation} "
        "--title 'flow width along the channel: {wildcards.deformation}' --out {output} > {log} 2>&1"


rule figure_accuracy:
    input:
        RESULTS / "tables" / "summary.csv",
    output:
        report(RESULTS / "figures" / "speed_accuracy.png", caption="../report/speed_accuracy.rst", category="Accuracy"),
    params:
        config=STUDY_CONFIG,
        code=stage_code_digest("figure-accuracy"),
        fingerprint=study.config_hash("render", "metrics"),
    log:
        study.log_path("figure_accuracy", "study"),
    benchmark:
        study.benchmark_path("figure_accuracy", "study")
    threads: 1
    resources:
        mem_mb=1000,
    conda:
        ENV
    shell:
        "riverstudy figure-accuracy --config {params.config} --summary {input} "
        "--title 'speed versus accuracy' --out {output} > {log} 2>&1"


rule table1:
    input:
        summary=RESULTS / "tables" / "summary.csv",
        timings=RESULTS / "tables" / "stage_timings.csv",
    output:
        csv=report(RESULTS / "tables" / "table1.csv", caption="../report/table1.rst", category="Table 1"),
        markdown=RESULTS / "tables" / "table1.md",
        latex=RESULTS / "tables" / "table1.tex",
    params:
        config=STUDY_CONFIG,
        code=stage_code_digest("table1"),
        fingerprint=study.config_hash("simulation"),
        stem=RESULTS / "tables" / "table1",
        terrain=study.first_deformation,
    log:
        study.log_path("table1", "study"),
    benchmark:
        study.benchmark_path("table1", "study")
    threads: 1
    resources:
        mem_mb=1000,
    conda:
        ENV
    shell:
        "riverstudy table1 --config {params.config} --summary {input.summary} --timings {input.timings} "
        "--terrain {params.terrain} --out {params.stem} > {log} 2>&1"


rule figure_sweep:
    input:
        RESULTS / "tables" / "sweep.csv",
    output:
        report(RESULTS / "figures" / "sweep.png", caption="../report/sweep.rst", category="Sweeps"),
    params:
        config=STUDY_CONFIG,
        code=stage_code_digest("figure-sweep"),
        fingerprint=study.config_hash("render", "metrics"),
    log:
        study.log_path("figure_sweep", "study"),
    benchmark:
        study.benchmark_path("figure_sweep", "study")
    threads: 1
    resources:
        mem_mb=1000,
    conda:
        ENV
    shell:
        "riverstudy figure-sweep --config {params.config} --sweep {input} "
        "--title 'one-at-a-time parameter sweeps' --out {output} > {log} 2>&1"


rule figure_stability:
    input:
        RESULTS / "tables" / "sweep.csv",
    output:
        figure=report(RESULTS / "figures" / "stability.png", caption="../report/stability.rst", category="Sweeps"),
        points=RESULTS / "tables" / "stability.csv",
        onsets=report(RESULTS / "tables" / "stability_onsets.csv", caption="../report/onsets.rst", category="Sweeps"),
        brackets=RESULTS / "tables" / "stability_brackets.csv",
    params:
        config=STUDY_CONFIG,
        code=stage_code_digest("figure-stability"),
        fingerprint=study.config_hash("render", "metrics", "sweeps"),
    log:
        study.log_path("figure_stability", "study"),
    benchmark:
        study.benchmark_path("figure_stability", "study")
    threads: 1
    resources:
        mem_mb=1000,
    conda:
        ENV
    shell:
        "riverstudy figure-stability --config {params.config} --sweep {input} "
        "--title 'stability map: error against deformation strength' "
        "--out {output.figure} --points {output.points} --onsets {output.onsets} --brackets {output.brackets} "
        "> {log} 2>&1"


rule report:
    input:
        template=REPORT_TEMPLATE,
        partials=REPORT_PARTIALS,
        tables=lambda wc: list(study.report_tables().values()),
        figures=lambda wc: list(study.report_figures().values()),
    output:
        markdown=RESULTS / "report" / "study.md",
        html=RESULTS / "report" / "study.html",  # not in `snakemake --report`: it embeds every figure again
    params:
        config=STUDY_CONFIG,
        code=stage_code_digest("report"),
        fingerprint=study.config_hash("study", "metrics", "render"),
        tables=lambda wc: " ".join(f"{name}={path}" for name, path in study.report_tables().items()),
        figures=lambda wc: " ".join(f"{name}={path}" for name, path in study.report_figures().items()),
    log:
        study.log_path("report", "study"),
    benchmark:
        study.benchmark_path("report", "study")
    threads: 1
    resources:
        mem_mb=1000,
    conda:
        ENV
    shell:
        "riverstudy report --config {params.config} --template {input.template} "
        "--table {params.tables} --figure {params.figures} "
        "--out-markdown {output.markdown} --out-html {output.html} > {log} 2>&1"


# The effective config as a result of the run: the "Configuration" section of `snakemake --report`.
rule effective_config:
    input:
        str(STUDY_CONFIG),
    output:
        report(RESULTS / "report" / "config.yaml", caption="../report/config.rst", category="Configuration"),
    log:
        study.log_path("effective_config", "study"),
    threads: 1
    resources:
        mem_mb=200,
    conda:
        ENV
    shell:
        "cp {input} {output} 2> {log}"


rule report_pdf:
    input:
        RESULTS / "report" / "study.html",
    output:
        RESULTS / "report" / "study.pdf",
    params:
        config=STUDY_CONFIG,
        code=stage_code_digest("report-pdf"),
    log:
        study.log_path("report_pdf", "study"),
    benchmark:
        study.benchmark_path("report_pdf", "study")
    threads: 1
    resources:
        mem_mb=1500,
    conda:
        ENV
    shell:
        "riverstudy report-pdf --config {params.config} --html {input} --out {output} > {log} 2>&1"
