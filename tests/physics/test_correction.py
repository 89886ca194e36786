"""Incompressibility correction: compression removed, terrain kept, rest sets untouched, exact densities."""

from __future__ import annotations

import dataclasses

import numba
import numpy as np
import pytest

from riverstudy.config import validate_config
from riverstudy.deform.correction.method import (CorrectionSettings, TerrainFloor, correct_positions,
                                                 interior_compression)
from riverstudy.metrics.shape import shape_distances
from riverstudy.metrics.synthetic import box_lattice, channel_slab
from riverstudy.sph.boundary import terrain_boundary
from riverstudy.sph.density import density_statistics, sph_density
from riverstudy.terrain.from_config import terrain_from_config

RADIUS = 0.008
REST = 1000.0
CONFIG = validate_config({"study": {"name": "t"}, "terrain": {}})
SETTINGS = CorrectionSettings.from_config(CONFIG)
MIN_NEIGHBOURS = CONFIG["metrics"]["interior_min_neighbours"]


def _rest_factor() -> float:
    """Lattice spacing (in units of 2r) whose interior density is the rest density, by bisection."""
    low, high = 0.85, 1.0
    for _ in range(30):
        middle = 0.5 * (low + high)
        lattice = box_lattice([0, 0, 0], [8, 8, 8], 0.5) * 2 * RADIUS * middle
        density, _ = sph_density(lattice, RADIUS, REST)
        centre = np.linalg.norm(lattice - lattice.mean(axis=0), axis=1).argmin()
        low, high = (middle, high) if density[centre] > REST else (low, middle)
    return 0.5 * (low + high)


REST_FACTOR = _rest_factor()


def _compression(positions, boundary=(None, None)) -> dict:
    density, neighbours = sph_density(positions, RADIUS, REST, *boundary)
    return density_statistics(density, REST, neighbours >= MIN_NEIGHBOURS, CONFIG["metrics"]["density_excess"])


def _block(counts, rng, jitter=0.02) -> np.ndarray:
    """Jittered cubic lattice at rest density, counts (nx, ny, nz) particles."""
    spacing = 2 * RADIUS * REST_FACTOR
    points = box_lattice([0, 0, 0], np.asarray(counts, dtype=float), 0.5) * spacing
    return points + rng.normal(0.0, jitter * spacing, points.shape)


@pytest.fixture(scope="module")
def river(tiny_config):
    """The tiny study's base terrain, its boundary samples and floor."""
    terrain = terrain_from_config(tiny_config, "base")
    boundary = terrain_boundary(terrain, RADIUS, CONFIG["simulation"]["boundary_margin"])
    floor = TerrainFloor(terrain, SETTINGS.terrain_clearance * RADIUS)
    return terrain, boundary, floor


def _river_block(terrain, rng):
    """Water at rest density in the flat bed of the channel, bottom layer half a spacing up."""
    slab = channel_slab(terrain, RADIUS * REST_FACTOR, width=0.09, depth=0.06, s_range=(0.35, 0.65))
    return slab + rng.normal(0.0, 0.02 * RADIUS, slab.shape)


def _squeeze(terrain, points, lateral, vertical, sink=0.0):
    """Compress towards the centreline bed: n *= lateral, height above the bed *= vertical, then sink."""
    s, n = terrain.to_channel(points[:, 0], points[:, 1])
    bed = terrain.bed_height(s)
    x, y = terrain.from_channel(s, n * lateral)
    return np.column_stack([x, y, bed + (points[:, 2] - bed) * vertical - sink])


def test_compressed_river_block_is_decompressed_above_the_terrain(river):
    terrain, boundary, floor = river
    rng = np.random.default_rng(3)
    rest = _river_block(terrain, rng)
    compressed = _squeeze(terrain, rest, lateral=0.85, vertical=0.8, sink=1.5 * RADIUS)
    below_before = compressed[:, 2] < terrain.height(compressed[:, 0], compressed[:, 1]) + RADIUS
    assert below_before.sum() > 50  # the bottom layer was pushed into the terrain
    before = _compression(compressed, boundary)
    assert before["compression_mean"] > 0.2

    result = correct_positions(compressed, RADIUS, SETTINGS, *boundary, floor)
    after = _compression(result.positions, boundary)
    assert after["compression_mean"] * 5 <= before["compression_mean"]
    assert after["compression_mean"] <= SETTINGS.tolerance * 1.0001
    assert after["compression_max"] <= SETTINGS.max_compression * 1.0001  # incl. the particles dug out of the bed
    assert result.converged
    height = terrain.height(result.positions[:, 0], result.positions[:, 1])
    assert (result.positions[:, 2] >= height + RADIUS - 1e-12).all()
    np.testing.assert_array_equal(result.pushed_out, below_before)
    # The correction undoes the squeeze roughly, without knowing it: closer to the uncompressed
    # water than the input, mean height within a spacing of it.
    spacing = 2 * RADIUS
    assert shape_distances(result.positions, rest, 95).chamfer < 0.85 * shape_distances(compressed, rest, 95).chamfer
    assert abs(result.positions[:, 2].mean() - rest[:, 2].mean()) < spacing


def test_compressed_free_block_expands_to_rest_within_tolerance():
    rng = np.random.default_rng(4)
    block = _block((14, 14, 10), rng)
    compressed = block * np.array([0.9, 1.0, 0.8])
    before = _compression(compressed)
    result = correct_positions(compressed, RADIUS, SETTINGS)
    after = _compression(result.positions)
    assert before["compression_mean"] > 0.2
    assert after["compression_mean"] * 5 <= before["compression_mean"]
    assert after["compression_max"] < 0.05
    # Unilateral: the block does not end up much larger than the same particles at rest.
    extent_rest = np.ptp(block, axis=0).prod()
    extent_after = np.ptp(result.positions, axis=0).prod()
    assert extent_after < 1.15 * extent_rest


def test_particles_at_rest_density_are_left_unchanged():
    rng = np.random.default_rng(5)
    # Slightly below rest: jitter makes some interior particles read a little denser than rest.
    block = _block((10, 10, 10), rng, jitter=0.01) * 1.01
    assert _compression(block)["compression_max"] == 0.0
    result = correct_positions(block, RADIUS, SETTINGS)
    assert result.iterations == 0
    np.testing.assert_array_equal(result.positions, block)


def test_corrected_set_is_a_fixed_point(river):
    terrain, boundary, floor = river
    rng = np.random.default_rng(6)
    compressed = _squeeze(terrain, _river_block(terrain, rng), lateral=0.9, vertical=0.9)
    once = correct_positions(compressed, RADIUS, SETTINGS, *boundary, floor)
    twice = correct_positions(once.positions, RADIUS, SETTINGS, *boundary, floor)
    moved = np.linalg.norm(twice.positions - once.positions, axis=1)
    assert moved.max() < 1e-9
    assert twice.iterations == 0


def test_free_surface_is_not_pulled_inward():
    rng = np.random.default_rng(7)
    block = _block((12, 12, 12), rng) * 1.02
    centre = block.mean(axis=0)
    radial = block - centre
    core = np.linalg.norm(radial, axis=1) < 3 * 2 * RADIUS
    compressed = block.copy()
    compressed[core] = centre + 0.8 * radial[core]  # a compressed core in water at rest
    result = correct_positions(compressed, RADIUS, SETTINGS)
    displacement = result.positions - compressed
    outward = np.einsum("ij,ij->i", displacement, compressed - centre)
    surface = result.initial_neighbour_count < MIN_NEIGHBOURS
    assert surface.sum() > 300
    # Only repulsion acts: the free surface moves outwards or not at all, the core expands.
    assert outward[surface].min() >= 0.0
    assert outward[core].mean() > 0.0
    assert np.linalg.norm(displacement[core], axis=1).mean() > 0.05 * 2 * RADIUS


def test_step_cap_bounds_every_move():
    rng = np.random.default_rng(8)
    compressed = _block((8, 8, 8), rng) * 0.7
    settings = dataclasses.replace(SETTINGS, max_iterations=1)
    result = correct_positions(compressed, RADIUS, settings)
    step = np.linalg.norm(result.positions - compressed, axis=1)
    assert result.iterations == 1
    assert step.max() <= SETTINGS.max_step * 2 * RADIUS * (1 + 1e-12)
    assert step.max() > 0.5 * SETTINGS.max_step * 2 * RADIUS


def test_returned_densities_are_the_sph_densities(river):
    terrain, boundary, floor = river
    rng = np.random.default_rng(9)
    compressed = _squeeze(terrain, _river_block(terrain, rng), lateral=0.85, vertical=0.85, sink=RADIUS)
    result = correct_positions(compressed, RADIUS, SETTINGS, *boundary, floor)
    for positions, relative, counts in ((compressed, result.initial_relative_density, result.initial_neighbour_count),
                                        (result.positions, result.relative_density, result.neighbour_count)):
        density, neighbours = sph_density(positions, RADIUS, REST, *boundary)
        np.testing.assert_allclose(REST * relative, density, rtol=1e-12)
        np.testing.assert_array_equal(counts, neighbours)


def test_input_order_does_not_matter(river):
    terrain, boundary, floor = river
    rng = np.random.default_rng(10)
    compressed = _squeeze(terrain, _river_block(terrain, rng), lateral=0.85, vertical=0.85)
    order = rng.permutation(len(compressed))
    direct = correct_positions(compressed, RADIUS, SETTINGS, *boundary, floor)
    shuffled = correct_positions(compressed[order], RADIUS, SETTINGS, *boundary, floor)
    np.testing.assert_allclose(shuffled.positions, direct.positions[order], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(shuffled.pushed_out, direct.pushed_out[order])


def test_same_result_for_any_thread_count():
    rng = np.random.default_rng(11)
    compressed = _block((10, 10, 8), rng) * 0.85
    threads = numba.get_num_threads()
    try:
        results = []
        for count in (1, min(2, numba.config.NUMBA_NUM_THREADS)):
            numba.set_num_threads(count)
            results.append(correct_positions(compressed, RADIUS, SETTINGS).positions)
    finally:
        numba.set_num_threads(threads)
    np.testing.assert_array_equal(results[0], results[1])


def test_floor_table_error_bound_holds(river):
    terrain, _, floor = river
    rng = np.random.default_rng(12)
    points = np.column_stack([rng.uniform(*terrain.x_range, 5000), rng.uniform(*terrain.y_range, 5000),
                              np.zeros(5000)])
    exact = floor.exact_floor(points)
    assert (np.abs(floor.table_floor(points) - exact) <= floor.table_error(points)).all()
    points[:, 2] = exact + rng.uniform(-0.5, 0.5, 5000) * RADIUS
    below, heights = floor.below(points)
    np.testing.assert_array_equal(np.sort(below), np.flatnonzero(points[:, 2] < exact))
    np.testing.assert_allclose(heights, exact[below])
    flagged, no_heights = floor.below(points, floors=False)
    np.testing.assert_array_equal(flagged, np.flatnonzero(points[:, 2] < exact))
    assert no_heights is None


def test_bad_input_is_rejected():
    with pytest.raises(ValueError, match="NaN"):
        correct_positions(np.array([[0.0, 0.0, np.nan]]), RADIUS, SETTINGS)
    with pytest.raises(ValueError, match="boundary"):
        correct_positions(np.zeros((3, 3)), RADIUS, SETTINGS, np.zeros((2, 3)), np.zeros(3))
    assert len(correct_positions(np.zeros((0, 3)), RADIUS, SETTINGS).positions) == 0


def test_grid_stage_shortens_the_iteration_on_deep_compression():
    rng = np.random.default_rng(13)
    compressed = _block((16, 16, 16), rng) * np.array([1.0, 1.0, 0.8])
    plain = correct_positions(compressed, RADIUS, SETTINGS)
    staged = correct_positions(compressed, RADIUS, dataclasses.replace(SETTINGS, grid_cell=2.0))
    assert staged.converged and plain.converged
    # One linear solve removes most of the compression; the particle iteration then needs fewer sweeps.
    assert staged.compression_history[1] < 0.4 * staged.compression_history[0]
    assert staged.iterations < plain.iterations
    assert _compression(staged.positions)["compression_mean"] <= SETTINGS.tolerance * 1.0001


def test_late_band_meets_both_criteria_with_no_more_work(river):
    """Once the mean is met only strongly compressed particles act: the criteria still hold
    at the end, and the work is at most that of letting every particle above the dead band act."""
    terrain, boundary, floor = river
    rng = np.random.default_rng(12)
    compressed = _squeeze(terrain, _river_block(terrain, rng), lateral=0.85, vertical=0.8, sink=1.5 * RADIUS)
    results = {band: correct_positions(compressed, RADIUS, dataclasses.replace(SETTINGS, late_band=band),
                                       *boundary, floor) for band in (0.0, 0.5)}
    for result in results.values():
        after = _compression(result.positions, boundary)
        assert result.converged
        assert after["compression_mean"] <= SETTINGS.tolerance * 1.0001
        assert after["compression_max"] <= SETTINGS.max_compression * 1.0001
    assert results[0.5].evaluations <= results[0.0].evaluations


def test_interior_compression_is_the_mean_and_max_over_the_interior():
    rng = np.random.default_rng(14)
    relative = rng.uniform(0.9, 1.1, 1000)
    counts = rng.integers(0, 50, 1000)
    interior = counts >= 25
    compression = np.maximum(relative[interior] - 1.0, 0.0)
    mean, largest = interior_compression(relative, counts, 25)
    assert mean == pytest.approx(compression.mean(), rel=1e-12)
    assert largest == compression.max()
    assert interior_compression(relative, counts, 100) == (0.0, 0.0)
