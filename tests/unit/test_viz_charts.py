"""Charts from the study tables: what is plotted is what the tables say, files are written."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from PIL import Image

from riverstudy.cli import main
from riverstudy.config import load_config
from riverstudy.terrain.from_config import terrain_from_config
from riverstudy.terrain.generate import save_terrain
from riverstudy.viz import accuracy, groups_plot, sweep_plot, width_plot
from riverstudy.metrics.pareto import pareto_front
from riverstudy.viz.plots import plt, speed_accuracy_figure
from tests.unit.figure_data import (channel_water, synthetic_profile, synthetic_summary, synthetic_sweep, write_csv,
                                    write_sequence)

TINY = Path(__file__).resolve().parents[2] / "workflows" / "config" / "tiny.yaml"


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    root = tmp_path_factory.mktemp("charts")
    return root, load_config(TINY)


def _png(path) -> Image.Image:
    image = Image.open(path)
    assert image.format == "PNG" and image.size[0] > 200 and image.size[1] > 200
    return image


# ------------------------------------------------------------------------- speed vs accuracy
def test_each_terrain_gets_its_own_pareto_front():
    summary = synthetic_summary()
    rows = accuracy.candidates(summary)
    assert not rows["is_noise_floor"].any() and len(rows) == len(summary) - 2
    fig = speed_accuracy_figure(rows["label"], rows["wall_time_s"], {"c": rows["chamfer_x_floor"]},
                                floor_multiple=4.0, reference_cost=accuracy.truth_costs(rows),
                                groups=rows["terrain"])
    lines = {line.get_gid(): line for line in fig.axes[0].get_lines() if line.get_gid()}
    for terrain in ("bend", "narrow"):
        members = rows[rows["terrain"] == terrain]
        front = pareto_front(members["wall_time_s"].to_numpy(), members["chamfer_x_floor"].to_numpy())
        plotted = lines[f"pareto:{terrain}"]
        np.testing.assert_allclose(plotted.get_xdata(), members["wall_time_s"].to_numpy()[front])
        np.testing.assert_allclose(plotted.get_ydata(), members["chamfer_x_floor"].to_numpy()[front])
    # ground-truth cost lines at each terrain's re-simulation time
    vertical = sorted(line.get_xdata()[0] for line in fig.axes[0].get_lines()
                      if len(set(line.get_xdata())) == 1 and line.get_gid() is None)
    assert vertical == [150.0, 160.0]
    plt.close(fig)


def test_speed_accuracy_draws_the_intervals_of_the_multiples():
    summary = synthetic_summary()
    summary["chamfer_x_floor_lo"], summary["chamfer_x_floor_hi"] = summary["chamfer_x_floor"] / 2, summary["chamfer_x_floor"] * 3
    rows = accuracy.candidates(summary)
    fig = speed_accuracy_figure(rows["label"], rows["wall_time_s"], {"chamfer_x_floor": rows["chamfer_x_floor"]},
                                intervals=accuracy.intervals(rows, ["chamfer_x_floor"]))
    bars = [c for c in fig.axes[0].collections if c.get_gid() == "interval:chamfer_x_floor"]
    segments = sorted((tuple(s[0]), tuple(s[1])) for s in bars[0].get_segments())
    expected = sorted(((t, c / 2), (t, c * 3)) for t, c in zip(rows["wall_time_s"], rows["chamfer_x_floor"]))
    np.testing.assert_allclose(segments, expected)
    assert accuracy.intervals(rows, ["width_ratio_mad_x_floor"]) == {}  # no interval columns: no bars
    plt.close(fig)


def test_accuracy_terrain_choice_and_unshowable_points(tmp_path):
    summary = synthetic_summary()
    assert accuracy.truth_costs(accuracy.candidates(summary, ["narrow"])) == {"narrow": 150.0}
    with pytest.raises(ValueError, match="terrain"):
        accuracy.candidates(summary, ["wide"])
    with pytest.raises(ValueError, match="render.accuracy_errors"):
        accuracy.accuracy_figure(tmp_path / "x.png", summary, ["no_such_x_floor"], 4.0)
    fig = speed_accuracy_figure(["a", "b"], [1.0, 2.0], {"e": [np.inf, 3.0]})
    assert "not shown: a (inf)" in fig.axes[0].get_title(loc="left")
    plt.close(fig)


# --------------------------------------------------------------------------------- widths
def test_width_profiles_plot_the_tables_ratios(tmp_path):
    s = np.linspace(0.0, 1.0, 6)
    narrow = synthetic_profile("bend/B", "bend", 0.8 + 0.0 * s, 1.0 + 0.1 * s)
    wide = synthetic_profile("bend/A", "bend", 1.2 + 0.0 * s, 1.0 - 0.1 * s)
    assert width_plot.mean_ratio_error(width_plot.profile_series(narrow, "bend/B", "width_ratio", "1")) == \
        pytest.approx(0.2)
    width_plot.width_figure(tmp_path / "w.png", pd.concat([narrow, wide]),
                            synthetic_profile("bend/noise floor", "bend", 1.02 + 0 * s, 0.99 + 0 * s))
    _png(tmp_path / "w.png")
    with pytest.raises(ValueError, match="choose one with --terrain"):
        width_plot.select_terrain(pd.concat([narrow, synthetic_profile("x/B", "narrow", s, s)]), None)


# --------------------------------------------------------------------------------- groups
def _groups_table(count=6, frames=(-1,), flags=None) -> pd.DataFrame:
    rows = []
    for frame in frames:
        for g in range(count):
            row = {"frame": frame, "group": g, "valid": True, "det_S": 0.8, "scale_tangent": 1.0,
                   "scale_axis1": 0.8, "scale_axis2": 1.0, "flags": (flags or {}).get(g, "ok")}
            for role, y, std1 in (("ref", 0.0, 0.05), ("target", 0.1, 0.04)):
                row |= {f"{role}_centroid_x": 0.1 * g, f"{role}_centroid_y": y, f"{role}_centroid_z": 0.05,
                        f"{role}_axis1_x": 0.0, f"{role}_axis1_y": 1.0, f"{role}_axis1_z": 0.0,
                        f"{role}_axis2_x": 0.0, f"{role}_axis2_y": 0.0, f"{role}_axis2_z": 1.0,
                        f"{role}_std1": std1, f"{role}_std2": 0.02}
            rows.append(row)
    return pd.DataFrame(rows)


def test_group_axes_are_segments_of_one_std_dev_each_side():
    table = _groups_table(flags={2: "too_few"})
    segments = groups_plot.axis_segments(table, "target", 1)
    np.testing.assert_allclose(segments[:, 0, 1], 0.1 - 0.04)
    np.testing.assert_allclose(segments[:, 1, 1], 0.1 + 0.04)
    np.testing.assert_allclose(segments[:, :, 0], np.repeat(0.1 * np.arange(6)[:, None], 2, axis=1))
    vertical = groups_plot.axis_segments(table, "ref", 2)  # near-vertical axis: a point in plan view
    np.testing.assert_allclose(vertical[:, 0], vertical[:, 1])
    assert groups_plot.flagged(table).tolist() == [False, False, True, False, False, False]


def test_group_frame_choice():
    superimposed = pd.concat([_groups_table(frames=(0, 1)), _groups_table(frames=(-1,))])
    assert groups_plot.select_frame(superimposed, 0)[1] == -1  # the superimposed fit when present
    per_frame = _groups_table(frames=(0, 1, 2))
    assert groups_plot.select_frame(per_frame, -1)[1] == 2
    assert groups_plot.select_frame(per_frame, 0)[1] == 0
    with pytest.raises(ValueError, match="out of range"):
        groups_plot.select_frame(per_frame, 3)


@pytest.fixture(scope="module")
def pca_run(tiny):
    """Real method-B groups tables (B and B-flow) from ``deform-pca`` on channel water."""
    root, config = tiny
    base, bend = (terrain_from_config(config, name) for name in ("base", "bend"))
    save_terrain(base, root / "T0.h5", config)
    save_terrain(bend, root / "T1.h5", config)
    radii = config["simulation"]["resolutions"]
    write_sequence(root / "ref.h5", [channel_water(base, radii["high"], 0.06)] * 2, radii["high"])
    write_sequence(root / "target.h5", [channel_water(bend, radii["low"], 0.05)] * 2, radii["low"])
    for variant in ("standard", "flow"):
        assert main(["deform-pca", "--config", str(TINY), "--reference", str(root / "ref.h5"),
                     "--target", str(root / "target.h5"), "--base-terrain", str(root / "T0.h5"),
                     "--deformed-terrain", str(root / "T1.h5"), "--variant", variant,
                     "--out", str(root / f"{variant}.h5"), "--groups", str(root / f"{variant}.csv"),
                     "--diagnostics", str(root / f"{variant}.json")]) == 0
    return root


def test_figure_groups_cli_reads_deform_pca_tables(pca_run, tmp_path):
    root = pca_run
    out = tmp_path / "groups.png"
    assert main(["figure-groups", "--config", str(TINY), "--groups", str(root / "standard.csv"),
                 "--groups-flow", str(root / "flow.csv"), "--base-terrain", str(root / "T0.h5"),
                 "--deformed-terrain", str(root / "T1.h5"), "--out", str(out)]) == 0
    assert _png(out).text["stage"] == "figure-groups"
    assert main(["figure-groups", "--config", str(TINY), "--groups", str(root / "standard.csv"),
                 "--base-terrain", str(root / "T0.h5"), "--out", str(tmp_path / "bad.png")]) == 2
    assert main(["figure-groups", "--config", str(TINY), "--groups", str(root / "T0.h5"),
                 "--out", str(tmp_path / "bad.png")]) == 2
    assert not (tmp_path / "bad.png").exists()


# ----------------------------------------------------------------------- sweeps, stability
@pytest.mark.parametrize("with_varied_column", [True, False])
def test_sweep_rows_of_each_parameter(with_varied_column):
    table = sweep_plot.prepare(synthetic_sweep(with_varied_column))
    assert not table["is_noise_floor"].any()
    assert set(table["terrain"]) == {"bend"} and set(table["method"]) == {"A", "B"}  # overrides stripped
    assert sweep_plot.swept_parameters(table) == ["strength", "groups"]
    groups = sweep_plot.sweep_rows(table, "groups")
    assert groups[groups["method"] == "B"]["groups"].tolist() == [4, 8, 16, 32]  # with the default point
    strength = sweep_plot.sweep_rows(table, "strength")
    assert strength[strength["method"] == "A"]["strength"].tolist() == [0.0, 0.5, 1.0, 2.0, 3.0]
    assert strength[strength["method"] == "B"]["strength"].tolist() == [0.0, 0.5, 1.0, 2.0, 2.5, 3.0]
    assert (strength["groups"] == 16).all()


def test_sweep_table_naming_an_unknown_parameter_is_refused():
    table = sweep_plot.prepare(synthetic_sweep().replace({"varied": {"groups": "smoothing"}}))
    with pytest.raises(ValueError, match="smoothing"):
        sweep_plot.swept_parameters(table)


def test_stability_breakdowns_and_reasons():
    table = sweep_plot.prepare(synthetic_sweep())
    points = sweep_plot.breakdown_points(sweep_plot.sweep_rows(table, "strength"), "worst_x_floor", 4.0)
    broken = points[points["broken"]].set_index(["method", "strength"])["reason"].to_dict()
    assert set(broken) == {("A", 2.0), ("A", 3.0), ("B", 2.5), ("B", 3.0)}
    assert broken[("B", 2.5)] == "degenerate groups: too_few"
    assert broken[("B", 3.0)] == "no result (NaN error)"
    assert "> 4 x floor" in broken[("A", 2.0)]
    assert sweep_plot.first_breakdown(points) == {"bend/A": 2.0, "bend/B": 2.5}
    # the summary's own verdict counts when the plotted error stays below the threshold
    below = table.assign(worst_x_floor=1.0, breaks_down=table["strength"] >= 3.0, reason="")
    points = sweep_plot.breakdown_points(sweep_plot.sweep_rows(below, "strength"), "worst_x_floor", 4.0)
    assert sweep_plot.first_breakdown(points) == {"bend/A": 3.0, "bend/B": 3.0}


def test_sweep_and_stability_cli(tmp_path):
    write_csv(tmp_path / "sweep.csv", synthetic_sweep())
    assert main(["figure-sweep", "--config", str(TINY), "--sweep", str(tmp_path / "sweep.csv"),
                 "--out", str(tmp_path / "sweep.png")]) == 0
    _png(tmp_path / "sweep.png")
    assert main(["figure-stability", "--config", str(TINY), "--sweep", str(tmp_path / "sweep.csv"),
                 "--out", str(tmp_path / "stability.png"), "--points", str(tmp_path / "points.csv"),
                 "--onsets", str(tmp_path / "onsets.csv"), "--brackets", str(tmp_path / "brackets.csv")]) == 0
    _png(tmp_path / "stability.png")
    points = pd.read_csv(tmp_path / "points.csv", comment="#")
    # one panel per render.stability_errors, each error deciding alone: A crosses 4 x floor by its
    # worst error at strength 2, by the others (0.6-0.8 of it) only at 3; B has no result at 3
    broken = points[points["broken"]].groupby("error_name")["label"].apply(sorted).to_dict()
    assert broken == {"worst_x_floor": ["bend@strength=2/A", "bend@strength=3/A", "bend@strength=3/B"],
                      "chamfer_x_floor": ["bend@strength=3/A", "bend@strength=3/B"],
                      "width_ratio_mad_x_floor": ["bend@strength=3/A", "bend@strength=3/B"],
                      "iou_time_averaged_error_x_floor": ["bend@strength=3/A", "bend@strength=3/B"]}
    onsets = pd.read_csv(tmp_path / "onsets.csv", comment="#", dtype=str).set_index("method")
    assert onsets.loc["A", "worst_x_floor"] == "2 (holds at 1)" and onsets.loc["A", "chamfer_x_floor"] == "3 (holds at 2)"
    assert onsets.loc["B", "worst_x_floor"] == "3 (holds at 2.5)"  # no result there
    held = sweep_plot.breakdown_onsets(points[points["strength"] <= 1.0])
    # rows ordered as the figures' legends, whatever order the points come in
    reversed_points = points.iloc[::-1]
    assert list(sweep_plot.breakdown_onsets(reversed_points)["method"]) == ["A", "B"]
    assert held.set_index("method").loc["A", "chamfer_x_floor"] == "holds to 1"
    # strengths 0, 0.5, 1 hold and 2, 3 break: A's worst error is bracketed by two points on each side;
    # its Chamfer error breaks at 3 only, one broken point: not bracketed
    brackets = pd.read_csv(tmp_path / "brackets.csv", comment="#").set_index(["method", "error_name"])
    assert brackets.loc[("A", "worst_x_floor"), ["holding_below", "broken_from_onset"]].tolist() == [3, 2]
    assert bool(brackets.loc[("A", "worst_x_floor"), "bracketed"])
    assert not bool(brackets.loc[("A", "chamfer_x_floor"), "bracketed"])
    first = sweep_plot.onset_bracket(points[(points.method == "A") & (points.error_name == "worst_x_floor")
                                            & (points.strength >= 2.0)])
    assert first["verdict"] == "broken from the first point (2)" and not first["bracketed"]
    # broken already at strength 0, the unchanged terrain: the method's own cost, said so, not "unbracketed"
    unchanged = pd.DataFrame({"strength": [0.0, 0.5, 1.0], "broken": [True, True, True]})
    assert sweep_plot.onset_bracket(unchanged)["verdict"] == "broken on the unchanged terrain (0)"
    assert sweep_plot.onset_bracket(unchanged.assign(strength=[0.1, 0.5, 1.0]))["verdict"] == \
        "broken from the first point (0.1)"
    assert sweep_plot.onset_bracket(unchanged.rename(columns={"strength": "groups"}), "groups")["verdict"] == \
        "broken from the first point (0)"
    write_csv(tmp_path / "flat.csv", synthetic_sweep().drop(columns=["strength", "groups"]))
    assert main(["figure-sweep", "--config", str(TINY), "--sweep", str(tmp_path / "flat.csv"),
                 "--out", str(tmp_path / "flat.png")]) == 2
    assert not (tmp_path / "flat.png").exists()


def test_accuracy_and_width_cli(tmp_path):
    write_csv(tmp_path / "summary.csv", synthetic_summary())
    assert main(["figure-accuracy", "--config", str(TINY), "--summary", str(tmp_path / "summary.csv"),
                 "--out", str(tmp_path / "accuracy.png")]) == 0
    assert _png(tmp_path / "accuracy.png").text["stage"] == "figure-accuracy"
    assert main(["figure-accuracy", "--config", str(TINY), "--summary", str(tmp_path / "summary.csv"),
                 "--terrain", "wide", "--out", str(tmp_path / "bad.png")]) == 2
    s = np.linspace(0, 1, 5)
    for label in ("A", "B", "noise floor"):
        write_csv(tmp_path / f"{label}_profile.csv", synthetic_profile(f"bend/{label}", "bend", 1 - 0.1 * s, 1 + 0 * s))
    assert main(["figure-width", "--config", str(TINY), "--profiles", str(tmp_path / "A_profile.csv"),
                 str(tmp_path / "B_profile.csv"), "--noise-floor", str(tmp_path / "noise floor_profile.csv"),
                 "--out", str(tmp_path / "width.png")]) == 0
    _png(tmp_path / "width.png")
    assert main(["figure-width", "--config", str(TINY), "--profiles", str(tmp_path / "A_profile.csv"),
                 "--terrain", "narrow", "--out", str(tmp_path / "bad.png")]) == 2
    assert not (tmp_path / "bad.png").exists()


def with_point(summary: pd.DataFrame, **point) -> pd.DataFrame:
    """A sweep point's summary as ``riverstudy summarize --sweep-point`` writes it: the point's values lead."""
    return pd.concat([pd.DataFrame({key: [value] * len(summary) for key, value in point.items()},
                                   index=summary.index), summary], axis=1)


def test_figures_read_the_table_of_sweep_table(tmp_path, tiny):
    """The contract with ``riverstudy sweep-table``: its output plots as it is."""
    from riverstudy.report.sweep import sweep_table

    _, config = tiny
    summary = synthetic_summary()
    summary = summary[summary["terrain"] == "bend"]
    paths = []
    for strength, scale in ((1.0, 1.0), (2.0, 2.0), (3.0, 4.0)):
        folder = tmp_path / f"strength~{strength}" / "target_radius~0.016" / "groups~6"
        folder.mkdir(parents=True)
        point = summary.copy()
        suffix = "" if strength == 1.0 else f"@strength={strength:g}"
        point["terrain"] = "bend" + suffix
        point["label"] = point["label"].str.replace("bend/", f"bend{suffix}/", regex=False)
        for column in ("chamfer_x_floor", "width_ratio_mad_x_floor", "iou_time_averaged_error_x_floor"):
            point.loc[~point["is_noise_floor"], column] *= scale
        write_csv(folder / "summary.csv", with_point(point, strength=strength, target_radius=0.016, groups=6))
        paths.append(folder / "summary.csv")
    table = sweep_plot.prepare(sweep_table(paths, config))
    assert sweep_plot.swept_parameters(table) == ["strength"]
    points = sweep_plot.stability_figure(tmp_path / "stability.png", table, "chamfer_x_floor", 4.0)
    a = points[points["method"] == "A"].set_index("strength")
    assert a["error"].to_dict() == pytest.approx({1.0: 6.0, 2.0: 12.0, 3.0: 24.0})
    assert a["broken"].all()  # the A of the synthetic summary is above 4 x floor everywhere
    b = points[points["method"] == "B"].set_index("strength")
    assert b["broken"].tolist() == [False, True, True]
    sweep_plot.sweep_figure(tmp_path / "sweep.png", table, ["chamfer_x_floor"], 4.0)
    _png(tmp_path / "sweep.png")


def test_sweep_rows_of_two_deformation_families_give_one_stability_line_each(tmp_path, tiny):
    """A ``deformation`` column: each family's strength is compared with its own default."""
    import copy

    from riverstudy.report.sweep import sweep_table

    _, config = tiny
    config = copy.deepcopy(config)
    config["deformations"]["narrow"] = {"strength": 2.0, "change": {"channel_width": -0.04}}
    summary = synthetic_summary()
    paths = []
    for family, strength in (("bend", 1.0), ("bend", 2.0), ("narrow", 2.0), ("narrow", 3.0)):
        folder = tmp_path / f"deformation~{family}" / f"strength~{strength}"
        folder.mkdir(parents=True)
        point = summary[summary["terrain"] == family].copy()
        default = config["deformations"][family]["strength"]
        suffix = "" if strength == default else f"@strength={strength:g}"
        point["terrain"] = family + suffix
        point["label"] = point["label"].str.replace(f"{family}/", f"{family}{suffix}/", regex=False)
        write_csv(folder / "summary.csv", with_point(point, deformation=family, strength=strength))
        paths.append(folder / "summary.csv")
    table = sweep_table(paths, config)
    methods = table[~table["is_noise_floor"]]
    assert set(zip(methods["deformation"], methods["strength"], methods["varied"])) == {
        ("bend", 1.0, "default"), ("bend", 2.0, "strength"), ("narrow", 2.0, "default"), ("narrow", 3.0, "strength")}
    points = sweep_plot.stability_figure(tmp_path / "stability.png", sweep_plot.prepare(table), "chamfer_x_floor", 4.0)
    _png(tmp_path / "stability.png")
    assert {(t, m) for t, m in zip(points["terrain"], points["method"])} >= {("bend", "A"), ("narrow", "A")}
    assert sorted(points[(points["terrain"] == "narrow") & (points["method"] == "A")]["strength"]) == [2.0, 3.0]

    bad = tmp_path / "deformation~wiggle" / "strength~1.0"
    bad.mkdir(parents=True)
    write_csv(bad / "summary.csv", with_point(summary, deformation="wiggle", strength=1.0))
    with pytest.raises(ValueError, match="unknown deformation.*wiggle.*allowed"):
        sweep_table([bad / "summary.csv"], config)
    write_csv(bad / "summary.csv", summary)  # a summary without its point's columns
    with pytest.raises(ValueError, match="no sweep-point column"):
        sweep_table([bad / "summary.csv"], config)


# ------------------------------------------------------------------------ readable charts
def test_log_ticks_are_labelled_sparsely_enough_not_to_collide():
    from riverstudy.viz.plots import log_labels

    assert log_labels(8.0, 10.5) == (1, 2, 3, 4, 5, 6, 7, 8, 9)  # a short axis: every tick
    assert log_labels(1.0, 8.0) == (1, 2, 3, 5)
    assert log_labels(1.0, 8.0, "x") == (1, 3)  # labels wider than tall: fewer on x
    assert log_labels(0.1, 1000.0) == (1,)
    # with the axis length: the densest labels that keep apart ("2 3 4 5" on a short range, fewer
    # on a long range or a short axis; thousands as "10k")
    assert log_labels(1.7, 5.3, "x", length=1.8) == (1, 2, 3, 4, 5, 6, 7, 8, 9)
    assert log_labels(300.0, 30000.0, "x", length=0.8) == (1,)
    assert len(log_labels(300.0, 30000.0, "x", length=3.0)) > 1


def test_coinciding_width_profiles_are_named_and_drawn_apart(tmp_path):
    s = np.linspace(0.0, 1.0, 6)
    a = synthetic_profile("bend/A", "bend", 0.8 + 0.0 * s, 1.0 + 0.1 * s)
    plus = synthetic_profile("bend/A+", "bend", 0.8 + 0.001 * s, 1.0 + 0.1 * s)  # as good as A's
    b = synthetic_profile("bend/B", "bend", 1.1 + 0.0 * s, 0.9 + 0.0 * s)
    ratios = {label: np.array(values) for label, values in (("A", [0.8, 0.9]), ("A+", [0.802, 0.9]),
                                                             ("B", [1.1, 0.9]))}
    assert width_plot.coinciding(ratios) == {"A+": "A"}
    captured = {}
    original = width_plot.save_figure

    def keep(fig, path, **kwargs):
        captured["fig"] = fig
        captured["lines"] = [(line.get_xdata().copy(), line.get_linestyle()) for line in fig.axes[1].get_lines()]
        captured["legend"] = [text.get_text() for text in fig.legends[0].get_texts()]
        original(fig, path, **kwargs)

    import riverstudy.viz.width_plot as module

    module.save_figure = keep
    try:
        width_plot.width_figure(tmp_path / "w.png", pd.concat([plus, b, a]))
    finally:
        module.save_figure = original
    assert [name.split(":")[0] for name in captured["legend"][:3]] == ["A", "A+ (\u2248 A)", "B"]  # method order
    drawn = [(x, style) for x, style in captured["lines"] if len(x) == 6]
    assert not np.allclose(drawn[0][0], drawn[1][0]) and drawn[1][1] != "-"  # offset along s, dashed
    _png(tmp_path / "w.png")


def test_stability_legend_says_what_colour_and_line_style_mean(tmp_path):
    table = synthetic_sweep()
    other = table.copy()
    other["terrain"] = other["terrain"].str.replace("bend", "bendback")
    other["label"] = other["label"].str.replace("bend", "bendback")
    both = sweep_plot.prepare(pd.concat([table, other], ignore_index=True))
    captured = {}
    original = sweep_plot.save_figure

    def keep(fig, path, **kwargs):
        legend = fig.legends[0]
        captured["entries"] = {text.get_text(): handle for text, handle in zip(legend.get_texts(),
                                                                               legend.legend_handles)}
        captured["lines"] = fig.axes[0].get_lines()
        captured["styles"] = {(line.get_color(), line.get_linestyle()) for line in fig.axes[0].get_lines()
                              if len(line.get_xdata()) > 2}
        original(fig, path, **kwargs)

    sweep_plot.save_figure = keep
    try:
        sweep_plot.stability_figure(tmp_path / "s.png", both, ["chamfer_x_floor"], 4.0)
    finally:
        sweep_plot.save_figure = original
    entries = captured["entries"]
    assert entries["terrain family: bend"].get_linestyle() == "-"
    assert entries["terrain family: bendback"].get_linestyle() == "--"
    assert entries["A"].get_color() != entries["B"].get_color()
    assert len(captured["styles"]) == 4  # two methods (colours) x two families (line styles)
    _png(tmp_path / "s.png")


def test_group_numbers_do_not_crowd_and_flags_are_listed_once():
    points = np.array([[0.0, 0.0], [0.01, 0.0], [0.5, 0.0], [0.52, 0.0], [1.0, 0.0]])
    assert groups_plot.spread_labels(points, 0.1) == [0, 2, 4]
    rows = _groups_table(flags={1: "too_few", 3: "too_few", 4: "empty"})
    assert groups_plot.flag_summary(rows) == "flagged: too_few (1, 3); empty (4)"
    assert groups_plot.flag_summary(_groups_table()) == ""


def test_stability_calls_a_breakdown_only_where_the_interval_is_above_the_threshold():
    table = sweep_plot.prepare(synthetic_sweep())
    # A's worst error is 4.5x at strength 2 and 6.75x at 3: above 4x, but with intervals reaching down
    # to a third of that (a wide floor spread) neither is significant; at 3, a tight interval is
    wide = table.assign(worst_x_floor_lo=table["worst_x_floor"] / 3, worst_x_floor_hi=table["worst_x_floor"] * 2)
    points = sweep_plot.breakdown_points(sweep_plot.sweep_rows(wide, "strength"), "worst_x_floor", 4.0,
                                         own_error_only=True)
    a = points[points.method == "A"].set_index("strength")
    assert not a["broken"].any()
    assert a.loc[2.0, "error_lo"] == pytest.approx(1.5) and a.loc[2.0, "error_hi"] == pytest.approx(9.0)
    tight = table.assign(worst_x_floor_lo=table["worst_x_floor"] * np.where(table["strength"] >= 3.0, 0.9, 0.5))
    points = sweep_plot.breakdown_points(sweep_plot.sweep_rows(tight, "strength"), "worst_x_floor", 4.0,
                                         own_error_only=True)
    broken = points[(points.method == "A") & points.broken]["strength"].tolist()
    assert broken == [3.0]


def test_the_unchanged_terrain_baseline_brackets_a_method_that_is_already_off_at_strength_zero():
    # B is 6x the floor with no deformation and 30x at strength 2; A is 0 (the reference itself) and breaks at 1
    strengths = [0.0, 0.5, 1.0, 2.0, 3.0]
    b_errors = [6.0, 7.0, 9.0, 30.0, 40.0]
    a_errors = [0.0, 2.0, 5.0, 8.0, 9.0]
    rows = pd.DataFrame([{"label": f"bend@{s}/{m}", "terrain": "bend", "method": m, "strength": s, "reason": "",
                          "breaks_down": False, "chamfer_x_floor": e}
                         for m, errors in (("A", a_errors), ("B", b_errors)) for s, e in zip(strengths, errors)])
    by_floor = sweep_plot.breakdown_points(rows, "chamfer_x_floor", 4.0, own_error_only=True)
    onsets = sweep_plot.breakdown_onsets(by_floor).set_index("method")["chamfer_x_floor"]
    assert onsets["B"] == "broken on the unchanged terrain (0)" and onsets["A"] == "1 (holds at 0.5)"
    baselines = sweep_plot.unchanged_baselines(rows, "chamfer_x_floor")
    assert baselines == {("bend", "A"): 0.0, ("bend", "B"): 6.0}
    relative = sweep_plot.breakdown_points(rows, "chamfer_x_floor", 4.0, own_error_only=True, baselines=baselines)
    onsets = sweep_plot.breakdown_onsets(relative).set_index("method")["chamfer_x_floor"]
    # B: 4 x 6 = 24 floors; A keeps the floor (its own error at 0 is below it)
    assert onsets["B"] == "2 (holds at 1)" and onsets["A"] == "1 (holds at 0.5)"
    assert "unchanged-terrain error (24 x floor)" in relative.loc[relative["broken"], "reason"].iloc[-1]
    assert set(relative.groupby("method")["limit"].unique().map(tuple)) == {(4.0,), (24.0,)}  # each its own limit
    with pytest.raises(ValueError, match="needs a strength-0 point"):
        sweep_plot.unchanged_baselines(rows[rows["strength"] > 0], "chamfer_x_floor")
