# The repository's pages from results: docs/results.md (the write-up, figures copied to
# docs/figures/) and the README's summary block. Not part of `all`: it writes tracked files
# outside results/, so it runs when asked for (`snakemake --cores all docs`).

DOCS_PAGE = Path(config["docs"]["page"])
DOCS_FIGURES = Path(config["docs"]["figures"])
README_BLOCK = config["docs"]["readme_block"]


rule docs:
    input:
        template=REPORT_TEMPLATE,
        partials=REPORT_PARTIALS,
        summary_template=project_file(config["docs"]["summary_template"]),
        tables=lambda wc: list(study.report_tables().values()),
        figures=lambda wc: list(study.report_figures().values()),
    output:
        page=DOCS_PAGE,
        figures=[DOCS_FIGURES / f"{name}.png" for name in study.report_figures()],
    params:
        config=STUDY_CONFIG,
        code=stage_code_digest("docs"),
        fingerprint=study.config_hash("study", "metrics", "render"),
        tables=lambda wc: " ".join(f"{name}={path}" for name, path in study.report_tables().items()),
        figures=lambda wc: " ".join(f"{name}={path}" for name, path in study.report_figures().items()),
        figures_dir=DOCS_FIGURES,
        readme=f"--readme README.md --block {README_BLOCK}" if README_BLOCK and Path("README.md").exists() else "",
    log:
        study.log_path("docs", "study"),
    benchmark:
        study.benchmark_path("docs", "study")
    threads: 1
    resources:
        mem_mb=1000,
    conda:
        ENV
    shell:
        "riverstudy docs --config {params.config} --template {input.template} "
        "--summary-template {input.summary_template} --table {params.tables} --figure {params.figures} "
        "--out {output.page} --figures-dir {params.figures_dir} {params.readme} > {log} 2>&1"
