"""The scaling tables and figures from synthetic levels whose costs follow known laws."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy.optimize import brentq

from riverstudy.report.scaling import (RESIMULATION, convergence_rows, cost_rows, crossover_rows, method_name,
                                       level_arguments, order_rows, projected_level_rows, versus_finest_rows)
from riverstudy.stage import StageError

LEVELS = [0.0075, 0.005, 0.00375, 0.0025]
PARTICLES = {r: int(6600 * (0.0075 / r) ** 3) for r in LEVELS}
RESIM = (2.0, 1e-4, 4 / 3)  # fixed, scale, exponent of the re-simulation's wall time
COSTS = {"A": (1.0, 2e-4, 1.0), "B": (8.0, 1e-4, 1.0), "low-res": (5.0, 0.0, 1.0)}


def law(params, n):
    fixed, scale, exponent = params
    return fixed + scale * n ** exponent


def scaling_table(noise=0.0, seed=0) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    rows = []
    for r in LEVELS:
        n = PARTICLES[r]
        truth = law(RESIM, n) * np.exp(rng.normal(0, noise))
        for method, params in COSTS.items():
            wall = law(params, n) * np.exp(rng.normal(0, noise))
            rows.append({"high_radius": r, "particles": n, "terrain": "bend", "method": method,
                         "label": f"bend/{method}", "wall_time_s": wall, "truth_wall_time_s": truth,
                         "speedup": truth / wall})
    return pd.DataFrame(rows)


def test_labels_name_their_method():
    assert method_name("bend/A+@high_radius~0.005") == "A+" and method_name("bend/ground truth") == "ground truth"


def _comparison(path, label, chamfer):
    rows = [(label, "bend", frame, 1.0 + frame / 30, "chamfer", chamfer, "m") for frame in range(3)]
    rows.append((label, "bend", -1, float("nan"), "iou_time_averaged", 0.9, "1"))
    pd.DataFrame(rows, columns=["label", "terrain", "frame", "time", "metric", "value", "unit"]).to_csv(path, index=False)
    return path


def test_versus_finest_entries_give_each_level_its_row_and_a_shared_table_stands_for_several(tmp_path):
    # the low-res baseline's run is the same at every level: one comparison (the finest level's own,
    # labelled with that level) stands for every level; a method's comparison belongs to its entry's level
    low = _comparison(tmp_path / "low.csv", "bend/low-res@high_radius~0.0025", 0.004)
    method = _comparison(tmp_path / "a.csv", "bend/A@high_radius~0.005", 0.002)
    rows = versus_finest_rows([f"0.005={method}", f"0.005={low}", f"0.0075={low}", f"0.0025={low}"])
    assert list(zip(rows["method"], rows["high_radius"])) == [("A", 0.005), ("low-res", 0.005), ("low-res", 0.0075),
                                                              ("low-res", 0.0025)]
    assert rows.loc[rows.method == "low-res", "chamfer_m"].tolist() == pytest.approx([0.004] * 3)
    assert rows.loc[rows.method == "A", "chamfer_m"].item() == pytest.approx(0.002)
    with pytest.raises(StageError, match="'fine' is not a radius"):
        versus_finest_rows([f"fine={low}"])
    with pytest.raises(StageError, match="RADIUS=TABLE"):
        versus_finest_rows([str(low)])


@pytest.mark.parametrize("text", ["fine", "-0.005", "0", "nan", "inf"])
def test_a_level_that_is_not_a_positive_radius_is_refused_naming_the_option_and_the_value(tmp_path, text):
    low = _comparison(tmp_path / "low.csv", "bend/low-res@high_radius~0.0025", 0.004)
    with pytest.raises(StageError, match=f"--versus-finest '{text}=.*': '{text}' is not a radius in metres"):
        versus_finest_rows([f"{text}={low}"])
    with pytest.raises(StageError, match=f"--level-particles '{text}=run.csv': '{text}' is not a radius"):
        level_arguments("--level-particles", [f"{text}=run.csv"], "RADIUS=DIAGNOSTICS")


def test_level_arguments_are_keyed_by_radius_and_one_level_twice_is_refused():
    assert level_arguments("--level-reference", ["0.005=a.h5", "0.0025=b.h5"], "RADIUS=RUN") == {0.005: "a.h5",
                                                                                                 0.0025: "b.h5"}
    with pytest.raises(StageError, match="the level 0.005 m is given twice"):
        level_arguments("--level-reference", ["0.005=a.h5", "5e-3=b.h5"], "RADIUS=RUN")


def test_result_fits_recover_the_laws_and_the_crossover_matches_brute_force():
    scaling = scaling_table()
    costs, fits = cost_rows(pd.DataFrame(columns=["kind", "particles", "wall_time_s", "max_rss_mb"]), scaling,
                            [1e6, 1e7], draws=200)
    rows = costs.set_index("series")
    assert rows.loc[RESIMULATION, "status"] == "ok"
    assert rows.loc[RESIMULATION, "exponent"] == pytest.approx(RESIM[2], abs=1e-3)
    assert rows.loc["A", "fixed"] == pytest.approx(1.0, rel=1e-3)
    assert rows.loc[RESIMULATION, "at_1e07"] == pytest.approx(law(RESIM, 1e7), rel=1e-3)
    assert bool(rows.loc[RESIMULATION, "at_1e07_extrapolated"])  # the data end near 2e5 particles
    # a fixed cost (b = 0): modelled as its mean, not refused
    assert rows.loc["low-res", "status"] == "ok" and rows.loc["low-res", "model"] == "constant"
    crossovers = crossover_rows(fits, {"A": 100, "B": 10, "low": 2}, scaling, draws=200).set_index("method")
    for method, target in (("A", 100), ("B", 10)):
        expected = np.exp(brentq(lambda x: law(RESIM, np.exp(x)) / law(COSTS[method], np.exp(x)) - target,
                                 np.log(10), np.log(1e12)))
        assert crossovers.loc[method, "particles"] == pytest.approx(expected, rel=0.01)
        assert crossovers.loc[method, "extrapolated"] == (expected > max(PARTICLES.values()))
        # the radius it means: N ∝ r^-3 here exactly
        assert crossovers.loc[method, "high_radius_m"] == pytest.approx(0.0075 * (6600 / expected) ** (1 / 3), rel=0.01)
    # the constant low-res run (5 s): twice as fast where the re-simulation's law reaches 10 s
    expected = np.exp(brentq(lambda x: law(RESIM, np.exp(x)) - 2 * 5.0, np.log(10), np.log(1e12)))
    assert crossovers.loc["low-res", "cost_model"] == "constant"
    assert crossovers.loc["low-res", "particles"] == pytest.approx(expected, rel=0.01)
    projected = projected_level_rows(fits, [0.0018], scaling, draws=200).set_index("series")
    count = 6600 * (0.0075 / 0.0018) ** 3
    assert projected.loc[RESIMULATION, "particles"] == pytest.approx(count, rel=0.02)
    assert projected.loc[RESIMULATION, "wall_time_s"] == pytest.approx(law(RESIM, count), rel=0.03)
    assert projected.loc["low-res", "model"] == "constant"
    assert projected.loc["low-res", "wall_time_s"] == pytest.approx(5.0, rel=1e-6)


def test_convergence_orders_of_a_truth_converging_at_second_order():
    rows = []
    for r in LEVELS:
        rows.append({"terrain": "bend", "high_radius": r, "particles": PARTICLES[r], "is_finest": r == LEVELS[-1],
                     "truth_chamfer_mm": np.nan if r == LEVELS[-1] else 40 * (r ** 2 - LEVELS[-1] ** 2) / 0.0075 ** 2,
                     "floor_chamfer_mm": 3.0 * r / 0.0075, "truth_iou_error": np.nan if r == LEVELS[-1] else 0.2 * r / 0.0075,
                     "floor_iou_error": 0.01, "truth_width": np.nan, "floor_width": 0.02 * (r / 0.0075) ** 0.5})
    orders = order_rows(pd.DataFrame(rows)).set_index(["quantity", "error"])
    assert orders.loc[("seed floor", "chamfer"), "order"] == pytest.approx(1.0)
    assert orders.loc[("seed floor", "width"), "order"] == pytest.approx(0.5)
    assert orders.loc[("truth vs finest", "iou_error"), "order"] == pytest.approx(1.0)
    assert orders.loc[("truth vs finest", "iou_error"), "points"] == 3
    # differences to the finest level, not to the limit: steeper than r^2 close to the finest
    assert orders.loc[("truth vs finest", "chamfer"), "order"] > 2
    assert "two or more radii" in orders.loc[("truth vs finest", "width"), "status"]


def test_convergence_rows_put_each_truth_beside_its_levels_floor():
    summaries = pd.DataFrame([
        {"terrain": "bend", "label": "bend/noise floor", "is_noise_floor": True, "high_radius": 0.0075,
         "chamfer_m": 0.004, "iou_time_averaged": 0.9, "width_ratio_mad": 0.02},
        {"terrain": "bend", "label": "bend/noise floor@high_radius~0.005", "is_noise_floor": True,
         "high_radius": 0.005, "chamfer_m": 0.003, "iou_time_averaged": 0.95, "width_ratio_mad": 0.01}])
    versus = pd.DataFrame([{"terrain": "bend", "method": "ground truth", "high_radius": 0.0075, "chamfer_m": 0.006,
                            "iou_time_averaged": 0.8, "width_ratio_mad": 0.03}])
    summaries["truth_wall_time_s"] = [10.0, 40.0]
    rows = convergence_rows(summaries, versus, {0.0075: 6600, 0.005: 22000}, 0.005, own=0.0075,
                            multiple=2.0).set_index("high_radius")
    assert rows.loc[0.0075, "truth_chamfer_mm"] == pytest.approx(6.0)
    assert rows.loc[0.0075, "truth_iou_error_x_floor"] == pytest.approx(0.2 / 0.1)
    assert rows.loc[0.0075, "truth_width_x_floor"] == pytest.approx(1.5)
    assert rows.loc[0.005, "is_finest"] and np.isnan(rows.loc[0.005, "truth_chamfer_mm"])
    assert rows.loc[0.005, "floor_chamfer_mm"] == pytest.approx(3.0)
    assert rows.loc[0.0075, "is_study_level"] and not rows.loc[0.005, "is_study_level"]
    assert rows.loc[0.005, "truth_wall_time_s"] == pytest.approx(40.0)
    # the largest multiple (1 - IoU's 2.0) decides; the finest level has no difference to judge
    assert rows.loc[0.0075, "within_multiple"] and not rows.loc[0.005, "within_multiple"]
    assert np.isnan(rows.loc[0.005, "layers_median"])  # no reference given
    stricter = convergence_rows(summaries, versus, {0.0075: 6600, 0.005: 22000}, 0.005, own=0.0075, multiple=1.9)
    assert not stricter["within_multiple"].any()


def _truth_resolution_text(tmp_path, multiples: dict[float, float]) -> str:
    """The report's converged-resolution paragraph rendered from a convergence table whose levels lie
    ``multiples[r]`` times their floor from the finest truth (the finest: the last level)."""
    import shutil
    from pathlib import Path

    from riverstudy.report.build import ReportContext, render_markdown

    shutil.copy(Path(__file__).resolve().parents[2] / "paper" / "truth-resolution.md.j2", tmp_path)
    finest = min(multiples)
    pd.DataFrame([{"terrain": "bend", "high_radius": r, "particles": PARTICLES.get(r, 1000), "is_finest": r == finest,
                   "is_study_level": r == 0.0075, "truth_wall_time_s": 1e7 * r ** 3 if r != finest else 777.0,
                   "truth_chamfer_x_floor": 0.9, "truth_iou_error_x_floor": m, "truth_width_x_floor": 1.2,
                   "within_multiple": r != finest and max(0.9, m, 1.2) <= 2.0, "layers_median": 0.021 / r}
                  for r, m in multiples.items()]).to_csv(tmp_path / "convergence.csv", index=False)
    template = tmp_path / "page.md.j2"
    template.write_text('{% set level_rows = rows("convergence") %}{% include "truth-resolution.md.j2" %}')
    config = {"scaling": {"converged_multiple": 2.0}}
    return render_markdown(template, ReportContext({"convergence": tmp_path / "convergence.csv"}, {},
                                                   facts={"config": config}))


def test_the_report_names_the_coarsest_converged_level_or_says_there_is_none(tmp_path):
    text = _truth_resolution_text(tmp_path, {0.0075: 18.0, 0.005: 1.8, 0.00375: 1.5, 0.0025: np.nan})
    assert "At the study's own high-res radius (7.50 mm" in text and "18× its seed-to-seed floor" in text
    assert "the stored water 2.8 particle layers deep" in text and "4.2 layers deep" in text  # 7.5 and 5 mm
    assert "not within 2.0×" in text
    assert "The coarsest level within 2.0× its floor of the finest truth on every error is 5.00 mm" in text
    assert f"({PARTICLES[0.005]:,} particles" in text
    text = _truth_resolution_text(tmp_path, {0.0075: 18.0, 0.005: 7.9, 0.00375: 3.0, 0.0025: np.nan})
    assert "cannot name a converged resolution" in text and "the finest level run here, 2.50 mm" in text
    assert "took 777 s here" in text


def test_the_figures_draw_from_the_tables(tmp_path):
    from riverstudy.viz.cli_scaling import convergence_figure, paper_speedups, speedup_figure

    scaling = scaling_table(noise=0.03)
    costs, fits = cost_rows(pd.DataFrame(columns=["kind", "particles", "wall_time_s", "max_rss_mb"]), scaling,
                            [1e6, 1e7], draws=100)
    crossovers = crossover_rows(fits, {"A": 100, "B": 10}, scaling, draws=100)
    speedup_figure(tmp_path / "speedup.png", scaling, costs, crossovers, [1e6, 1e7])
    convergence = pd.DataFrame([{"terrain": "bend", "high_radius": r, "is_finest": r == LEVELS[-1],
                                 "truth_chamfer_mm": 5 * r / 0.0075, "floor_chamfer_mm": 1.0, "truth_iou_error": 0.1,
                                 "floor_iou_error": 0.01, "truth_width": 0.02, "floor_width": 0.01} for r in LEVELS])
    convergence_figure(tmp_path / "convergence.png", convergence, order_rows(convergence))
    assert (tmp_path / "speedup.png").stat().st_size > 10_000 and (tmp_path / "convergence.png").stat().st_size > 10_000
    assert paper_speedups() == pytest.approx({"A": 124 / 3, "B": 124 / 34})
