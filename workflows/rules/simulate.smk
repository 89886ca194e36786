# Stage 2: SPH simulations — reference (high, base), ground truth (high, deformed, two
# seeds), target (low, deformed) and the medium-resolution baseline.


rule simulate:
    input:
        terrain=RESULTS / "terrain" / "{terrain}.h5",
    output:
        run=RESULTS / "sim" / "{terrain}" / "{resolution}-seed{seed}.h5",
        diagnostics=RESULTS / "sim" / "{terrain}" / "{resolution}-seed{seed}.csv",
    wildcard_constraints:
        resolution=rf"(low|medium|high){VARIANT}",
        seed=r"\d+",
    params:
        config=STUDY_CONFIG,
        code=stage_code_digest("simulate"),
        fingerprint=study.config_hash("study", "simulation"),
        resolution=lambda wc: split_variant(wc.resolution)[0],
        overrides=lambda wc: set_arguments(wc.resolution),
    log:
        study.log_path("simulate", "{terrain}/{resolution}-seed{seed}"),
    benchmark:
        study.benchmark_path("simulate", "{terrain}/{resolution}-seed{seed}")
    threads: THREADS
    # the costliest runs first: beside other jobs (study.threads below the core count) the finest
    # level's runs would otherwise be left for the end and run alone
    priority: lambda wc: study.simulation_priority(wc.resolution)
    resources:
        mem_mb=4000,
    conda:
        ENV
    shell:
        "riverstudy simulate --config {params.config} {params.overrides} --threads {threads} "
        "--terrain {input.terrain} --resolution {params.resolution} --seed {wildcards.seed} "
        "--out {output.run} --diagnostics {output.diagnostics} > {log} 2>&1"


rule validation_tank:
    output:
        run=RESULTS / "validation" / "tank.h5",
        diagnostics=RESULTS / "validation" / "tank.csv",
    params:
        config=STUDY_CONFIG,
        code=stage_code_digest("scene"),
        fingerprint=study.config_hash("simulation"),
    log:
        study.log_path("validation", "tank"),
    benchmark:
        study.benchmark_path("validation", "tank")
    threads: THREADS
    resources:
        mem_mb=4000,
    conda:
        ENV
    shell:
        "riverstudy scene --config {params.config} --threads {threads} --scene tank "
        "--out {output.run} --diagnostics {output.diagnostics} > {log} 2>&1"


rule validation_dambreak:
    output:
        run=RESULTS / "validation" / "dambreak.h5",
        diagnostics=RESULTS / "validation" / "dambreak.csv",
        front=RESULTS / "validation" / "dambreak_front.csv",
    params:
        config=STUDY_CONFIG,
        code=stage_code_digest("scene"),
        fingerprint=study.config_hash("simulation"),
    log:
        study.log_path("validation", "dambreak"),
    benchmark:
        study.benchmark_path("validation", "dambreak")
    threads: THREADS
    resources:
        mem_mb=4000,
    conda:
        ENV
    shell:
        "riverstudy scene --config {params.config} --threads {threads} --scene dambreak "
        "--out {output.run} --diagnostics {output.diagnostics} --front {output.front} > {log} 2>&1"
