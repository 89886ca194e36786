"""Motion, mass-along-the-river, distribution and flicker metrics against analytic cases."""

import numpy as np
import pytest

from riverstudy.config import validate_config
from riverstudy.metrics import distribution, mass, shape, temporal, velocity, width
from riverstudy.metrics.synthetic import box_lattice, channel_slab
from riverstudy.terrain.from_config import terrain_from_config

RADIUS = 0.01
VOXEL = 0.02
BOX = ([0.0, 0.0, 0.0], [0.24, 0.12, 0.12])


def _cells(grid, points, velocities, radius=RADIUS):
    support = shape.occupancy_support_radius([RADIUS, 0.015], VOXEL, 2.0)
    fraction, momentum = shape.volume_and_momentum(grid, points, velocities, radius, support)
    return velocity.cell_velocity(fraction, momentum, 0.5)


def _grid(*point_sets):
    return shape.VoxelGrid.for_points(point_sets, VOXEL, 0.08)


# ------------------------------------------------------------------------------ velocity
def test_momentum_deposit_keeps_the_volume_fraction_and_a_uniform_velocity():
    points = box_lattice(*BOX, RADIUS)
    grid = _grid(points)
    support = shape.occupancy_support_radius([RADIUS], VOXEL, 2.0)
    u = np.array([0.3, -0.1, 0.05])
    fraction, momentum = shape.volume_and_momentum(grid, points, np.tile(u, (len(points), 1)), RADIUS, support)
    np.testing.assert_allclose(fraction, shape.volume_fraction(grid, points, RADIUS, support), rtol=1e-13, atol=1e-15)
    occupied, cell = velocity.cell_velocity(fraction, momentum, 0.5)
    assert occupied.any()
    np.testing.assert_allclose(cell[occupied], np.tile(u, (np.count_nonzero(occupied), 1)), rtol=1e-12)
    assert np.isnan(cell[~occupied]).all()


def test_identical_velocity_fields_have_zero_error():
    points = box_lattice(*BOX, RADIUS)
    rng = np.random.default_rng(2)
    v = rng.normal(size=points.shape)
    grid = _grid(points)
    error = velocity.velocity_field_error(*_cells(grid, points, v), *_cells(grid, points.copy(), v.copy()))
    assert error.relative_l2 == 0.0
    assert error.cells_mismatch == 0.0


@pytest.mark.parametrize("k", [0.0, 0.5, 2.0, -1.0])
def test_velocity_scaled_by_k_has_relative_error_k_minus_one_and_energy_k_squared(k):
    points = box_lattice(*BOX, RADIUS)
    rng = np.random.default_rng(4)
    v = rng.normal(size=points.shape)
    grid = _grid(points)
    error = velocity.velocity_field_error(*_cells(grid, points, k * v), *_cells(grid, points, v))
    assert error.relative_l2 == pytest.approx(abs(k - 1.0), rel=1e-12, abs=1e-12)
    ratio = velocity.energy_ratio(velocity.kinetic_energy(k * v, RADIUS, 1000.0),
                                  velocity.kinetic_energy(v, RADIUS, 1000.0))
    assert ratio == pytest.approx(k * k, rel=1e-12, abs=1e-15)


def test_kinetic_energy_does_not_depend_on_the_resolution():
    u = np.array([0.4, 0.1, 0.0])
    fine, coarse = box_lattice(*BOX, 0.01), box_lattice(*BOX, 0.015)  # both tile the box exactly
    assert len(fine) != len(coarse)
    energy = {r: velocity.kinetic_energy(np.tile(u, (len(p), 1)), r, 1000.0) for r, p in ((0.01, fine), (0.015, coarse))}
    volume = np.prod(np.subtract(BOX[1], BOX[0]))
    assert energy[0.01] == pytest.approx(0.5 * 1000.0 * volume * u @ u, rel=1e-12)
    assert energy[0.015] == pytest.approx(energy[0.01], rel=1e-12)
    # and the cell velocity field of a uniform flow is the same for both resolutions
    grid = _grid(fine)
    error = velocity.velocity_field_error(*_cells(grid, coarse, np.tile(u, (len(coarse), 1)), 0.015),
                                          *_cells(grid, fine, np.tile(u, (len(fine), 1))))
    assert error.relative_l2 == pytest.approx(0.0, abs=1e-12)


def test_shifted_set_mismatch_is_one_minus_iou_and_a_shear_is_seen_where_shared():
    points = box_lattice(*BOX, RADIUS)
    grid = _grid(points, points + [0.06, 0, 0])
    v = np.column_stack([points[:, 2], np.zeros(len(points)), np.zeros(len(points))])  # shear u = (z, 0, 0)
    occupied, cell = _cells(grid, points, v)
    moved, moved_cell = _cells(grid, points + [0.06, 0, 0], v)
    error = velocity.velocity_field_error(moved, moved_cell, occupied, cell)
    assert error.cells_mismatch == pytest.approx(1.0 - shape.iou(moved, occupied), rel=1e-12)
    assert 0 < error.cells_mismatch < 1
    # a shear moved along x is the same flow where both sets are (cells far enough from the ends
    # average the same particles' velocities): the error stays well below the velocity's size
    assert error.relative_l2 < 0.05
    flipped = velocity.velocity_field_error(*_cells(grid, points, -v), occupied, cell)
    assert flipped.relative_l2 == pytest.approx(2.0, rel=1e-12)


def test_flow_velocity_is_the_component_along_the_tangent_and_bins_average_it():
    v = np.array([[1.0, 2.0, 3.0], [0.0, -1.0, 5.0]])
    tangent = np.array([[0.6, 0.8], [1.0, 0.0]])
    np.testing.assert_allclose(velocity.flow_velocity(v, tangent), [2.2, 0.0])
    rng = np.random.default_rng(1)
    s, values = rng.uniform(0, 1, 500), rng.normal(size=500)
    edges = np.linspace(0.1, 0.9, 5)
    means = velocity.binned_mean(s, values, edges, 1)
    for b in range(4):
        inside = (s >= edges[b]) & (s < edges[b + 1])
        assert means[b] == pytest.approx(values[inside].mean())
    assert np.isnan(velocity.binned_mean(s, values, edges, 1000)).all()


# ------------------------------------------------------------------------ mass along s
def _terrain():
    config = validate_config({
        "study": {"name": "t"},
        "terrain": {"length": 1.2, "width": 0.8, "channel_width": 0.24, "channel_depth": 0.1,
                    "meander_amplitude": 0.08, "meander_wavelength": 1.2, "emitter": {"s": 0.1},
                    "outlet_margin": 0.1},
    })
    return terrain_from_config(config, "base")


def test_identical_volume_profiles():
    edges = np.linspace(0.0, 1.0, 9)
    profile = mass.volume_profile(np.random.default_rng(0).uniform(0, 1, 1000), RADIUS, edges)
    assert profile.sum() == pytest.approx(1000 * shape.particle_volume(RADIUS))
    result = mass.compare_volumes(profile, profile.copy(), edges, 0.0)
    assert (result.profile_error, result.deficit_max, result.total_ratio) == (0.0, 0.0, 1.0)
    assert np.isnan(result.deficit_s)


def test_a_set_missing_one_reach_shows_the_deficit_there_and_nowhere_else():
    terrain = _terrain()
    edges = width.s_bin_edges(terrain, 8)
    radius = 0.008
    full = channel_slab(terrain, radius, 0.16, 0.05, (edges[0], edges[-1]), lattice="channel")
    s_full = terrain.to_channel(full[:, 0], full[:, 1])[0]
    gap = (s_full >= edges[5]) & (s_full < edges[6])  # the sixth reach is dry
    truth = mass.volume_profile(s_full, radius, edges)
    candidate = mass.volume_profile(s_full[~gap], radius, edges)
    result = mass.compare_volumes(candidate, truth, edges, 20 * shape.particle_volume(radius))
    assert result.deficit_max == 1.0
    assert result.deficit_s == pytest.approx(0.5 * (edges[5] + edges[6]))
    assert result.profile_error == pytest.approx(truth[5] / truth.sum())
    assert result.total_ratio == pytest.approx(1.0 - truth[5] / truth.sum())
    np.testing.assert_array_equal(candidate[np.arange(8) != 5], truth[np.arange(8) != 5])  # nowhere else
    assert result.excess_max == 0.0  # the candidate holds nowhere more than the truth
    # the roles swapped: the truth's deficit against the candidate is the candidate's excess
    swapped = mass.compare_volumes(truth, candidate, edges, 20 * shape.particle_volume(radius))
    assert swapped.deficit_max == 0.0 and swapped.excess_max == 1.0


def test_the_excess_is_the_deficit_with_the_roles_swapped():
    edges = np.linspace(0.0, 1.0, 6)
    truth = np.array([4.0, 4.0, 4.0, 4.0, 4.0])
    candidate = np.array([5.0, 4.0, 3.0, 8.0, 4.0])  # short by 1/4 in bin 2, 1/2 of its own water extra in bin 3
    forward, backward = mass.compare_volumes(candidate, truth, edges, 0.0), mass.compare_volumes(truth, candidate, edges, 0.0)
    assert forward.deficit_max == pytest.approx(0.25) and forward.excess_max == pytest.approx(0.5)
    assert (backward.deficit_max, backward.excess_max) == pytest.approx((forward.excess_max, forward.deficit_max))


def test_the_same_water_at_another_resolution_has_the_same_volume_profile():
    terrain = _terrain()
    edges = width.s_bin_edges(terrain, 6)
    profiles = {}
    for radius in (0.008, 0.012):
        slab = channel_slab(terrain, radius, 0.144, 0.048, (edges[0], edges[-1]), lattice="channel")
        profiles[radius] = mass.volume_profile(terrain.to_channel(slab[:, 0], slab[:, 1])[0], radius, edges)
    result = mass.compare_volumes(profiles[0.012], profiles[0.008], edges, 0.0)
    assert result.total_ratio == pytest.approx(1.0, abs=0.03)
    # the bins' edges split rows of particles: each edge moves at most one coarse row of length a to a
    # neighbouring bin (counted in both), so no bin is short by more than a / bin length
    a, length = shape.rest_spacing(0.012), edges[1] - edges[0]
    assert result.profile_error <= 2 * 5 * a / (6 * length)
    assert result.deficit_max <= a / length


# ------------------------------------------------------------------------ distribution
SW = distribution.SlicedWasserstein(projections=64, max_particles=4000, seed=3)


def test_sliced_wasserstein_of_identical_sets_is_zero_and_of_a_shift_is_exact():
    points = np.random.default_rng(0).uniform(size=(6000, 3))
    assert SW.distance(points, points.copy()) == 0.0
    shift = np.array([0.03, -0.01, 0.02])
    directions = SW.directions(3)
    expected = np.sqrt(np.mean((shift @ directions) ** 2))  # each 1-D projection moves by theta . shift
    assert SW.distance(points + shift, points) == pytest.approx(expected, rel=1e-9)
    # over many directions the mean of (theta . e)^2 is 1/3 in 3-D (relative s.d. of the estimate
    # 0.89 / sqrt(P) of the square: 1 % of the distance for P = 2000)
    many = distribution.SlicedWasserstein(projections=2000, max_particles=4000, seed=3)
    assert many.distance(points + shift, points) == pytest.approx(np.linalg.norm(shift) / np.sqrt(3), rel=0.04)


def test_one_dimensional_cost_matches_brute_force_and_pot():
    rng = np.random.default_rng(5)
    a, b = rng.normal(size=(1, 7)), rng.normal(size=(1, 3)) + 0.4
    # brute force: both quantile functions on a fine grid of t (exact up to the grid's resolution)
    t = (np.arange(210000) + 0.5) / 210000
    brute = np.mean((np.sort(a[0])[(t * 7).astype(int)] - np.sort(b[0])[(t * 3).astype(int)]) ** 2)
    assert distribution.quantile_cost(np.sort(a), np.sort(b))[0] == pytest.approx(brute, rel=1e-9)
    ot = pytest.importorskip("ot")
    x, y = rng.normal(size=(500, 6)), rng.normal(size=(321, 6)) * 1.3 + 0.2  # unequal sizes
    directions = SW.directions(6)
    assert SW.distance(x, y) == pytest.approx(
        ot.sliced_wasserstein_distance(x, y, projections=directions, p=2), rel=1e-9)


def test_phase_space_distance_sees_velocities_scaled_by_the_time():
    points = np.random.default_rng(1).uniform(size=(3000, 3))
    v = np.zeros_like(points)
    dv = np.array([0.5, 0.0, 0.0])
    tau = 0.04
    a, b = distribution.phase_space(points, v + dv, tau), distribution.phase_space(points, v, tau)
    assert SW.distance(b, b.copy()) == 0.0
    directions = SW.directions(6)
    expected = np.sqrt(np.mean((tau * dv @ directions[3:]) ** 2))
    assert SW.distance(a, b) == pytest.approx(expected, rel=1e-9)


def test_the_subsample_does_not_change_the_distance_beyond_five_percent():
    # water-like sets of 32 000 particles (lattices, as simulated water at rest density): a box and
    # the same box sheared and shifted along the flow by about one tenth of its depth
    a = box_lattice([0, 0, 0], [0.8, 0.4, 0.1], 0.005)
    b = a.copy()
    b[:, 0] += 0.1 * b[:, 2] + 0.01
    assert len(a) == 32000
    for seed in (3, 4, 5):
        full = distribution.SlicedWasserstein(64, len(a), seed).distance(a, b)
        sub = distribution.SlicedWasserstein(64, 20000, seed).distance(a, b)
        assert sub == pytest.approx(full, rel=0.05)


def test_empty_sets_are_an_error():
    with pytest.raises(ValueError, match="empty"):
        SW.distance(np.zeros((0, 3)), np.zeros((4, 3)))


# ------------------------------------------------------------------------ flicker
def test_a_steady_sequence_does_not_flicker_and_an_alternating_one_does():
    points = box_lattice(*BOX, RADIUS)
    other = points + [0.4, 0, 0]  # a disjoint second state
    grid = _grid(points, other)
    support = shape.occupancy_support_radius([RADIUS], VOXEL, 2.0)
    field = {k: shape.volume_fraction(grid, p, RADIUS, support) for k, p in (("a", points), ("b", other))}
    assert temporal.occupancy_change(field["a"], field["a"].copy()) == 0.0
    assert temporal.occupancy_change(field["b"], field["a"]) == pytest.approx(2.0, rel=1e-12)
    assert np.isnan(temporal.occupancy_change(np.zeros((2, 2, 2)), np.zeros((2, 2, 2))))


def test_acceleration_of_steady_uniform_alternating_and_accelerated_motion():
    rng = np.random.default_rng(3)
    x0 = rng.uniform(size=(200, 3))
    ids = np.arange(200)
    rate = 20.0
    dt = 1.0 / rate
    v, g = np.array([0.3, 0.1, 0.0]), np.array([0.0, 0.0, -9.81])
    uniform = [(ids, x0 + v * k * dt) for k in range(3)]
    assert temporal.rms_acceleration(uniform, rate) == pytest.approx(0.0, abs=1e-9)
    accelerated = [(ids, x0 + 0.5 * g * (k * dt) ** 2) for k in range(3)]
    assert temporal.rms_acceleration(accelerated, rate) == pytest.approx(9.81, rel=1e-9)
    jump = np.array([0.01, 0.0, 0.0])
    alternating = [(ids, x0), (ids, x0 + jump), (ids, x0)]
    assert temporal.rms_acceleration(alternating, rate) == pytest.approx(2 * 0.01 * rate**2, rel=1e-9)
    # pairing is by id, not by row: shuffled rows and a particle leaving change nothing
    order = rng.permutation(200)
    shuffled = [alternating[0], (ids[order], (x0 + jump)[order]), (ids[1:], x0[1:])]
    assert temporal.rms_acceleration(shuffled, rate) == pytest.approx(2 * 0.01 * rate**2, rel=1e-9)


def test_flicker_error_of_the_truths_own_flicker_is_zero():
    truth = np.array([np.nan, 0.1, 0.2, 0.3])
    assert temporal.flicker_error(truth, truth.copy()) == (1.0, 0.0)
    ratio, error = temporal.flicker_error(3 * truth, truth)
    assert ratio == pytest.approx(3.0) and error == pytest.approx(2.0)
    steady = np.zeros(4)
    assert temporal.flicker_error(steady, steady) == (1.0, 0.0)
    assert temporal.flicker_error(truth, steady) == (np.inf, np.inf)


# ------------------------------------------------ fast paths against the computations they replaced
def _both_errors(deposits):
    fast = velocity.deposit_velocity_error(*(value for fraction, momentum in deposits
                                             for value in (shape.occupancy(fraction, 0.5), fraction, momentum)))
    whole = velocity.velocity_field_error(*(value for fraction, momentum in deposits
                                            for value in velocity.cell_velocity(fraction, momentum, 0.5)))
    return fast, whole


def test_deposit_velocity_error_equals_the_error_of_the_whole_cell_velocity_fields():
    rng = np.random.default_rng(11)
    points = box_lattice(*BOX, RADIUS)
    kept = rng.permutation(len(points))[: len(points) * 3 // 4]
    moved = points[kept] + rng.normal(scale=0.01, size=(len(kept), 3))
    grid = _grid(points, moved)
    support = shape.occupancy_support_radius([RADIUS, 0.015], VOXEL, 2.0)
    for truth_velocity in (rng.normal(size=points.shape), np.zeros(points.shape)):
        for candidate_velocity in (rng.normal(size=moved.shape), np.zeros(moved.shape)):
            fast, whole = _both_errors([shape.volume_and_momentum(grid, p, v, RADIUS, support)
                                        for p, v in ((moved, candidate_velocity), (points, truth_velocity))])
            assert 0.0 < whole.cells_mismatch < 1.0
            assert fast == whole  # exactly: the same divisions and sums
    # disjoint sets: nothing shared, NaN in both
    left, right = points[points[:, 0] < 0.08], points[points[:, 0] > 0.16]
    fast, whole = _both_errors([shape.volume_and_momentum(grid, p, np.ones(p.shape), RADIUS, support)
                                for p in (left, right)])
    assert np.isnan(fast.relative_l2) and np.isnan(whole.relative_l2)
    assert fast.cells_mismatch == whole.cells_mismatch == 1.0


def _intersect1d_acceleration(frames, frame_rate):
    # the former pairing by numpy.intersect1d, kept as the reference
    (ids0, x0), (ids1, x1), (ids2, x2) = frames
    common, first, middle = np.intersect1d(ids0, ids1, assume_unique=True, return_indices=True)
    common, kept, last = np.intersect1d(common, ids2, assume_unique=True, return_indices=True)
    if len(common) == 0:
        return float("nan")
    second = x2[last] - 2.0 * x1[middle[kept]] + x0[first[kept]]
    return float(np.sqrt(np.mean(np.sum(second * second, axis=1))) * frame_rate * frame_rate)


def test_sorted_id_pairing_equals_intersect1d_to_the_last_bit():
    rng = np.random.default_rng(7)
    history = temporal.History()
    frames = []
    for step in range(8):
        # particles enter (new ids), leave, and come in any row order; one frame is empty
        ids = rng.permutation(np.unique(rng.integers(step * 40, 2000 + step * 60, size=1500)))
        if step == 5:
            ids = ids[:0]
        positions = rng.normal(size=(len(ids), 3))
        frames = (frames + [(ids, positions)])[-3:]
        history.push(ids, positions)
        if len(frames) == 3:
            expected = _intersect1d_acceleration(frames, 30.0)
            assert temporal.rms_acceleration(history.frames, 30.0) == expected or np.isnan(expected)
            assert np.isnan(temporal.rms_acceleration(history.frames, 30.0)) == np.isnan(expected)
            assert temporal.rms_acceleration(frames, 30.0) == expected or np.isnan(expected)
    disjoint = [(np.arange(5), np.zeros((5, 3))), (np.arange(5, 9), np.zeros((4, 3))), (np.arange(3), np.zeros((3, 3)))]
    assert np.isnan(temporal.rms_acceleration(disjoint, 30.0))
