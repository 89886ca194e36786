"""The motion, mass, distribution and flicker rows of ``compare_sequences`` on synthetic sequences."""

import numpy as np
import pandas as pd
import pytest
import yaml

from riverstudy.config import load_config
from riverstudy.io.particles import ParticleSequenceReader, ParticleSequenceWriter
from riverstudy.metrics import width
from riverstudy.metrics.compare import COMPARISON_COLUMNS, MetricSettings, compare_sequences
from riverstudy.metrics.summary import FLOOR_COLUMNS, WORST_COLUMN, summarize
from riverstudy.metrics.synthetic import channel_slab
from riverstudy.terrain.from_config import terrain_from_config

FRAMES = 4
RATE = 20.0


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    config = load_config("workflows/config/tiny.yaml")
    terrain = terrain_from_config(config, "bend")
    radius = config["simulation"]["resolutions"]["high"]
    slab = channel_slab(terrain, radius, 0.16, 0.04, (terrain.emitter.s, terrain.outlet_s))
    s = terrain.to_channel(slab[:, 0], slab[:, 1])[0]
    tangent = terrain.centerline_frame(s)[1]
    flow = 0.4 * np.column_stack([tangent, np.zeros(len(s))])  # 0.4 m/s down the channel
    return config, terrain, radius, slab, flow, s, tmp_path_factory.mktemp("motion")


def _write(path, frames, radius):
    with ParticleSequenceWriter(path, {}, radius, RATE) as writer:
        for index, (positions, velocities) in enumerate(frames):
            count = len(positions)
            writer.write_frame(0.2 + index / RATE, positions, velocities, np.full(count, 1000.0), np.arange(count))
    return path


def _compare(setup, candidate_frames, truth_frames, name):
    config, terrain, radius, *_, folder = setup
    candidate = _write(folder / f"{name}_candidate.h5", candidate_frames, radius)
    truth = _write(folder / f"{name}_truth.h5", truth_frames, radius)
    with ParticleSequenceReader(candidate) as c, ParticleSequenceReader(truth) as t:
        return compare_sequences(c, t, terrain, MetricSettings.from_config(config), name)


def _value(table, metric, frame=None, unit=None):
    rows = table[(table.metric == metric) & ((table.unit == unit) if unit else True)]
    rows = rows[rows.frame >= 0] if frame is None else rows[rows.frame == frame]
    return rows.value.to_numpy()


def test_identical_sequences_score_zero_and_doubled_velocities_four_times_the_energy(setup):
    *_, slab, flow, _, _ = setup
    frames = [(slab, flow)] * FRAMES
    same = _compare(setup, frames, frames, "same").table
    for metric in ("velocity_error", "velocity_cells_mismatch", "kinetic_energy_error", "flow_velocity_ratio_mad",
                   "volume_profile_error", "volume_deficit_max", "sliced_wasserstein", "sliced_wasserstein_phase",
                   "occupancy_change_candidate", "acceleration_rms_candidate"):
        np.testing.assert_allclose(_value(same, metric), 0.0, atol=1e-12, err_msg=metric)
    for metric in ("flicker_occupancy_error", "flicker_acceleration_error", "volume_profile_error",
                   "flow_velocity_ratio_mad"):
        assert _value(same, metric, frame=-1) == pytest.approx([0.0], abs=1e-12), metric
    stride = setup[0]["metrics"]["wasserstein_frame_stride"]
    assert len(_value(same, "sliced_wasserstein", unit="m")) == len(range(0, FRAMES, stride))
    doubled = _compare(setup, [(slab, 2 * flow)] * FRAMES, frames, "doubled").table
    np.testing.assert_allclose(_value(doubled, "kinetic_energy_ratio"), 4.0, rtol=1e-12)
    np.testing.assert_allclose(_value(doubled, "velocity_error"), 1.0, rtol=1e-9)
    np.testing.assert_allclose(_value(doubled, "flow_velocity_ratio_mad"), 1.0, rtol=1e-9)
    np.testing.assert_allclose(_value(doubled, "volume_profile_error"), 0.0, atol=1e-12)


def test_a_candidate_missing_one_reach_has_its_deficit_there(setup):
    config, terrain, radius, slab, flow, s, _ = setup
    edges = width.s_bin_edges(terrain, config["metrics"]["s_bins"])
    gap = (s >= edges[4]) & (s < edges[5])
    result = _compare(setup, [(slab[~gap], flow[~gap])] * FRAMES, [(slab, flow)] * FRAMES, "gap")
    np.testing.assert_allclose(_value(result.table, "volume_deficit_max"), 1.0)
    np.testing.assert_allclose(_value(result.table, "volume_deficit_s"), 0.5 * (edges[4] + edges[5]))
    profile = result.profile[result.profile.metric == "volume_ratio"].set_index("s_bin")["value"]
    assert profile[4] == 0.0
    np.testing.assert_allclose(profile.drop(4), 1.0)


def test_a_candidate_jumping_between_two_states_flickers_against_a_slowly_moving_truth(setup):
    config, terrain, radius, slab, flow, *_ = setup
    step = np.array([0.0, 0.0, 0.1 * radius])  # the truth rises slowly: a little change each frame
    truth = [(slab + k * step, flow) for k in range(FRAMES)]
    jump = np.array([0.0, 0.0, 3.0 * radius])
    candidate = [(slab + (k % 2) * jump, flow) for k in range(FRAMES)]
    table = _compare(setup, candidate, truth, "flicker").table
    assert _value(table, "flicker_occupancy_ratio", frame=-1)[0] > 5.0
    assert _value(table, "flicker_acceleration_ratio", frame=-1)[0] > 1e3  # the truth moves uniformly: ~0
    accelerations = _value(table, "acceleration_rms_candidate")
    np.testing.assert_allclose(accelerations, 2 * np.linalg.norm(jump) * RATE**2, rtol=1e-9)
    np.testing.assert_allclose(_value(table, "acceleration_rms_truth"), 0.0, atol=1e-9)  # uniform motion


def _table(label, values):
    rows = []
    for metric, value in values.items():
        frame, unit = (-1, "1") if metric.startswith(("flicker", "volume_", "flow_velocity")) else (0, "1")
        for u in (("m", "spacing") if metric.startswith("sliced") else (unit,)):
            rows.append((label, "bend", frame, np.nan if frame < 0 else 0.0, metric, value, u))
    return pd.DataFrame(rows, columns=COMPARISON_COLUMNS)


def test_summary_gives_the_new_metrics_floor_multiples_and_the_configured_criterion():
    floor = {"velocity_error": 0.1, "kinetic_energy_error": 0.05, "sliced_wasserstein": 0.002,
             "flicker_occupancy_error": 0.2, "volume_profile_error": 0.01, "flow_velocity_ratio_mad": 0.1}
    method = {"velocity_error": 0.3, "kinetic_energy_error": 0.05, "sliced_wasserstein": 0.02,
              "flicker_occupancy_error": 0.1, "volume_profile_error": 0.01, "flow_velocity_ratio_mad": 0.1}
    tables = [_table("bend/B", method)], [_table("bend/floor", floor)]
    row = summarize(*tables, 4.0).set_index("label").loc["bend/B"]
    assert row.velocity_error_x_floor == pytest.approx(3.0)
    assert row.kinetic_energy_error_x_floor == pytest.approx(1.0)
    assert row.sliced_wasserstein_x_floor == pytest.approx(10.0)
    assert row.flicker_occupancy_error_x_floor == pytest.approx(0.5)
    assert row.breaks_down and row.worst_x_floor == pytest.approx(10.0)  # all multiples count by default
    held = summarize(*tables, 4.0, breakdown_errors=["velocity_error_x_floor", "flicker_occupancy_error_x_floor"])
    held = held.set_index("label").loc["bend/B"]
    assert not held.breaks_down and held.worst_x_floor == pytest.approx(3.0)
    with pytest.raises(ValueError, match="breakdown_errors"):
        summarize(*tables, 4.0, breakdown_errors=["chamfer"])


def test_schema_lists_every_floor_multiple_for_charts_and_criterion():
    schema = yaml.safe_load(open("workflows/schemas/config.schema.yaml"))["properties"]
    multiples = [column for column, _, _ in FLOOR_COLUMNS]
    assert schema["metrics"]["properties"]["breakdown_errors"]["items"]["enum"] == multiples
    for key in ("accuracy_errors", "stability_errors"):
        assert schema["render"]["properties"][key]["items"]["enum"] == multiples + [WORST_COLUMN]


def test_several_floor_pairs_give_a_median_floor_intervals_and_a_significant_breakdown_only():
    # five seed pairs of floor Chamfer 1, 2, 3, 4, 10 mm: the floor is their median 3 mm; B's 15 mm
    # is 5x it, within [15/10, 15/1] = [1.5, 15]: above 4x at the median, not significantly so
    floors = [_table(f"bend/noise floor {k}", {"sliced_wasserstein": v}) for k, v in
              enumerate([0.001, 0.002, 0.003, 0.004, 0.010])]
    methods = [_table("bend/B", {"sliced_wasserstein": 0.015}), _table("bend/A", {"sliced_wasserstein": 0.15})]
    criterion = ["sliced_wasserstein_x_floor"]
    table = summarize(methods, floors, 4.0, breakdown_errors=criterion).set_index("label")
    b, a = table.loc["bend/B"], table.loc["bend/A"]
    assert b.floor_pairs == 5
    assert (b.sliced_wasserstein_x_floor, b.sliced_wasserstein_x_floor_lo, b.sliced_wasserstein_x_floor_hi) == \
        pytest.approx((5.0, 1.5, 15.0))
    assert b.worst_x_floor == pytest.approx(5.0) and not b.breaks_down  # not significant
    assert a.worst_x_floor_lo == pytest.approx(15.0) and a.breaks_down  # 15x even against the largest pair
    assert table.loc["bend/noise floor 2"].sliced_wasserstein_x_floor == pytest.approx(1.0)  # the median pair
    # the interval's percentiles are configurable: the 25th-75th of the pairs (2 and 4 mm)
    quartiles = summarize(methods, floors, 4.0, breakdown_errors=criterion, interval_percentiles=(25, 75))
    b = quartiles.set_index("label").loc["bend/B"]
    assert (b.sliced_wasserstein_x_floor_lo, b.sliced_wasserstein_x_floor_hi) == pytest.approx((15 / 4, 15 / 2))
    # one pair: the interval is the value itself, and the verdict that of the value
    single = summarize(methods, floors[2:3], 4.0, breakdown_errors=criterion).set_index("label").loc["bend/B"]
    assert single.sliced_wasserstein_x_floor_lo == single.sliced_wasserstein_x_floor_hi == pytest.approx(5.0)
    assert single.breaks_down


def test_replicates_of_a_label_give_its_median_and_widen_its_interval():
    floors = [_table("bend/noise floor", {"sliced_wasserstein": 0.002})]
    seeds = [0.006, 0.010, 0.020]  # B with three seeds of its target: 3x, 5x, 10x the floor
    main, *others = [_table("bend/B", {"sliced_wasserstein": v}) for v in seeds]
    table = summarize([main], floors, 4.0, breakdown_errors=["sliced_wasserstein_x_floor"], replicates=others)
    b = table.set_index("label").loc["bend/B"]
    assert b.replicates == 3 and b.sliced_wasserstein_m == pytest.approx(0.010)
    assert (b.sliced_wasserstein_x_floor, b.sliced_wasserstein_x_floor_lo, b.sliced_wasserstein_x_floor_hi) == \
        pytest.approx((5.0, 3.0, 10.0))
    assert not b.breaks_down  # 5x at the median, but one seed's 3x holds: not significant
    assert (b.sliced_wasserstein_m_lo, b.sliced_wasserstein_m_hi) == pytest.approx((0.006, 0.020))  # its own spread
    with pytest.raises(ValueError, match="replicates of label"):
        summarize([main], floors, 4.0, replicates=[_table("bend/C", {"sliced_wasserstein": 0.01})])


def test_a_one_sided_error_takes_its_floor_from_both_directions_of_the_seed_pair():
    # the second seed holds more water in every reach: its deficit against the first is 0, the
    # first's against it (the excess) 0.05; the floor is 0.05, not 0 (which made every multiple infinite)
    floors = [_table("bend/noise floor", {"volume_deficit_max": 0.0, "volume_excess_max": 0.05})]
    methods = [_table("bend/B", {"volume_deficit_max": 0.5, "volume_excess_max": 0.0})]
    b = summarize(methods, floors, 4.0, breakdown_errors=["volume_deficit_max_x_floor"]).set_index("label").loc["bend/B"]
    assert b.volume_deficit_max_x_floor == pytest.approx(10.0) and b.breaks_down
    # a pair whose deficit is the larger direction keeps it
    floors = [_table("bend/noise floor", {"volume_deficit_max": 0.1, "volume_excess_max": 0.05})]
    b = summarize(methods, floors, 4.0).set_index("label").loc["bend/B"]
    assert b.volume_deficit_max_x_floor == pytest.approx(5.0)


def test_pooled_floors_take_every_multiple_against_the_familys_pairs_together():
    from riverstudy.metrics.summary import pool_floors

    # three strengths of one family, floors 1, 2 and 10 mm; B's 8 mm at the second strength is 4x its
    # own point's floor, but 4x the family's median (2 mm), within [8/10, 8/1]: not significant
    floors = [_table(f"bend@{k}/noise floor", {"sliced_wasserstein": v}) for k, v in enumerate([0.001, 0.002, 0.010])]
    methods = [_table(f"bend@{k}/B", {"sliced_wasserstein": v}) for k, v in enumerate([0.003, 0.008, 0.030])]
    for table, k in zip(floors + methods, [0, 1, 2, 0, 1, 2]):
        table["terrain"] = f"bend@{k}"
    criterion = ["sliced_wasserstein_x_floor"]
    tables = [summarize([m], [f], 4.0, breakdown_errors=criterion) for m, f in zip(methods, floors)]
    sweep = pd.concat(tables, ignore_index=True)
    family = sweep["terrain"].str.split("@").str[0]
    pooled = pool_floors(sweep, family, 4.0, criterion).set_index("label")
    b = pooled.loc["bend@1/B"]
    assert (b.sliced_wasserstein_x_floor, b.sliced_wasserstein_x_floor_lo, b.sliced_wasserstein_x_floor_hi) == \
        pytest.approx((4.0, 0.8, 8.0))
    assert b.worst_x_floor == pytest.approx(4.0) and not b.breaks_down
    assert pooled.loc["bend@2/B"].worst_x_floor_lo == pytest.approx(3.0)  # 30 mm over the largest floor, 10 mm
    assert sweep.set_index("label").loc["bend@2/B"].sliced_wasserstein_x_floor == pytest.approx(3.0)  # its own pair
    # the floors' own rows are left as they are
    assert pooled.loc["bend@0/noise floor"].sliced_wasserstein_x_floor == pytest.approx(1.0)
