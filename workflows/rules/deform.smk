# Stage 3: deform the stored reference run onto each deformed terrain —
# method A (vector field), method B and B-flow (PCA fit to the low-res target),
# and the incompressibility-corrected variants A+ and B+ ('<stem>-plus': the same method
# with every frame corrected in its own process, so their cost is the method's plus the
# correction's own work, as a user producing A+ or B+ would pay it).


rule deform_field:
    input:
        reference=lambda wc: study.reference_run(wc.stem),  # at the stem's scaling level, if any
        base=study.terrain_file("base"),
        deformed=RESULTS / "terrain" / "{deformation}.h5",
    output:
        run=RESULTS / "deform" / "{deformation}" / "{stem}.h5",
        field=RESULTS / "deform" / "{deformation}" / "{stem}-field.h5",
        diagnostics=RESULTS / "deform" / "{deformation}" / "{stem}.json",
    wildcard_constraints:
        stem=rf"A{REPLICATE_PATTERN}{VARIANT}(-plus)?",
    params:
        config=STUDY_CONFIG,
        code=stage_code_digest("deform-field"),
        fingerprint=lambda wc: study.method_fingerprint(wc.stem, "method_a"),
        overrides=lambda wc: set_arguments(core_stem(wc.stem)),
        correct=lambda wc: correct_option(wc.stem),
    log:
        study.log_path("deform_field", "{deformation}/{stem}"),
    benchmark:
        study.benchmark_path("deform_field", "{deformation}/{stem}")
    threads: THREADS
    resources:
        mem_mb=4000,
    conda:
        ENV
    shell:
        "riverstudy deform-field --config {params.config} {params.overrides} --threads {threads} "
        "--reference {input.reference} --base-terrain {input.base} --deformed-terrain {input.deformed} "
        "--out {output.run} --field {output.field} --diagnostics {output.diagnostics} "
        "{params.correct} > {log} 2>&1"


rule deform_pca:
    input:
        reference=lambda wc: study.reference_run(wc.stem),  # at the stem's scaling level, if any
        target=lambda wc: study.target_run(wc.deformation, study.target_of(wc.stem)),
        base=study.terrain_file("base"),
        deformed=RESULTS / "terrain" / "{deformation}.h5",
    output:
        run=RESULTS / "deform" / "{deformation}" / "{stem}.h5",
        groups=RESULTS / "deform" / "{deformation}" / "{stem}-groups.csv",
        diagnostics=RESULTS / "deform" / "{deformation}" / "{stem}.json",
    wildcard_constraints:
        stem=rf"(B|B-flow){REPLICATE_PATTERN}{VARIANT}(-plus)?",
    params:
        config=STUDY_CONFIG,
        code=stage_code_digest("deform-pca"),
        fingerprint=lambda wc: study.method_fingerprint(wc.stem, "method_b"),
        variant=lambda wc: {"B": "standard", "B-flow": "flow"}[method_of(wc.stem)],
        overrides=lambda wc: set_arguments(core_stem(wc.stem)),
        correct=lambda wc: correct_option(wc.stem),
    log:
        study.log_path("deform_pca", "{deformation}/{stem}"),
    benchmark:
        study.benchmark_path("deform_pca", "{deformation}/{stem}")
    threads: THREADS
    resources:
        mem_mb=4000,
    conda:
        ENV
    shell:
        "riverstudy deform-pca --config {params.config} {params.overrides} --threads {threads} "
        "--reference {input.reference} --target {input.target} "
        "--base-terrain {input.base} --deformed-terrain {input.deformed} --variant {params.variant} "
        "--out {output.run} --groups {output.groups} --diagnostics {output.diagnostics} {params.correct} > {log} 2>&1"


# Method C (beyond the paper): the reference carried onto the low-res target, mass for mass
# (riverstudy.deform.transfer); its cost, like B's, is the target run's plus this stage's.
rule deform_transfer:
    input:
        reference=lambda wc: study.reference_run(wc.stem),
        target=lambda wc: study.target_run(wc.deformation, study.target_of(wc.stem)),
        deformed=RESULTS / "terrain" / "{deformation}.h5",
    output:
        run=RESULTS / "deform" / "{deformation}" / "{stem}.h5",
        diagnostics=RESULTS / "deform" / "{deformation}" / "{stem}.json",
    wildcard_constraints:
        stem=rf"C{REPLICATE_PATTERN}{VARIANT}",
    params:
        config=STUDY_CONFIG,
        code=stage_code_digest("deform-transfer"),
        # method C reads method_a's Laplace solver keys besides its own section
        fingerprint=lambda wc: study.method_fingerprint(wc.stem, "method_c") + study.config_hash("method_a"),
        overrides=lambda wc: set_arguments(core_stem(wc.stem)),
    log:
        study.log_path("deform_transfer", "{deformation}/{stem}"),
    benchmark:
        study.benchmark_path("deform_transfer", "{deformation}/{stem}")
    threads: THREADS
    resources:
        mem_mb=4000,
    conda:
        ENV
    shell:
        "riverstudy deform-transfer --config {params.config} {params.overrides} --threads {threads} "
        "--reference {input.reference} --target {input.target} --deformed-terrain {input.deformed} "
        "--out {output.run} --diagnostics {output.diagnostics} > {log} 2>&1"


# C+ corrects C's stored output in its own job (`riverstudy correct`), so the study pays C's
# transport once for C and C+ (it is most of C's cost); C+'s cost is C's plus this job's, as a user
# correcting a C result would pay it. A+ and B+ correct in their method's process (cheap methods).
rule correct_transfer:
    input:
        run=RESULTS / "deform" / "{deformation}" / "{stem}.h5",
        method=RESULTS / "deform" / "{deformation}" / "{stem}.json",
        deformed=RESULTS / "terrain" / "{deformation}.h5",
    output:
        run=RESULTS / "deform" / "{deformation}" / "{stem}-plus.h5",
        diagnostics=RESULTS / "deform" / "{deformation}" / "{stem}-plus.json",
    wildcard_constraints:
        stem=rf"C{REPLICATE_PATTERN}{VARIANT}",
    params:
        config=STUDY_CONFIG,
        code=stage_code_digest("correct"),
        fingerprint=study.config_hash("study", "simulation", "correction", "metrics"),
    log:
        study.log_path("correct_transfer", "{deformation}/{stem}-plus"),
    benchmark:
        study.benchmark_path("correct_transfer", "{deformation}/{stem}-plus")
    threads: THREADS
    resources:
        mem_mb=4000,
    conda:
        ENV
    shell:
        "riverstudy correct --config {params.config} --threads {threads} --input {input.run} "
        "--method-diagnostics {input.method} --terrain {input.deformed} "
        "--out {output.run} --diagnostics {output.diagnostics} > {log} 2>&1"
