# Stage 1: river terrains (base and every deformation) and their renders.


rule terrain:
    output:
        terrain=RESULTS / "terrain" / "{terrain}.h5",
        mesh=RESULTS / "terrain" / "{terrain}.vtp",
    params:
        config=STUDY_CONFIG,
        fingerprint=config_hash("study", "terrain", "deformations"),
    log:
        log_path("terrain", "{terrain}"),
    benchmark:
        benchmark_path("terrain", "{terrain}")
    threads: 1
    conda:
        ENV
    resources:
        mem_mb=1000,
    shell:
        "riverstudy terrain --config {params.config} --name {wildcards.terrain} "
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
        fingerprint=config_hash("render"),
    log:
        log_path("render_terrain", "{terrain}"),
    benchmark:
        benchmark_path("render_terrain", "{terrain}")
    threads: 1
    conda:
        ENV
    resources:
        mem_mb=2000,
    shell:
        "riverstudy render-terrain --config {params.config} --terrain {input} "
        "--title 'terrain: {wildcards.terrain}' --out {output} > {log} 2>&1"
