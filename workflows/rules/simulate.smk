# Stage 2: SPH simulations — reference (high, base), ground truth (high, deformed, two
# seeds), target (low, deformed) and the medium-resolution baseline.


rule simulate:
    input:
        terrain=RESULTS / "terrain" / "{terrain}.h5",
    output:
        run=RESULTS / "sim" / "{terrain}" / "{resolution}-seed{seed}.h5",
        diagnostics=RESULTS / "sim" / "{terrain}" / "{resolution}-seed{seed}.csv",
    wildcard_constraints:
        resolution="low|medium|high",
        seed=r"\d+",
    params:
        config=STUDY_CONFIG,
        fingerprint=config_hash("study", "terrain", "deformations", "simulation"),
    log:
        log_path("simulate", "{terrain}/{resolution}-seed{seed}"),
    benchmark:
        benchmark_path("simulate", "{terrain}/{resolution}-seed{seed}")
    threads: THREADS
    resources:
        mem_mb=4000,
    conda:
        ENV
    shell:
        "riverstudy simulate --config {params.config} --threads {threads} --terrain {input.terrain} "
        "--resolution {wildcards.resolution} --seed {wildcards.seed} "
        "--out {output.run} --diagnostics {output.diagnostics} > {log} 2>&1"
