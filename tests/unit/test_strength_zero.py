"""Strength 0 (an unchanged terrain) is the stability map's first point: method A must give back
the reference exactly, and every metric of the reference against itself must be 0."""

import numpy as np
import pytest

from riverstudy.config import load_config
from riverstudy.deform.field.method import FieldSettings
from riverstudy.deform.field.sequence import deform_sequence
from riverstudy.io.particles import ParticleSequenceReader, ParticleSequenceWriter
from riverstudy.metrics.compare import MetricSettings, compare_sequences
from riverstudy.metrics.synthetic import channel_slab
from riverstudy.terrain.from_config import terrain_from_config


class _Frames:
    def __init__(self):
        self.frames = []

    def write(self, frame):
        self.frames.append(frame)


@pytest.fixture(scope="module")
def zero_strength(tmp_path_factory):
    config = load_config("workflows/config/tiny.yaml", ["deformations.bend.strength=0"])
    base, unchanged = terrain_from_config(config, "base"), terrain_from_config(config, "bend")
    radius = config["simulation"]["resolutions"]["high"]
    slab = channel_slab(base, radius, 0.16, 0.04, (base.emitter.s, base.outlet_s))
    rng = np.random.default_rng(0)
    path = tmp_path_factory.mktemp("zero") / "reference.h5"
    with ParticleSequenceWriter(path, {}, radius, 20.0) as writer:
        for index in range(3):
            positions = slab + rng.normal(scale=0.1 * radius, size=slab.shape)
            writer.write_frame(0.2 + index / 20.0, positions, rng.normal(size=slab.shape), np.full(len(slab), 1e3),
                               np.arange(len(slab)))
    return config, base, unchanged, path


def test_method_a_at_strength_zero_gives_back_the_reference_bit_for_bit(zero_strength):
    config, base, unchanged, path = zero_strength
    assert unchanged.params != base.params  # the strength-0 terrain carries the (zero-amplitude) bend
    out = _Frames()
    with ParticleSequenceReader(path) as reference:
        run = deform_sequence(reference, out, [base, unchanged],
                              FieldSettings.from_config(config["method_a"], config["study"]["seed"]))
        for index, moved in enumerate(out.frames):
            frame = reference.frame(index)
            np.testing.assert_array_equal(moved.positions, frame.positions)
            np.testing.assert_array_equal(moved.velocities, frame.velocities)
            np.testing.assert_array_equal(moved.ids, frame.ids)
    assert np.all(run.field == 0.0)


def test_the_reference_against_itself_scores_zero_on_every_error(zero_strength):
    config, base, unchanged, path = zero_strength
    with ParticleSequenceReader(path) as candidate, ParticleSequenceReader(path) as truth:
        table = compare_sequences(candidate, truth, unchanged, MetricSettings.from_config(config), "bend/A").table
    values = table.set_index(["frame", "metric", "unit"])["value"]
    errors = ["chamfer", "hausdorff", "velocity_error", "velocity_cells_mismatch", "kinetic_energy_error",
              "flow_velocity_ratio_mad", "volume_profile_error", "volume_deficit_max", "sliced_wasserstein",
              "sliced_wasserstein_phase", "width_ratio_mad", "depth_ratio_mad", "flicker_occupancy_error",
              "flicker_acceleration_error"]
    for metric in errors:
        chosen = values[values.index.get_level_values("metric") == metric]
        assert len(chosen) and np.all(chosen.to_numpy() == 0.0), metric
    assert np.all(values[values.index.get_level_values("metric") == "iou"].to_numpy() == 1.0)
