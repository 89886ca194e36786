"""Issue 9, item 3 (second half): property-based tests on random particle sets and deformations.

Whatever the particle set (including degenerate ones: one particle, coincident particles,
flat or collinear sets, particles far outside the lattice) and whatever the deformation, each
method returns finite positions and velocities, one output particle per input particle, the
same ids in the same order, and the frame's time and densities untouched (correction:
its documented SPH densities). Inputs come from a seed plus structural parameters, so
hypothesis explores shapes and sizes and shrinks failures to small, readable cases.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from riverstudy.config import load_config
from riverstudy.deform.correction.sequence import FrameCorrector
from riverstudy.deform.field.laplace import solve_laplace
from riverstudy.deform.field.lattice import Lattice
from riverstudy.deform.field.method import StreamingSummary, assign_correspondences, deform_frame, summarize
from riverstudy.deform.pca.method import FitOptions, fit_transforms, set_statistics
from riverstudy.deform.pca.sequence import SequenceFit, apply_sequence
from riverstudy.io.particles import Frame, ParticleSequenceReader, ParticleSequenceWriter
from riverstudy.stage import set_threads
from riverstudy.terrain.from_config import terrain_from_config
from tests.reliability.inputs import TINY

SHAPES = ("blob", "flat", "line", "point", "duplicates")
FAST = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def cloud(rng: np.random.Generator, count: int, shape: str, length: float = 1.0) -> np.ndarray:
    """A stream-like particle cloud along +x of the given degenerate or generic shape."""
    x = rng.uniform(0.0, length, count)
    spread = {"blob": (0.1, 0.03), "flat": (0.1, 0.0), "line": (0.0, 0.0), "point": (0.0, 0.0),
              "duplicates": (0.1, 0.03)}[shape]
    points = np.column_stack([x, rng.normal(0, spread[0], count), rng.normal(0, spread[1], count)])
    if shape == "point" and count:
        points[:] = points[0]
    if shape == "duplicates":
        points[count // 2:] = points[: count - count // 2]
    return points


def frame_of(rng: np.random.Generator, points: np.ndarray, time: float = 0.25) -> Frame:
    count = len(points)
    ids = rng.permutation(10 * count + 1)[:count].astype(np.int64)  # unique, unordered
    return Frame(time, points, rng.normal(size=(count, 3)), rng.uniform(900.0, 1100.0, count), ids)


def assert_same_particles(before: Frame, after: Frame) -> None:
    assert len(after) == len(before)
    np.testing.assert_array_equal(after.ids, before.ids)
    assert after.time == before.time
    assert after.positions.shape == before.positions.shape and after.velocities.shape == before.velocities.shape
    assert np.isfinite(after.positions).all() and np.isfinite(after.velocities).all()
    assert np.isfinite(after.density).all()


class _Collect:
    def __init__(self):
        self.frames = []

    def write(self, frame: Frame) -> None:
        self.frames.append(frame)


class _Distance:
    """Method B's grouping coordinate: distance from a fixed origin (the emitter)."""

    def __init__(self, origin):
        self.origin = np.asarray(origin, dtype=np.float64)

    def coordinate(self, positions):
        return np.linalg.norm(positions - self.origin, axis=1)


# ------------------------------------------------------------------------- method B
@FAST
@given(seed=st.integers(0, 2**32 - 1), ref_count=st.integers(1, 400), tgt_count=st.integers(1, 200),
       ref_shape=st.sampled_from(SHAPES), tgt_shape=st.sampled_from(SHAPES), groups=st.integers(1, 24),
       binning=st.sampled_from(["equal_width", "equal_count"]), min_particles=st.integers(3, 12),
       tangent_scale=st.sampled_from(["unit", "spacing_ratio"]), stretch=st.floats(0.2, 5.0),
       angle=st.floats(-3.2, 3.2), frames=st.integers(1, 3))
def test_method_b_output_is_finite_and_keeps_every_particle(seed, ref_count, tgt_count, ref_shape, tgt_shape,
                                                           groups, binning, min_particles, tangent_scale, stretch,
                                                           angle, frames):
    rng = np.random.default_rng(seed)
    origin = np.array([-0.1, 0.0, 0.0])
    reference = [frame_of(rng, cloud(rng, ref_count, ref_shape), 0.05 * k) for k in range(frames)]
    rotation = np.array([[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]])
    target = cloud(rng, tgt_count, tgt_shape) @ (rotation * [stretch, 1.0, 1.0]).T + rng.normal(size=3)
    distance = _Distance(origin)
    ref_points = np.vstack([frame.positions for frame in reference])
    ref_stats = set_statistics(ref_points, distance.coordinate(ref_points), groups, binning, origin=origin)
    tgt_stats = set_statistics(target, distance.coordinate(target), groups, binning, origin=origin)
    options = FitOptions(tangent_scale=tangent_scale, min_group_particles=min_particles, min_std=1e-6)
    try:
        fit = fit_transforms(ref_stats, tgt_stats, options)
    except ValueError as err:  # the one documented refusal: no group holds enough particles
        assert "min_group_particles" in str(err)
        assume(False)
    assert np.isfinite(fit.node_matrices).all() and np.isfinite(fit.det_s).all() and (fit.det_s > 0).all()
    written = _Collect()
    apply_sequence(reference, written, distance, SequenceFit([fit], [-1], [], len(ref_points), len(target)))
    assert len(written.frames) == frames
    for before, after in zip(reference, written.frames):
        assert_same_particles(before, after)
        np.testing.assert_array_equal(after.density, before.density)


# ------------------------------------------------------------------------- method A
@FAST
@given(seed=st.integers(0, 2**32 - 1), shape=st.tuples(*[st.integers(2, 7)] * 3), spacing=st.floats(0.01, 1.0),
       pairs=st.integers(1, 60), amplitude=st.floats(0.0, 2.0), splat=st.sampled_from(["nearest", "trilinear"]),
       count=st.integers(0, 300), outside=st.floats(0.0, 1.0))
def test_method_a_output_is_finite_and_keeps_every_particle(seed, shape, spacing, pairs, amplitude, splat, count,
                                                           outside):
    rng = np.random.default_rng(seed)
    lattice = Lattice(rng.normal(size=3), spacing, shape)
    p0 = lattice.origin + rng.uniform(0, 1, (pairs, 3)) * (lattice.upper - lattice.origin)
    fixed_mask, fixed_values = assign_correspondences(lattice, p0, p0 + amplitude * rng.normal(size=(pairs, 3)), splat)
    field = solve_laplace(lattice, fixed_mask, fixed_values, solver="direct")
    assert np.isfinite(field).all()
    # particles inside and (a fraction ``outside``) far outside the lattice box
    span = lattice.upper - lattice.origin
    points = lattice.origin + rng.uniform(-0.2, 1.2, (count, 3)) * span
    far = rng.uniform(size=count) < outside
    points[far] += rng.normal(scale=1e3, size=(int(far.sum()), 3))
    before = frame_of(rng, points)
    moved = deform_frame(field, lattice, before.positions, before.velocities)
    after = before.with_positions(moved.positions, moved.velocities)
    assert_same_particles(before, after)
    assert np.isfinite(moved.volume_change).all()
    assert (moved.clamped == ~lattice.contains(points)).all()


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), sizes=st.lists(st.integers(0, 400), min_size=1, max_size=8),
       ties=st.booleans())
def test_streamed_volume_change_summary_equals_the_whole_sample(seed, sizes, ties):
    """Method A's diagnostics summarise det(I + grad v) - 1 frame by frame (bounded memory):
    the same numbers as ``summarize`` over every value at once."""
    rng = np.random.default_rng(seed)
    frames = [rng.normal(scale=0.1, size=size) for size in sizes]
    if ties:
        frames = [np.round(values, 1) for values in frames]
    streamed = StreamingSummary(sum(sizes))
    for values in frames:
        streamed.add(values)
    expected = summarize(np.concatenate(frames))
    got = streamed.result()
    assert got.keys() == expected.keys()
    for key, value in expected.items():
        if value is None:
            assert got[key] is None
        else:
            assert got[key] == pytest.approx(value, rel=1e-12, abs=1e-15), key


# ------------------------------------------------------------------------ correction
@lru_cache(maxsize=1)
def _corrector():
    set_threads(2)
    config = load_config(TINY)
    terrain = terrain_from_config(config, "bend")
    radius = config["simulation"]["resolutions"]["high"]
    return FrameCorrector.for_terrain(config, terrain, radius), terrain


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1), count=st.integers(0, 200), shape=st.sampled_from(SHAPES),
       squeeze=st.floats(0.2, 1.5), sink=st.floats(-0.05, 0.05))
def test_correction_output_is_finite_and_keeps_every_particle(seed, count, shape, squeeze, sink):
    corrector, terrain = _corrector()
    rng = np.random.default_rng(seed)
    s = terrain.emitter.s + 0.3 + 0.1 * cloud(rng, count, shape)[:, 0]
    local = cloud(rng, count, shape) * squeeze
    x, y = terrain.from_channel(s, local[:, 1])
    # water squeezed (or spread) around the bed, some of it sunk into the terrain
    z = terrain.bed_height(s) + 0.02 + local[:, 2] + sink
    before = frame_of(rng, np.column_stack([x, y, z]))
    after, report = corrector(before)
    assert_same_particles(before, after)
    np.testing.assert_array_equal(after.velocities, before.velocities)
    assert report["particles"] == count
    if count:
        floor = terrain.height(after.positions[:, 0], after.positions[:, 1])
        assert (after.positions[:, 2] >= floor - 1e-9).all()


# ------------------------------------------------------------------------ files
@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), counts=st.lists(st.integers(0, 50), min_size=1, max_size=5))
def test_particle_files_keep_counts_ids_and_values(tmp_path_factory, seed, counts):
    rng = np.random.default_rng(seed)
    path = tmp_path_factory.mktemp("roundtrip") / "seq.h5"
    frames = [frame_of(rng, rng.normal(size=(count, 3)), 0.1 * index) for index, count in enumerate(counts)]
    with ParticleSequenceWriter(path, {}, 0.01, 10.0) as writer:
        for frame in frames:
            writer.write(frame)
    with ParticleSequenceReader(path) as reader:
        assert [reader.frame_size(i) for i in range(len(reader))] == counts
        for before, after in zip(frames, reader):
            np.testing.assert_array_equal(after.ids, before.ids)
            np.testing.assert_array_equal(after.positions, before.positions)
            np.testing.assert_array_equal(after.density, before.density)
