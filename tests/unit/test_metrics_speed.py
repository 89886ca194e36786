"""Metrics of a 10^5-particle frame pair: every measure finite at the scale of a real frame.

How long it takes is measured side by side in ``benchmarks/metrics_frame_pair.py``, not here:
a timed test fails on a loaded machine and says nothing about the code.
"""

import numpy as np
import pytest

from riverstudy.config import load_config
from riverstudy.io.particles import ParticleSequenceReader, ParticleSequenceWriter
from riverstudy.metrics.compare import MetricSettings, compare_sequences
from riverstudy.metrics.density import CandidateDensity
from riverstudy.metrics.synthetic import channel_slab
from riverstudy.stage import set_threads
from riverstudy.terrain.from_config import terrain_from_config

PARTICLES = 100_000
RADIUS = 0.0023  # small enough that a slab in the tiny channel holds 10^5 particles


def _write(path, positions):
    # moving water (0.3 m/s along x, a little noise): the motion metrics need a truth that moves
    velocities = np.array([0.3, 0.0, 0.0]) + np.random.default_rng(len(positions)).normal(scale=0.02,
                                                                                          size=positions.shape)
    with ParticleSequenceWriter(path, {}, RADIUS, 20.0) as writer:
        writer.write_frame(0.5, positions, velocities, np.full(len(positions), 1000.0), np.arange(len(positions)))
    return path


@pytest.mark.slow
def test_frame_pair_of_1e5_particles_gives_finite_metrics(tmp_path):
    config = load_config("workflows/config/tiny.yaml")
    set_threads(config["study"]["threads"])
    terrain = terrain_from_config(config, "bend")
    truth = channel_slab(terrain, RADIUS, 0.17, 0.06, (terrain.emitter.s, terrain.outlet_s))
    assert len(truth) >= PARTICLES
    rng = np.random.default_rng(0)
    truth = truth[rng.permutation(len(truth))[:PARTICLES]]
    candidate = truth + rng.normal(scale=0.3 * RADIUS, size=truth.shape)
    paths = _write(tmp_path / "c.h5", candidate), _write(tmp_path / "t.h5", truth)
    warm = _write(tmp_path / "w.h5", truth[:2000])
    settings = MetricSettings.from_config(config, workers=config["study"]["threads"])
    density = CandidateDensity.from_config(terrain, RADIUS, config)  # once per comparison, not per frame
    with ParticleSequenceReader(warm) as c, ParticleSequenceReader(warm) as t:  # compile / load Numba caches
        compare_sequences(c, t, terrain, settings, "warm", "bend", density=density)
    with ParticleSequenceReader(paths[0]) as c, ParticleSequenceReader(paths[1]) as t:
        table = compare_sequences(c, t, terrain, settings, "speed", "bend", density=density).table
    assert np.isfinite(table[table.metric == "compression_mean"].value).all()
    frame = table[(table.frame == 0) & (table.metric != "volume_deficit_s")]  # NaN where no reach is short
    assert np.isfinite(frame.value).all() and {"chamfer", "iou", "compression_mean", "velocity_error",
                                               "sliced_wasserstein"} <= set(frame.metric)
    # a perturbation of 0.3 r: the Chamfer distance is of that order, far below a spacing
    assert 0 < frame[(frame.metric == "chamfer") & (frame.unit == "m")].value.iloc[0] < RADIUS
