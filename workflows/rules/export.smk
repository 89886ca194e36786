# Optional stage: exports of any stored or deformed particle sequence for Blender, Houdini and
# Omniverse (not part of `rule all`; ask for the files). {run} is the sequence's path under
# results/<study>/ without .h5, e.g.
#   snakemake --cores 2 results/quick/export/deform/bend/A/points.usdc
#   snakemake --cores 2 results/quick/export/sim/base/high-seed1/surface-obj


rule export_frames:
    input:
        RESULTS / "{run}.h5",
    output:
        directory(RESULTS / "export" / "{run}" / "{kind}"),
    wildcard_constraints:
        run=r"(sim|deform)/.+",
        kind=r"points-ply|surface-obj|surface-ply",
    params:
        config=STUDY_CONFIG,
        code=stage_code_digest("export"),
        fingerprint=study.config_hash("render", "simulation"),
    log:
        study.log_path("export", "{run}/{kind}"),
    benchmark:
        study.benchmark_path("export", "{run}/{kind}")
    threads: 1
    resources:
        mem_mb=4000,
    conda:
        ENV
    shell:
        "riverstudy export --config {params.config} --input {input} --kind {wildcards.kind} --out {output} > {log} 2>&1"


rule export_usd:
    input:
        RESULTS / "{run}.h5",
    output:
        RESULTS / "export" / "{run}" / "points.usdc",
    wildcard_constraints:
        run=r"(sim|deform)/.+",
    params:
        config=STUDY_CONFIG,
        code=stage_code_digest("export"),
        fingerprint=study.config_hash("simulation"),
    log:
        study.log_path("export", "{run}/points-usd"),
    benchmark:
        study.benchmark_path("export", "{run}/points-usd")
    threads: 1
    resources:
        mem_mb=2000,
    conda:
        ENV
    shell:
        "riverstudy export --config {params.config} --input {input} --kind points-usd --out {output} > {log} 2>&1"


# method A's field as VTK image data, for ParaView; asked for by name, e.g.
#   snakemake --cores 2 results/quick/export/deform/bend/A/field.vti
rule export_field:
    input:
        RESULTS / "deform" / "{deformation}" / "{stem}-field.h5",
    output:
        RESULTS / "export" / "deform" / "{deformation}" / "{stem}" / "field.vti",
    params:
        config=STUDY_CONFIG,
        code=stage_code_digest("export"),
    log:
        study.log_path("export", "deform/{deformation}/{stem}/field-vti"),
    benchmark:
        study.benchmark_path("export", "deform/{deformation}/{stem}/field-vti")
    threads: 1
    resources:
        mem_mb=2000,
    conda:
        ENV
    shell:
        "riverstudy export --config {params.config} --input {input} --kind field-vti --out {output} > {log} 2>&1"
