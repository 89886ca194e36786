"""The study model (riverstudy.study): variant names, products and their paths, labels, the
cost of every label, the arguments the workflow's rules pass on, and sweep points."""

from __future__ import annotations

import copy
import hashlib
import json
import re
import shlex
from pathlib import Path

import pytest

from riverstudy.config import load_config, validate_config
from riverstudy.io.tables import check_name
from riverstudy.study.model import Study
from riverstudy.study.names import (BASELINE_LABELS, METHOD_STEMS, PRODUCT_KEYS, VARIANT, core_stem, display,
                                    floor_stems, is_method, label_of, method_of, method_stem, replicate_stem,
                                    set_arguments, split_replicate, split_variant, variant)
from riverstudy.study.sweeps import (FAMILY_COLUMN, PARAMETER_NAMES, SWEEP_KEYS, SWEPT_KEYS, check_sweep_columns,
                                     varied_values)

ROOT = Path(__file__).resolve().parents[2]
TINY = ROOT / "workflows" / "config" / "tiny.yaml"
SEEDS = {"reference": 3, "ground_truth": [5, 7], "target": 11}  # all different: a mixed-up seed shows
ALL_VALUES = {"strength": "2", "target_radius": "0.03", "groups": "8", "lattice_spacing": "0.05",
              "correspondences": "300", "high_radius": "0.006"}


@pytest.fixture(scope="module")
def config(tiny_config) -> dict:
    """The tiny study with every method and baseline, distinct seeds and a second sweep family."""
    config = copy.deepcopy(tiny_config)
    config["study"]["methods"] = list(METHOD_STEMS)
    config["study"]["baselines"] = ["low", "medium"]
    config["simulation"]["seeds"] = SEEDS
    config["sweeps"]["methods"] = ["A", "B", "B+"]
    config["deformations"]["wiggle"] = {"strength": 0.5, "change": {"meander_amplitude": 0.02}}
    return validate_config(config)


@pytest.fixture(scope="module")
def study(config, tmp_path_factory) -> Study:
    return Study(config, tmp_path_factory.mktemp("results") / "tiny")


def relative(study: Study, paths) -> list[str]:
    return [Path(p).relative_to(study.results).as_posix() for p in paths]


# ------------------------------------------------------------------------- variant names
@pytest.mark.parametrize("product", sorted(PRODUCT_KEYS))
def test_variant_names_round_trip_and_carry_only_their_products_keys(product):
    base = {"terrain": "bend", "low": "low"}.get(product, product)
    carried = {key: ALL_VALUES[key] for key in PRODUCT_KEYS[product]}
    name = variant(base, ALL_VALUES, product)
    assert split_variant(name) == (base, carried)
    assert re.fullmatch(rf"{re.escape(base)}{VARIANT}", name)
    # the name does not depend on the order the values come in: one product, one file
    assert variant(base, dict(reversed(list(ALL_VALUES.items()))), product) == name
    assert variant(base, {}, product) == base
    other_keys = {key: value for key, value in ALL_VALUES.items() if key not in PRODUCT_KEYS[product]}
    assert variant(base, other_keys, product) == base  # a key it does not depend on is shared


def test_each_product_depends_on_the_keys_its_stage_reads():
    assert PRODUCT_KEYS == {
        "terrain": ("strength",),
        "low": ("target_radius",),
        "medium": (),  # the medium-res baseline keeps its radius at every level
        "high": ("high_radius",),  # the reference and the ground truth: a scaling level
        "A": ("lattice_spacing", "correspondences", "high_radius"),
        "B": ("target_radius", "groups", "high_radius"),
        "B-flow": ("target_radius", "groups", "high_radius"),
        "C": ("target_radius", "high_radius"),
    }
    # every swept key changes at least one product, else sweeping it would change nothing
    assert {key for keys in PRODUCT_KEYS.values() for key in keys} == set(SWEEP_KEYS)


def test_set_arguments_set_the_config_key_of_every_swept_key():
    name = "x" + "".join(f"@{key}={value}" for key, value in ALL_VALUES.items())
    overrides = [part for part in shlex.split(set_arguments(name, "bend")) if part != "--set"]
    config = load_config(TINY, overrides)
    assert config["deformations"]["bend"]["strength"] == 2
    assert config["simulation"]["resolutions"]["low"] == 0.03
    assert config["method_b"]["groups"] == 8
    assert config["method_a"]["lattice_spacing"] == 0.05
    assert config["method_a"]["correspondences"] == 300
    assert config["simulation"]["resolutions"]["high"] == 0.006
    assert set_arguments("B") == ""


def test_the_swept_keys_are_one_list():
    from riverstudy.report import sweep as report_sweep
    from riverstudy.viz import sweep_plot

    assert list(SWEEP_KEYS) == [key.name for key in SWEPT_KEYS] == list(sweep_plot.SWEEP_PARAMETERS)
    assert report_sweep.SWEEP_KEYS is SWEEP_KEYS
    assert set(PARAMETER_NAMES) == set(SWEEP_KEYS)


# ------------------------------------------------------------------------- labels
def test_labels_of_every_method_baseline_and_variant(study):
    assert [label_of("bend", METHOD_STEMS[method]) for method in METHOD_STEMS] == [
        f"bend/{method}" for method in METHOD_STEMS]
    assert [label_of("bend", base) for base in BASELINE_LABELS] == ["bend/low-res", "bend/medium-res",
                                                                    "bend/noise floor", "bend/ground truth"]
    assert label_of("bend", "B@groups=8-plus") == "bend/B+@groups~8"
    assert label_of("bend", "A@lattice_spacing=0.05-plus") == "bend/A+@lattice_spacing~0.05"
    assert label_of("bend@strength=2", "B-flow@target_radius=0.03@groups=8") == \
        "bend@strength~2/B-flow@target_radius~0.03@groups~8"
    assert label_of("bend", "low@target_radius=0.03") == "bend/low-res@target_radius~0.03"
    labels = [label_of(d, stem) for d, stem in study.comparisons + [(d, "floor") for d in study.deformations]]
    assert len(set(labels)) == len(labels) == 2 * 10  # two deformations: 7 methods, 2 baselines, the noise floor
    for label in labels:
        check_name("label", label)  # they go into CSV cells and LABEL=... arguments
        assert "=" not in label


def test_stems_of_corrected_methods():
    assert method_stem("B+", {"groups": "8", "lattice_spacing": "0.05"}) == "B@groups=8-plus"
    assert method_stem("A", {"groups": "8", "lattice_spacing": "0.05"}) == "A@lattice_spacing=0.05"
    assert core_stem("B@groups=8-plus") == "B@groups=8"
    assert is_method("B-flow@groups=8-plus") and not is_method("low@target_radius=0.03")
    assert not is_method("medium") and not is_method("floor")


# ------------------------------------------------------------------------- products and paths
def test_every_label_compares_its_own_run(study):
    d = "bend"
    runs = {stem: relative(study, [study.candidate_run(d, stem)])[0] for stem in study.compared + ["floor"]}
    assert runs == {
        "A": "deform/bend/A.h5", "B": "deform/bend/B.h5", "B-flow": "deform/bend/B-flow.h5",
        "A-plus": "deform/bend/A-plus.h5", "B-plus": "deform/bend/B-plus.h5",
        "C": "deform/bend/C.h5", "C-plus": "deform/bend/C-plus.h5",
        "low": "sim/bend/low-seed11.h5", "medium": "sim/bend/medium-seed11.h5",
        "floor": "sim/bend/high-seed7.h5",  # the second ground-truth seed
    }
    assert relative(study, [study.truth_run(d), study.reference_run()]) == ["sim/bend/high-seed5.h5",
                                                                              "sim/base/high-seed3.h5"]
    assert relative(study, [study.candidate_run(d, "low@target_radius=0.03")]) == [
        "sim/bend/low@target_radius=0.03-seed11.h5"]
    assert relative(study, study.method_diagnostics(d, "B@groups=8-plus")) == ["deform/bend/B@groups=8-plus.json"]
    assert study.method_diagnostics(d, "low") == []


def test_method_b_fits_the_target_run_of_its_own_radius(study):
    assert study.target_of("B") == "low"
    assert study.target_of("B@groups=8-plus") == "low"
    assert study.target_of("B-flow@target_radius=0.03@groups=8") == "low@target_radius=0.03"
    assert relative(study, [study.target_run("bend", study.target_of("B@target_radius=0.03"))]) == [
        "sim/bend/low@target_radius=0.03-seed11.h5"]


# ------------------------------------------------------------------------- costs
def benchmark_of(study: Study, run: Path) -> str:
    """The benchmark of the simulate job that wrote ``run``."""
    return study.benchmark_path("simulate", Path(run).relative_to(study.results / "sim").with_suffix("").as_posix())


@pytest.mark.parametrize("stem, stages", [
    ("A", ["deform_field/bend/A"]),
    ("A-plus", ["deform_field/bend/A-plus"]),  # the correction runs in A's own stage
    ("B", ["simulate/bend/low-seed11", "deform_pca/bend/B"]),
    ("B-plus", ["simulate/bend/low-seed11", "deform_pca/bend/B-plus"]),
    ("B-flow", ["simulate/bend/low-seed11", "deform_pca/bend/B-flow"]),
    ("C", ["simulate/bend/low-seed11", "deform_transfer/bend/C"]),
    # C+ is C's stored output corrected in a job of its own: C's transport, then the correction
    ("C-plus", ["simulate/bend/low-seed11", "deform_transfer/bend/C", "correct_transfer/bend/C-plus"]),
    ("C@target_radius=0.03-plus", ["simulate/bend/low@target_radius=0.03-seed11",
                                   "deform_transfer/bend/C@target_radius=0.03",
                                   "correct_transfer/bend/C@target_radius=0.03-plus"]),
    ("B@target_radius=0.03@groups=8", ["simulate/bend/low@target_radius=0.03-seed11",
                                       "deform_pca/bend/B@target_radius=0.03@groups=8"]),
    ("medium", ["simulate/bend/medium-seed11"]),
    ("low", ["simulate/bend/low-seed11"]),
    ("low@target_radius=0.03", ["simulate/bend/low@target_radius=0.03-seed11"]),
])
def test_stage_costs_of_every_label(study, stem, stages):
    costs = study.stage_costs("bend", stem)
    assert costs == [str(study.results / "benchmarks" / f"{stage}.tsv") for stage in stages]


def test_costs_are_the_benchmarks_of_the_runs_a_label_uses(study):
    """The simulate benchmarks in a cost are those of the very runs the label compares or fits."""
    for stem in ("low", "medium", "low@target_radius=0.03"):
        assert study.stage_costs("bend", stem) == [benchmark_of(study, study.candidate_run("bend", stem))]
    for stem in ("B", "B-flow@target_radius=0.03", "B@groups=8-plus"):
        target = study.target_run("bend", study.target_of(stem))
        assert study.stage_costs("bend", stem)[0] == benchmark_of(study, target)
    assert study.truth_cost("bend") == benchmark_of(study, study.truth_run("bend"))


def test_stage_names(study):
    bench = study.results / "benchmarks"
    names = {path: study.stage_name(bench / f"{path}.tsv") for path in (
        "simulate/bend/low-seed11", "simulate/bend/medium-seed11", "simulate/bend/high-seed5",
        "deform_field/bend/A", "deform_field/bend/A-plus", "deform_pca/bend/B", "deform_pca/bend/B-flow",
        "deform_pca/bend/B-plus", "simulate/bend@strength=2/low-seed11", "deform_pca/bend/B@groups=8",
        "deform_transfer/bend/C", "correct_transfer/bend/C-plus")}
    assert names == {
        "simulate/bend/low-seed11": "sim_low_bend", "simulate/bend/medium-seed11": "sim_medium_bend",
        "simulate/bend/high-seed5": "sim_high_bend", "deform_field/bend/A": "field_bend",
        "deform_field/bend/A-plus": "field_A-plus_bend", "deform_pca/bend/B": "pca_B_bend",
        "deform_pca/bend/B-flow": "pca_B-flow_bend", "deform_pca/bend/B-plus": "pca_B-plus_bend",
        "simulate/bend@strength=2/low-seed11": None, "deform_pca/bend/B@groups=8": None,  # variants keep their path
        "deform_transfer/bend/C": "transfer_C_bend", "correct_transfer/bend/C-plus": "corr_C-plus_bend",
    }
    for name in names.values():
        if name:
            check_name("--benchmarks name", name)


def test_summarize_arguments_of_a_small_study(config, tmp_path):
    small = copy.deepcopy(config)
    small["study"]["methods"] = ["A", "B+"]
    small["study"]["baselines"] = ["low"]
    small["deformations"] = {"bend": config["deformations"]["bend"]}
    study = Study(validate_config(small), Path("results") / "small")
    b = "results/small/benchmarks"
    assert study.comparisons == [("bend", "A"), ("bend", "B-plus"), ("bend", "low")]
    assert shlex.split(study.summarize_arguments(study.comparisons)) == [
        "--benchmarks", f"field_bend={b}/deform_field/bend/A.tsv", f"pca_B-plus_bend={b}/deform_pca/bend/B-plus.tsv",
        f"sim_high_bend={b}/simulate/bend/high-seed5.tsv", f"sim_low_bend={b}/simulate/bend/low-seed11.tsv",
        "--cost", "bend/A=field_bend", "bend/B+=sim_low_bend+pca_B-plus_bend", "bend/low-res=sim_low_bend",
        "--truth-cost", "bend=sim_high_bend"]
    inputs = study.summarize_inputs(study.comparisons)
    assert relative(study, inputs["comparisons"]) == ["metrics/bend/A.csv", "metrics/bend/B-plus.csv",
                                                      "metrics/bend/low.csv"]
    assert relative(study, inputs["benchmarks"]) == [
        "benchmarks/deform_field/bend/A.tsv", "benchmarks/deform_pca/bend/B-plus.tsv",
        "benchmarks/simulate/bend/high-seed5.tsv", "benchmarks/simulate/bend/low-seed11.tsv"]


def test_summarize_arguments_of_a_sweep_point_name_variant_stages_by_path(study):
    comparisons = study.sweep_comparisons({"strength": 2.0, "groups": 6})
    arguments = shlex.split(study.summarize_arguments(comparisons))
    costs = arguments[arguments.index("--cost") + 1:arguments.index("--truth-cost")]
    b = study.results / "benchmarks"
    assert costs[0] == f"bend@strength~2/A={b}/deform_field/bend@strength=2/A.tsv"
    assert arguments[-1] == f"bend@strength~2={b}/simulate/bend@strength=2/high-seed5.tsv"
    assert arguments[:2] == ["--benchmarks", "--cost"]  # every stage is a variant: no names


# ------------------------------------------------------------------------- sweeps
def test_sweep_comparisons_of_sweep_points(study):
    assert study.sweep_comparisons({"strength": 1.0, "groups": 6}) == [  # the study's own point
        ("bend", "A"), ("bend", "B"), ("bend", "B-plus"), ("bend", "low")]
    assert study.sweep_comparisons({"strength": 0.5, "groups": 6}) == [
        ("bend@strength=0.5", "A"), ("bend@strength=0.5", "B"), ("bend@strength=0.5", "B-plus"),
        ("bend@strength=0.5", "low")]
    assert study.sweep_comparisons({"strength": 1.0, "groups": 3, "target_radius": 0.03}) == [
        ("bend", "A"), ("bend", "B@target_radius=0.03@groups=3"), ("bend", "B@target_radius=0.03@groups=3-plus"),
        ("bend", "low@target_radius=0.03")]
    assert study.sweep_comparisons({"lattice_spacing": 0.02}) == [
        ("bend", "A@lattice_spacing=0.02"), ("bend", "B"), ("bend", "B-plus"), ("bend", "low")]
    # a row of another family compares with that family's own strength
    assert study.sweep_comparisons({FAMILY_COLUMN: "wiggle", "strength": 0.5})[0] == ("wiggle", "A")
    assert study.sweep_comparisons({FAMILY_COLUMN: "wiggle", "strength": 1.0})[0] == ("wiggle@strength=1", "A")


def test_medium_reference_adds_the_medium_re_simulation_at_every_sweep_point(config):
    medium = Study(validate_config({**config, "sweeps": {**config["sweeps"], "medium_reference": True}}), "results")
    assert medium.sweep_comparisons({"strength": 0.5, "groups": 6})[-2:] == [
        ("bend@strength=0.5", "low"), ("bend@strength=0.5", "medium")]
    assert medium.candidate_run("bend@strength=0.5", "medium").as_posix().endswith(
        f"sim/bend@strength=0.5/medium-seed{medium.target_seed}.h5")
    assert label_of("bend@strength=0.5", "medium") == "bend@strength~0.5/medium-res"


def test_every_pair_of_ground_truth_seeds_is_a_noise_floor(config):
    seeds = {**config["simulation"]["seeds"], "ground_truth": [4, 5, 6]}
    five = Study(validate_config({**config, "simulation": {**config["simulation"], "seeds": seeds}}), "results")
    assert five.floor_stems == ["floor", "floor-4-6", "floor-5-6"]
    assert (five.truth_seed, five.floor_seed) == (4, 5)
    runs = {stem: (five.candidate_run("bend", stem).name, five.comparison_truth("bend", stem).name)
            for stem in five.floor_stems}
    assert runs == {"floor": ("high-seed5.h5", "high-seed4.h5"), "floor-4-6": ("high-seed6.h5", "high-seed4.h5"),
                    "floor-5-6": ("high-seed6.h5", "high-seed5.h5")}
    assert five.comparison_truth("bend", "B").name == "high-seed4.h5"  # every label is compared with the first
    assert [label_of("bend", stem) for stem in five.floor_stems] == [
        "bend/noise floor", "bend/noise floor 4-6", "bend/noise floor 5-6"]
    assert relative(five, five.sweep_point_inputs({"strength": 0.5})["floor"]) == [
        f"metrics/bend@strength=0.5/{stem}.csv" for stem in five.floor_stems]
    assert len(floor_stems([1, 2, 3, 4, 5])) == 10  # all pairs


def test_replicates_rerun_every_label_from_inputs_of_their_seed(config):
    seeds = {**config["simulation"]["seeds"], "replicates": [21]}
    replicated = Study(validate_config({**config, "simulation": {**config["simulation"], "seeds": seeds}}), "results")
    assert replicated.replicate_comparisons == [(d, f"{stem}-r21" if not stem.endswith("-plus") else
                                                 stem.replace("-plus", "-r21-plus"))
                                                for d in replicated.deformations for stem in replicated.compared]
    assert split_replicate("B-r21-plus") == ("B-plus", 21) and split_replicate("B-flow") == ("B-flow", None)
    assert replicate_stem("B-plus", 21) == "B-r21-plus" and method_of("B-flow-r21") == "B-flow"
    # the same label as the label it replicates (the summary pools them), its own inputs
    assert label_of("bend", "B-r21-plus") == label_of("bend", "B-plus") == "bend/B+"
    assert replicated.reference_run("A-r21").name == "high-seed21.h5"
    assert replicated.reference_run("A").name == f"high-seed{replicated.reference_seed}.h5"
    assert replicated.target_of("B-r21-plus") == "low-r21"
    assert replicated.target_run("bend", replicated.target_of("B-r21")).name == "low-seed21.h5"
    assert replicated.candidate_run("bend", "low-r21").name == "low-seed21.h5"
    assert replicated.candidate_run("bend", "medium-r21").name == "medium-seed21.h5"
    assert replicated.candidate_run("bend", "B-r21").as_posix().endswith("deform/bend/B-r21.h5")
    assert replicated.comparison_truth("bend", "B-r21") == replicated.truth_run("bend")  # one ground truth
    assert replicated.method_diagnostics("bend", "A-r21")[0].name == "A-r21.json"
    clash = {**seeds, "replicates": [replicated.reference_seed]}
    with pytest.raises(ValueError, match="replicates"):
        Study(validate_config({**config, "simulation": {**config["simulation"], "seeds": clash}}), "results")


def test_sweep_point_inputs_and_arguments(study):
    inputs = study.sweep_point_inputs({"strength": 0.5, "groups": 6})
    assert relative(study, inputs["floor"]) == ["metrics/bend@strength=0.5/floor.csv"]
    assert relative(study, inputs["comparisons"])[-1] == "metrics/bend@strength=0.5/low.csv"
    assert Study.sweep_point_arguments({"deformation": "bend", "strength": 0.5, "groups": 6}) == \
        "--sweep-point deformation=bend strength=0.5 groups=6"


def test_varied_values_and_sweep_columns(config):
    assert varied_values({"strength": 1.0, "groups": 6, "target_radius": 0.016}, config) == {}
    assert varied_values({FAMILY_COLUMN: "wiggle", "strength": 1.0, "groups": 8}, config) == {
        "strength": 1.0, "groups": 8.0}
    with pytest.raises(ValueError, match=r"unknown sweep column\(s\) \['smoothing'\]"):
        check_sweep_columns(["strength", "smoothing"], [], config, "table")
    with pytest.raises(ValueError, match=r"unknown deformation\(s\) \['meander'\]"):
        check_sweep_columns(["strength"], ["meander"], config, "table")


# ------------------------------------------------------------------------- rules' fingerprints
def test_config_hash_is_the_fingerprint_studies_ran_with(study, config):
    """The params hashes keep their values, so finished studies do not re-run for the refactoring."""
    subset = {name: config.get(name) for name in ("study", "simulation")}
    expected = hashlib.sha256(json.dumps(subset, sort_keys=True).encode()).hexdigest()[:16]
    assert study.config_hash("study", "simulation") == expected
    assert study.method_fingerprint("B", "method_b") == study.config_hash("study", "method_b")
    assert study.method_fingerprint("B-plus", "method_b") == study.config_hash(
        "study", "method_b", "simulation", "correction", "metrics")


def test_report_lists_and_figures(study, config):
    assert study.figure_kinds == ["width", "fig6", "fig7", "fig5"]
    assert set(study.report_tables()) == {"summary", "table1", "sweep", "stability", "stability_onsets",
                                         "stability_brackets"}
    assert "fig5_wiggle" in study.report_figures() and "stability" in study.report_figures()
    no_sweep = copy.deepcopy(config)
    no_sweep["sweeps"]["table"] = None
    no_sweep["study"]["methods"] = ["A"]
    plain = Study(no_sweep, study.results)
    assert plain.figure_kinds == ["width"] and set(plain.report_tables()) == {"summary", "table1"}
    assert set(plain.report_figures()) == {"terrain_base", "speed_accuracy", "width_bend", "width_wiggle"}


# ------------------------------------------------------------------------- scaling levels
@pytest.fixture(scope="module")
def scaling_study(config, tmp_path_factory) -> Study:
    """The study above with three levels: its own radius (0.008), 0.006 and 0.005 (the finest)."""
    levels = copy.deepcopy(config)
    levels["scaling"] = {"levels": [0.006, 0.008, 0.005], "cluster_levels": [0.004]}
    return Study(validate_config(levels), tmp_path_factory.mktemp("results") / "tiny")


def test_levels_run_coarsest_first_and_the_cluster_levels_only_when_asked(scaling_study, config):
    assert scaling_study.levels == [0.008, 0.006, 0.005] and scaling_study.finest_level == 0.005
    with_cluster = copy.deepcopy(scaling_study.config)
    with_cluster["scaling"]["run_cluster_levels"] = True
    assert Study(with_cluster, "r").levels == [0.008, 0.006, 0.005, 0.004]
    assert not Study(config, "r").has_scaling
    # a study without levels still parses the scaling rules: nothing to compare with a finest truth
    assert Study(config, "r").versus_finest == [] and Study(config, "r").scaling_inputs()["versus_finest"] == []


def test_a_level_deforms_its_own_reference_and_compares_with_its_own_truth(scaling_study):
    s, d = scaling_study, "bend"
    level = dict(s.level_comparisons(0.006))
    stems = [stem for dd, stem in s.level_comparisons(0.006) if dd == d]
    assert stems == ["A@high_radius=0.006", "B@high_radius=0.006", "B-flow@high_radius=0.006",
                     "A@high_radius=0.006-plus", "B@high_radius=0.006-plus", "C@high_radius=0.006",
                     "C@high_radius=0.006-plus", "low@high_radius=0.006", "medium@high_radius=0.006"]
    assert level  # every deformation has its labels
    assert relative(s, [s.reference_run("B@high_radius=0.006-plus"), s.truth_run(d, stem="A@high_radius=0.006")]) == [
        "sim/base/high@high_radius=0.006-seed3.h5", "sim/bend/high@high_radius=0.006-seed5.h5"]
    # the baselines and method B's target keep their radii: the same runs at every level
    assert relative(s, [s.candidate_run(d, "low@high_radius=0.006"), s.candidate_run(d, "medium@high_radius=0.006"),
                        s.target_run(d, s.target_of("B@high_radius=0.006"))]) == [
        "sim/bend/low-seed11.h5", "sim/bend/medium-seed11.h5", "sim/bend/low-seed11.h5"]
    assert relative(s, [s.candidate_run(d, "floor@high_radius=0.006"), s.candidate_run(d, "truth@high_radius=0.006")]) == [
        "sim/bend/high@high_radius=0.006-seed7.h5", "sim/bend/high@high_radius=0.006-seed5.h5"]
    # the study's own level is the study itself: no variant names
    assert [stem for dd, stem in s.level_comparisons(0.008) if dd == d] == list(s.compared)
    assert s.level_floor(0.008) == "floor"


def test_a_levels_costs_are_its_own_stages_and_its_own_re_simulation(scaling_study):
    s, d = scaling_study, "bend"
    bench = lambda rule, name: str(s.results / "benchmarks" / rule / d / f"{name}.tsv")  # noqa: E731
    assert s.stage_costs(d, "low@high_radius=0.006") == [bench("simulate", "low-seed11")]
    assert s.stage_costs(d, "B@high_radius=0.006") == [bench("simulate", "low-seed11"),
                                                       bench("deform_pca", "B@high_radius=0.006")]
    assert s.truth_cost(d, "A@high_radius=0.006") == bench("simulate", "high@high_radius=0.006-seed5")
    arguments = s.summarize_arguments(s.level_comparisons(0.006))
    assert f"{display(d)}={bench('simulate', 'high@high_radius=0.006-seed5')}" in arguments
    assert "high-seed5" not in arguments.replace("high@high_radius=0.006-seed5", "")


def test_every_label_and_each_coarser_truth_is_compared_with_the_finest_truth(scaling_study):
    s, d = scaling_study, "bend"
    assert relative(s, [s.finest_truth(d)]) == ["sim/bend/high@high_radius=0.005-seed5.h5"]
    coarse = s.finest_comparisons(0.006)
    assert (d, "truth@high_radius=0.006") in coarse and len(coarse) == len(s.level_comparisons(0.006)) + 2
    assert relative(s, [s.finest_metrics_table(d, "A@high_radius=0.006", 0.006)]) == [
        "metrics-finest/bend/A@high_radius=0.006.csv"]
    # at the finest level the ordinary comparison is already against the finest truth
    assert s.finest_comparisons(0.005) == s.level_comparisons(0.005)
    assert relative(s, [s.finest_metrics_table(d, "A@high_radius=0.005", 0.005)]) == [
        "metrics/bend/A@high_radius=0.005.csv"]
    inputs = s.scaling_inputs()
    assert len(inputs["summaries"]) == 3 and all("metrics" in p for p in inputs["versus_finest"])
    # the baselines' runs do not depend on the level: each coarser level's entry is the finest level's own
    # comparison, and no job compares the same run with the finest truth again
    entries = s.versus_finest
    assert len(entries) == sum(len(s.finest_comparisons(r)) for r in s.levels)
    for base in s.baselines:
        tables = {r: t for r, t in entries if t.stem.startswith(base) and t.parent.name == d}
        assert set(tables) == set(s.levels)
        assert relative(s, set(tables.values())) == [f"metrics/bend/{base}@high_radius=0.005.csv"]
    assert not any(f"metrics-finest/{dd}/{base}" in p for dd in s.deformations for base in s.baselines
                   for p in inputs["versus_finest"])
    assert len(inputs["versus_finest"]) == len(entries) - len(s.deformations) * len(s.baselines) * (len(s.levels) - 1)
    assert f"0.008={s.results / 'metrics/bend/low@high_radius=0.005.csv'}" in s.scaling_arguments()
    kinds = {kind for r in s.levels for kind, _, _ in s.level_stages(r)}
    assert kinds == {"simulate-high", "field-A", "field-A+", "pca-B", "pca-B-flow", "pca-B+", "transfer-C",
                     "corr-C+", "metrics"}


def test_simulations_are_prioritised_by_their_expected_cost(scaling_study):
    """Finest first, by r^-4 (particles x steps), at the radius the wildcard's variant sets."""
    s = scaling_study
    radii = s.config["simulation"]["resolutions"]
    coarsest = max(radii.values())
    assert s.simulation_priority("low") == pytest.approx((coarsest / radii["low"]) ** 4, rel=1e-3)
    assert s.simulation_priority("high") == pytest.approx((coarsest / radii["high"]) ** 4, rel=1e-3)
    assert s.simulation_priority("high@high_radius=0.005") == pytest.approx((coarsest / 0.005) ** 4, rel=1e-3)
    assert s.simulation_priority("low@target_radius=0.03") == pytest.approx((coarsest / 0.03) ** 4, rel=1e-3)
    ranked = sorted(["low", "medium", "high", "high@high_radius=0.006", "high@high_radius=0.005"],
                    key=s.simulation_priority, reverse=True)
    assert ranked == ["high@high_radius=0.005", "high@high_radius=0.006", "high", "medium", "low"]


@pytest.mark.parametrize("scaling, message", [
    ({"levels": [0.008]}, "at least two radii"),
    ({"levels": [0.006, 0.005]}, "one of them 'simulation.resolutions.high'"),
    ({"levels": [0.008, 0.02]}, "not finer than the low-res target"),
    ({"cluster_levels": [0.004]}, "needs 'scaling.levels'"),
])
def test_bad_scaling_levels_are_rejected_naming_the_key(tiny_config, scaling, message):
    from riverstudy.config import ConfigError

    bad = copy.deepcopy(tiny_config)
    bad["scaling"] = scaling
    with pytest.raises(ConfigError, match="scaling") as err:
        validate_config(bad)
    assert message in str(err.value)


def test_the_scaling_config_is_quicks_study_at_more_levels():
    """scaling.yaml's 7.5 mm level is the quick study on its deformation 'bend': the river, that
    deformation, the simulation and the methods must stay the same as quick.yaml's for the scaling
    study to say whether quick's verdict holds."""
    configs = ROOT / "workflows" / "config"
    quick, scaling = load_config(configs / "quick.yaml"), load_config(configs / "scaling.yaml")
    for section in ("terrain", "simulation", "method_a", "method_b", "method_c", "correction", "metrics"):
        assert scaling[section] == quick[section], section
    assert set(scaling["deformations"]) <= set(quick["deformations"])
    for name, deformation in scaling["deformations"].items():
        assert deformation == quick["deformations"][name], name
    assert quick["simulation"]["resolutions"]["high"] in scaling["scaling"]["levels"]


def test_a_sweep_table_may_not_vary_the_high_res_radius():
    from riverstudy.study.sweeps import check_sweep_table

    check_sweep_table(["strength", "groups"], "t.tsv")
    with pytest.raises(ValueError, match="column 'high_radius' is not allowed in a sweep table; list the radii "
                                         "under scaling.levels"):
        check_sweep_table(["strength", "high_radius"], "t.tsv")
