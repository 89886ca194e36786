"""``Study``: the products of one study, their paths under a results root, the comparisons
and what each label costs, from the validated config (the workflow's rules call it)."""

from __future__ import annotations

import functools
import json
from pathlib import Path

from riverstudy.io.provenance import short_digest
from riverstudy.study.names import (METHOD_STEMS, core_stem, display, floor_pair, floor_stems, is_corrected, is_method,
                                    label_of, method_of, method_stem, replicate_stem, split_replicate, split_variant,
                                    variant)
from riverstudy.study.sweeps import LEVEL_KEY as HIGH_RADIUS
from riverstudy.study.sweeps import SWEPT_KEYS, point_deformation, variant_values

# Benchmarks of the stages a label's cost is made of: rule name -> prefix of its readable name
SIMULATE, FIELD, PCA, TRANSFER = "simulate", "deform_field", "deform_pca", "deform_transfer"
CORRECT_TRANSFER = "correct_transfer"  # C+: C's stored output corrected in a job of its own
STAGE_PREFIXES = {SIMULATE: "sim", FIELD: "field", PCA: "pca", TRANSFER: "transfer", CORRECT_TRANSFER: "corr"}
TARGET_METHODS = {"B": PCA, "B-flow": PCA, "C": TRANSFER}  # methods fitted to the low-res target: their stage
CONFIG_DIGEST_LENGTH = 16  # hex digits of the effective config's SHA-256 in its file name


class ConfigParam:
    """The effective config's path as a rule's ``config`` param: the shell command gets the path
    (``str``), while Snakemake's params rerun trigger skips the value (it records only builtin types),
    so a rule re-runs when the config sections it reads change (its ``fingerprint`` param), not
    whenever the file name - the digest of the whole config - does."""

    def __init__(self, path: Path | str):
        self.path = str(path)

    def __str__(self) -> str:
        return self.path

    def __fspath__(self) -> str:
        return self.path

    def __repr__(self) -> str:
        return f"ConfigParam({self.path!r})"


class Study:
    """One study: ``config`` (validated, defaults filled) with its results under ``results``."""

    def __init__(self, config: dict, results: Path | str):
        self.config = config
        self.results = Path(results)
        seeds = config["simulation"]["seeds"]
        self.reference_seed = seeds["reference"]
        self.target_seed = seeds["target"]
        self.ground_truth_seeds = list(seeds["ground_truth"])
        self.truth_seed, self.floor_seed = self.ground_truth_seeds[:2]
        self.floor_stems = floor_stems(self.ground_truth_seeds)  # every pair of ground-truth seeds
        self.replicate_seeds = list(seeds["replicates"])
        clash = sorted(set(self.replicate_seeds) & {self.reference_seed, self.target_seed})
        if clash:
            raise ValueError(f"simulation.seeds.replicates {self.replicate_seeds} repeats the reference or target "
                             f"seed {clash}: a replicate must come from inputs of other seeds")
        self.methods = config["study"]["methods"]
        self.baselines = config["study"]["baselines"]
        self.deformations = sorted(config["deformations"])
        self.terrains = ["base"] + self.deformations
        self.first_deformation = self.deformations[0]
        self.compared = [METHOD_STEMS[m] for m in self.methods] + list(self.baselines)  # stems of every label
        self.comparisons = [(d, stem) for d in self.deformations for stem in self.compared]
        # every label again from inputs of each replicate seed (reference and target runs)
        self.replicate_comparisons = [(d, replicate_stem(stem, seed)) for d, stem in self.comparisons
                                      for seed in self.replicate_seeds]
        self.has_sweep = bool(config["sweeps"]["table"])
        scaling = config["scaling"]
        # the scaling study's levels run here, coarsest first (the last is the finest: its ground truth
        # is what every level's is compared with); the cluster levels join them when asked to
        self.levels = sorted(scaling["levels"] + (scaling["cluster_levels"] if scaling["run_cluster_levels"] else []),
                             reverse=True)
        self.has_scaling = bool(self.levels)
        # per-deformation figures; Figure 5 needs both B variants, Figures 6-7 A and B
        self.figure_kinds = ["width"] + (["fig6", "fig7"] if {"A", "B"} <= set(self.methods) else []) + (
            ["fig5"] if {"B", "B-flow"} <= set(self.methods) else [])

    @classmethod
    def from_config(cls, config: dict, results_root: Path | str = "results") -> "Study":
        """The study with its results under ``<results_root>/<study.name>``."""
        return cls(config, Path(results_root) / config["study"]["name"])

    # ------------------------------------------------------------------ config and rules
    def _config_text(self) -> str:
        import yaml

        return yaml.safe_dump(self.config, sort_keys=True)

    @property
    def config_file(self) -> Path:
        """The effective config every stage CLI of this study reads: ``configs/<digest>.yaml``, named
        by its content, so a file a running job reads is never rewritten (another invocation with an
        edited config, even ``snakemake -n``, writes a file of another name)."""
        return self.results / "configs" / f"{short_digest(self._config_text().encode(), CONFIG_DIGEST_LENGTH)}.yaml"

    def config_param(self) -> ConfigParam:
        """``write_config``'s path for the rules' params (see ``ConfigParam``)."""
        return ConfigParam(self.write_config())

    def write_config(self) -> Path:
        """Write ``config_file`` unless it exists (same name, same content: it is never rewritten)."""
        from riverstudy.io.atomic import write_text_atomic

        path = self.config_file
        if not path.exists():
            write_text_atomic(path, self._config_text())
        return path

    def config_hash(self, *sections: str) -> str:
        """Fingerprint of the config sections a rule depends on (a params rerun trigger)."""
        subset = {name: self.config.get(name) for name in sections}
        return short_digest(json.dumps(subset, sort_keys=True).encode())

    def method_fingerprint(self, stem: str, section: str) -> str:
        """A method stage depends on its section; its corrected variant also on what the correction reads."""
        extra = ("simulation", "correction", "metrics") if is_corrected(stem) else ()
        return self.config_hash("study", section, *extra)

    def simulation_priority(self, resolution: str) -> float:
        """Snakemake priority of a simulation: its expected cost relative to a run at the coarsest radius.

        A run's cost grows as N x steps ~ r^-4, so the finest runs get the highest priority and
        start first (longest job first). With one thread per job and several jobs side by side
        (the scaling study) this keeps the longest runs off the end of the study, where they
        would run alone on one core. ``resolution`` is the rule's wildcard ('low', 'high',
        'high@high_radius=0.0025', 'low@target_radius=0.03').
        """
        base, values = split_variant(resolution)
        radii = self.config["simulation"]["resolutions"]
        key = next((swept.name for swept in SWEPT_KEYS if swept.config_key == f"simulation.resolutions.{base}"), None)
        radius = float(values.get(key, radii[base]))
        return (max(radii.values()) / radius) ** 4

    def log_path(self, rule: str, pattern: str) -> str:
        return str(self.results / "logs" / rule / f"{pattern}.log")

    def benchmark_path(self, rule: str, pattern: str) -> str:
        return str(self.results / "benchmarks" / rule / f"{pattern}.tsv")

    # ------------------------------------------------------------------ products
    def terrain_file(self, name: str) -> Path:
        return self.results / "terrain" / f"{name}.h5"

    def sim_path(self, terrain: str, resolution: str, seed: int, ext: str = "h5") -> Path:
        return self.results / "sim" / terrain / f"{resolution}-seed{seed}.{ext}"

    @staticmethod
    def high_run(stem: str = "") -> str:
        """The high-res run a label depends on: 'high', or at a scaling level 'high@high_radius=r'."""
        return variant("high", split_variant(core_stem(split_replicate(stem)[0]))[1], "high")

    def reference_run(self, stem: str = "") -> Path:
        """The stored high-res run on the base terrain a method deforms (a replicate's: its seed's; at the
        stem's scaling level, if any)."""
        seed = split_replicate(stem)[1] if stem else None
        return self.sim_path("base", self.high_run(stem), self.reference_seed if seed is None else seed)

    def truth_run(self, deformation: str, seed: int | None = None, stem: str = "") -> Path:
        """The ground truth a label (``stem``; its level, if any) is compared with."""
        return self.sim_path(deformation, self.high_run(stem), self.truth_seed if seed is None else seed)

    def target_run(self, deformation: str, resolution: str = "low") -> Path:
        """The low-res target run (``resolution`` a low-res variant, or a replicate 'low-r<seed>')."""
        resolution, seed = split_replicate(resolution)
        return self.sim_path(deformation, resolution, self.target_seed if seed is None else seed)

    def deform_path(self, deformation: str, stem: str, suffix: str = ".h5") -> Path:
        return self.results / "deform" / deformation / f"{stem}{suffix}"

    @staticmethod
    def target_of(stem: str) -> str:
        """The low-res target run a method-B or -C variant (or the low baseline) was fitted to (with its
        replicate part: 'B-r11' was fitted to 'low-r11')."""
        unreplicated, seed = split_replicate(stem)
        target = variant("low", split_variant(core_stem(unreplicated))[1], "low")
        return target if seed is None else f"{target}-r{seed}"

    def comparison_truth(self, deformation: str, stem: str) -> Path:
        """The ground truth a label is compared with: the first ground-truth seed's run, or for a
        further noise-floor pair 'floor-<a>-<b>' seed a's."""
        pair = floor_pair(stem)
        return self.truth_run(deformation, pair[0] if pair else None, stem)

    def candidate_run(self, deformation: str, stem: str) -> Path:
        """The particle sequence a label compares with the ground truth."""
        pair = floor_pair(stem)
        if pair:
            return self.truth_run(deformation, pair[1], stem)
        if is_method(stem):
            return self.deform_path(deformation, stem)
        unreplicated, seed = split_replicate(stem)
        base, values = split_variant(core_stem(unreplicated))
        if base in ("low", "medium"):  # keeps only the keys its run depends on (not a level's radius)
            run = variant(base, values, base)
            return self.target_run(deformation, run if seed is None else replicate_stem(run, seed))
        # the noise floor: the second ground-truth seed; 'truth': the first (compared with the finest level's)
        return self.truth_run(deformation, self.truth_seed if base == "truth" else self.floor_seed, stem)

    def method_diagnostics(self, deformation: str, stem: str) -> list[Path]:
        return [self.deform_path(deformation, stem, ".json")] if is_method(stem) else []

    def metrics_table(self, deformation: str, stem: str) -> Path:
        return self.results / "metrics" / deformation / f"{stem}.csv"

    def profile_tables(self, deformation: str) -> list[Path]:
        return [self.results / "metrics" / deformation / f"{stem}_profile.csv" for stem in self.compared]

    def extra_results(self, deformation: str) -> dict[str, Path]:
        """Figure 7's extra panels: the variants beyond the paper's A and B."""
        return {m: self.deform_path(deformation, METHOD_STEMS[m]) for m in ("B-flow", "A+", "B+", "C", "C+")
                if m in self.methods}

    # ------------------------------------------------------------------ costs
    @staticmethod
    def method_rule(stem: str) -> str:
        """The rule whose job writes a method stem's result: the method's own stage (A+ and B+ correct
        in it), except C+, which corrects C's stored output in a job of its own."""
        base = method_of(stem)
        if base == "C" and is_corrected(stem):
            return CORRECT_TRANSFER
        return FIELD if base == "A" else TARGET_METHODS[base]

    def stage_costs(self, deformation: str, stem: str) -> list[str]:
        """Benchmark files whose wall times add up to the cost of one label (the reference is stored, free)."""
        d, core = deformation, core_stem(stem)
        base = method_of(stem)
        if base != "A" and base not in TARGET_METHODS:  # the baselines: their own run as it is
            return [self.benchmark_path(SIMULATE, f"{d}/{self.candidate_run(d, stem).stem}")]
        rule = self.method_rule(stem)
        own = self.benchmark_path(rule, f"{d}/{stem}")
        if base == "A":
            return [own]
        target = self.benchmark_path(SIMULATE, f"{d}/{self.target_of(core)}-seed{self.target_seed}")
        carried = [self.benchmark_path(TRANSFER, f"{d}/{core}")] if rule == CORRECT_TRANSFER else []
        return [target, *carried, own]

    def truth_cost(self, deformation: str, stem: str = "") -> str:
        """The high-res re-simulation's benchmark (at the level ``stem`` carries, if any)."""
        return self.benchmark_path(SIMULATE, f"{deformation}/{self.truth_run(deformation, stem=stem).stem}")

    def stage_name(self, path) -> str | None:
        """Readable name of a stage benchmark ('sim_low_bend', 'pca_B_bend'), for the timing tables.

        Variant stages (sweeps) have none (None: they keep their path): their names would carry '=' signs.
        """
        stage, *parts = Path(path).relative_to(self.results / "benchmarks").with_suffix("").parts
        if "@" in str(path):
            return None
        terrain, run = parts
        if stage == SIMULATE:
            return f"sim_{run.split('-seed')[0]}_{terrain}"
        prefix = STAGE_PREFIXES[stage]
        return f"{prefix}_{terrain}" if stage == FIELD and run == "A" else f"{prefix}_{run}_{terrain}"

    def summarize_arguments(self, comparisons) -> str:
        """--benchmarks, --cost and --truth-cost options for (deformation, stem) comparisons."""
        paths = sorted({str(p) for d, stem in comparisons for p in self.stage_costs(d, stem)}
                       | {str(self.truth_cost(d, stem)) for d, stem in comparisons})
        names = {path: self.stage_name(path) for path in paths}

        def named(path):
            return names[str(path)] or str(path)

        costs = [f"'{label_of(d, stem)}={'+'.join(named(p) for p in self.stage_costs(d, stem))}'"
                 for d, stem in comparisons]
        truths = sorted({f"{display(d)}={named(self.truth_cost(d, stem))}" for d, stem in comparisons})
        benchmarks = [f"{name}={path}" for path, name in names.items() if name]
        return " ".join(["--benchmarks", *benchmarks, "--cost", *costs, "--truth-cost", *truths])

    def summarize_inputs(self, comparisons) -> dict[str, list]:
        return {
            "comparisons": [self.metrics_table(d, stem) for d, stem in comparisons],
            "benchmarks": sorted({path for d, stem in comparisons for path in self.stage_costs(d, stem)}
                                 | {self.truth_cost(d, stem) for d, stem in comparisons}),
        }

    # ------------------------------------------------------------------ sweeps
    def sweep_comparisons(self, point: dict) -> list[tuple[str, str]]:
        """(terrain, stem) of every label at a sweep point: the sweep's methods and the low-res run."""
        values = variant_values(point, self.config)
        terrain = variant(point_deformation(point, self.config), values, "terrain")
        stems = [method_stem(method, values) for method in self.config["sweeps"]["methods"]]
        stems.append(variant("low", values, "low"))
        if self.config["sweeps"]["medium_reference"]:  # the stability map's second reference line
            stems.append("medium")
        return [(terrain, stem) for stem in stems]

    def sweep_point_inputs(self, point: dict) -> dict[str, list | Path]:
        comparisons = self.sweep_comparisons(point)
        return self.summarize_inputs(comparisons) | {"floor": self.floor_tables(comparisons[0][0])}

    def floor_tables(self, deformation: str) -> list[Path]:
        """The noise-floor comparisons of a terrain: one per pair of ground-truth seeds."""
        return [self.metrics_table(deformation, stem) for stem in self.floor_stems]

    @staticmethod
    def sweep_point_arguments(point: dict) -> str:
        """``--sweep-point`` options: the point's values, which its summary carries as columns."""
        return " ".join(["--sweep-point", *(f"{key}={value}" for key, value in point.items())])

    def sweep_summary(self, pattern: str) -> Path:
        return self.results / "sweep" / pattern / "summary.csv"

    # ------------------------------------------------------------------ scaling levels
    @staticmethod
    def level_name(radius: float) -> str:
        """A level in paths and wildcards: its radius as '%g' (the variant values' format)."""
        return format(float(radius), "g")

    def level_values(self, radius: float) -> dict[str, str]:
        """The variant values of a level: {} at the study's own radius, else {'high_radius': '<r>'}."""
        return variant_values({HIGH_RADIUS: radius}, self.config)

    @staticmethod
    def _carrying(base: str, values: dict[str, str]) -> str:
        """A label stem carrying every value (a baseline's metrics at a level depend on the level's
        ground truth, though its run does not: 'low@high_radius=0.005' compares sim/…/low-seed…)."""
        return base + "".join(f"@{key}={value}" for key, value in values.items())

    @property
    def finest_level(self) -> float:
        return self.levels[-1]

    def level_comparisons(self, radius: float) -> list[tuple[str, str]]:
        """(deformation, stem) of every method and baseline at a level, against that level's ground truth."""
        values = self.level_values(radius)
        stems = [method_stem(m, values) for m in self.methods] + [self._carrying(b, values) for b in self.baselines]
        return [(d, stem) for d in self.deformations for stem in stems]

    def level_floor(self, radius: float) -> str:
        """The noise-floor stem of a level (its two ground-truth seeds against each other)."""
        return self._carrying("floor", self.level_values(radius))

    def level_inputs(self, radius: float) -> dict[str, list]:
        floor = self.level_floor(radius)
        return self.summarize_inputs(self.level_comparisons(radius)) | {
            "floors": [self.metrics_table(d, floor) for d in self.deformations]}

    def level_summary(self, radius: float) -> Path:
        return self.results / "scaling" / f"level-{self.level_name(radius)}" / "summary.csv"

    def finest_comparisons(self, radius: float) -> list[tuple[str, str]]:
        """(deformation, stem) compared with the *finest* level's ground truth: every label of the level
        and, below the finest, the level's own ground truth ('truth')."""
        truths = [] if radius == self.finest_level else [
            (d, self._carrying("truth", self.level_values(radius))) for d in self.deformations]
        return self.level_comparisons(radius) + truths

    def finest_truth(self, deformation: str) -> Path:
        return self.truth_run(deformation, stem=self._carrying("truth", self.level_values(self.finest_level)))

    def finest_truth_digest(self, deformation: str) -> Path:
        """The finest truth's own per-frame measures, read by every comparison with it (rule truth_digest)."""
        return self.results / "metrics-finest" / deformation / "truth-digest.h5"

    def finest_metrics_table(self, deformation: str, stem: str, radius: float) -> Path:
        """A label against the finest ground truth: at the finest level its ordinary comparison."""
        if radius == self.finest_level:
            return self.metrics_table(deformation, stem)
        return self.results / "metrics-finest" / deformation / f"{stem}.csv"

    def level_reference(self, radius: float) -> Path:
        return self.reference_run(self._carrying("A", self.level_values(radius)))

    def level_stages(self, radius: float) -> list[tuple[str, str, Path]]:
        """(stage kind, benchmark, the run whose particle count the stage's cost is fitted against) of the
        stages a level re-runs: the high-res simulations (reference and both ground-truth seeds), every
        method's own stage (method B's without its target run, which the level does not change) and the
        metrics of method A's comparison (every comparison costs about the same)."""
        values = self.level_values(radius)
        reference = self.level_reference(radius)
        stages = [("simulate-high", self.benchmark_path(SIMULATE, f"base/{reference.stem}"), reference)]
        for d in self.deformations:
            for seed in (self.truth_seed, self.floor_seed):
                run = self.truth_run(d, seed, self._carrying("truth", values))
                stages.append(("simulate-high", self.benchmark_path(SIMULATE, f"{d}/{run.stem}"), run))
            for method in self.methods:
                stem = method_stem(method, values)
                rule = self.method_rule(stem)  # C+'s own job is its correction: C's transport counts under C
                stages.append((f"{STAGE_PREFIXES[rule]}-{method}", self.benchmark_path(rule, f"{d}/{stem}"), reference))
            if "A" in self.methods:
                stem = method_stem("A", values)
                stages.append(("metrics", self.benchmark_path("metrics", f"{d}/{stem}"), self.truth_run(d, stem=stem)))
        return stages

    @functools.cached_property
    def versus_finest(self) -> list[tuple[float, Path]]:
        """(level, table) of every label of every level (and each coarser level's ground truth) against
        the finest ground truth. A label whose run is the same at every level (the low- and medium-res
        baselines: their runs do not depend on the high-res radius) is compared once, by the finest
        level's own comparison, which every level's entry then names."""
        if not self.levels:
            return []
        finest = {(d, self.candidate_run(d, stem)): self.metrics_table(d, stem)
                  for d, stem in self.level_comparisons(self.finest_level)}
        return [(r, finest.get((d, self.candidate_run(d, stem))) or self.finest_metrics_table(d, stem, r))
                for r in self.levels for d, stem in self.finest_comparisons(r)]

    def scaling_arguments(self) -> str:
        """The options of ``riverstudy scaling-table``: every level's summary, its stored reference's
        diagnostics (its particle count), its comparisons with the finest ground truth and its stages'
        benchmarks with the run each is fitted against ('KIND|LEVEL|BENCHMARK|DIAGNOSTICS')."""
        summaries = [str(self.level_summary(r)) for r in self.levels]
        particles = [f"{self.level_name(r)}={self.level_reference(r).with_suffix('.csv')}" for r in self.levels]
        finest = [f"{self.level_name(r)}={table}" for r, table in self.versus_finest]
        stages = [f"'{kind}|{self.level_name(r)}|{bench}|{run.with_suffix('.csv')}'"
                  for r in self.levels for kind, bench, run in self.level_stages(r)]
        references = [f"{self.level_name(r)}={self.level_reference(r)}" for r in self.levels]
        return " ".join(["--levels", *summaries, "--level-particles", *particles, "--level-reference", *references,
                         "--versus-finest", *finest, "--stage", *stages])

    def scaling_inputs(self) -> dict[str, list[str]]:
        stages = [(bench, run) for r in self.levels for _, bench, run in self.level_stages(r)]
        return {
            "summaries": [str(self.level_summary(r)) for r in self.levels],
            "versus_finest": list(dict.fromkeys(str(table) for _, table in self.versus_finest)),
            "references": [str(self.level_reference(r)) for r in self.levels],
            "benchmarks": sorted({str(bench) for bench, _ in stages}),
            "diagnostics": sorted({str(run.with_suffix(".csv")) for _, run in stages}
                                  | {str(self.level_reference(r).with_suffix(".csv")) for r in self.levels}),
        }

    # ------------------------------------------------------------------ tables, figures, report
    def report_tables(self) -> dict[str, Path]:
        tables = {"summary": self.results / "tables" / "summary.csv",
                  "table1": self.results / "tables" / "table1.csv"}
        if self.has_sweep:
            tables |= {name: self.results / "tables" / f"{name}.csv" for name in ("sweep", "stability",
                                                                                   "stability_onsets",
                                                                                   "stability_brackets")}
        if self.has_scaling:
            tables |= self.scaling_tables()
        return tables

    SCALING_TABLES = ("scaling", "convergence", "convergence_order", "cost_fit", "crossover", "projected_levels")
    SCALING_FIGURES = ("convergence", "speedup_scaling")

    def scaling_tables(self) -> dict[str, Path]:
        return {name: self.results / "tables" / f"{name}.csv" for name in self.SCALING_TABLES}

    def scaling_figures(self) -> dict[str, Path]:
        return {name: self.results / "figures" / f"{name}.png" for name in self.SCALING_FIGURES}

    def report_figures(self) -> dict[str, Path]:
        figures = {"terrain_base": self.results / "figures" / "terrain_base.png",
                   "speed_accuracy": self.results / "figures" / "speed_accuracy.png"}
        for kind in self.figure_kinds:
            figures |= {f"{kind}_{d}": self.results / "figures" / f"{kind}_{d}.png" for d in self.deformations}
        if self.has_sweep:
            figures |= {name: self.results / "figures" / f"{name}.png" for name in ("sweep", "stability")}
        if self.has_scaling:
            figures |= self.scaling_figures()
        return figures

