# Stage 1: river terrains (base, every deformation and sweep variants) and their renders.


rule terrain:
    input:
        terrain_source_files,
    output:
        terrain=RESULTS / "terrain" / "{terrain}.h5",
        mesh=RESULTS / "terrain" / "{terrain}.vtp",
    params:
        config=STUDY_CONFIG,
        code=stage_code_digest("terrain"),
        fingerprint=study.config_hash("study", "terrain", "deformations"),
        name=lambda wc: split_variant(wc.terrain)[0],
        overrides=lambda wc: set_arguments(wc.terrain, split_variant(wc.terrain)[0]),
    log:
        study.log_path("terrain", "{terrain}"),
    benchmark:
        study.benchmark_path("terrain", "{terrain}")
    threads: 1
    resources:
        mem_mb=1000,
    conda:
        ENV
    shell:
        "riverstudy terrain --config {params.config} {params.overrides} --name {params.name} "
        "--out {output.terrain} --mesh {output.mesh} > {log} 2>&1"


rule render_terrain:
    input:
        RESULTS / "terrain" / "{terrain}.h5",
    output:
        report(
            RESULTS / "figures" / "terrain_{terrain}.png",
            caption="../report/terrain.rst",
            category="Terrains",
        ),
    params:
        config=STUDY_CONFIG,
        code=stage_code_digest("render-terrain"),
        fingerprint=study.config_hash("render"),
    log:
        study.log_path("render_terrain", "{terrain}"),
    benchmark:
        study.benchmark_path("render_terrain", "{terrain}")
    threads: 1
    resources:
        mem_mb=2000,
    conda:
        ENV
    shell:
        "riverstudy render-terrain --config {params.config} --terrain {input} "
        "--title 'terrain: {wildcards.terrain}' --out {output} > {log} 2>&1"
