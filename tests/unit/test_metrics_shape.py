"""Shape metrics: Chamfer / Hausdorff on known transforms, occupancy IoU against analytic boxes."""

import numpy as np
import pytest

from riverstudy.metrics import shape
from riverstudy.metrics.synthetic import box_lattice

RADIUS = 0.01
VOXEL = 0.02


def _occupied(grid, points, radius, support):
    return shape.occupancy(shape.volume_fraction(grid, points, radius, support), 0.5)


def test_identical_sets_have_zero_distance_and_unit_iou():
    points = box_lattice([0.0, 0.0, 0.0], [0.3, 0.2, 0.1], RADIUS)
    distances = shape.shape_distances(points, points.copy(), 95.0, workers=2)
    assert distances.chamfer == 0.0
    assert distances.hausdorff == 0.0
    grid = shape.VoxelGrid.for_points([points], VOXEL, 0.1)
    support = shape.occupancy_support_radius([RADIUS], VOXEL, 2.0)
    occupied = _occupied(grid, points, RADIUS, support)
    assert occupied.any()
    assert shape.iou(occupied, _occupied(grid, points.copy(), RADIUS, support)) == 1.0


@pytest.mark.parametrize("direction", [[1.0, 0.0, 0.0], [0.3, -0.5, 0.8]])
def test_shifted_lattice_chamfer_equals_shift(direction):
    # Below half the spacing, each particle's nearest neighbour is its own shifted copy.
    points = box_lattice([0.0, 0.0, 0.0], [0.3, 0.2, 0.1], RADIUS)
    shift = 0.35 * RADIUS * np.asarray(direction) / np.linalg.norm(direction)
    distances = shape.shape_distances(points + shift, points, 95.0)
    d = np.linalg.norm(shift)
    assert distances.chamfer == pytest.approx(d, rel=1e-9)
    assert distances.candidate_to_truth == pytest.approx(d, rel=1e-9)
    assert distances.hausdorff == pytest.approx(d, rel=1e-9)


def test_kdtree_distances_match_brute_force():
    rng = np.random.default_rng(3)
    a, b = rng.normal(size=(300, 3)), rng.normal(size=(200, 3)) + 0.5
    brute = np.sqrt(((a[:, None, :] - b[None, :, :]) ** 2).sum(-1)).min(axis=1)
    np.testing.assert_allclose(shape.nearest_distances(a, b, workers=2), brute, rtol=1e-12)
    brute_back = np.sqrt(((b[:, None, :] - a[None, :, :]) ** 2).sum(-1)).min(axis=1)
    distances = shape.shape_distances(a, b, 90.0)
    assert distances.chamfer == pytest.approx(0.5 * (brute.mean() + brute_back.mean()))
    assert distances.hausdorff == pytest.approx(max(np.percentile(brute, 90), np.percentile(brute_back, 90)))
    # percentile 100 is the classic Hausdorff distance
    assert shape.shape_distances(a, b, 100.0).hausdorff == pytest.approx(max(brute.max(), brute_back.max()))


def test_empty_set_is_an_error():
    with pytest.raises(ValueError, match="empty"):
        shape.shape_distances(np.zeros((0, 3)), np.zeros((4, 3)), 95.0)


def _extent(points, radius):
    half = 0.5 * shape.rest_spacing(radius)
    return points.min(axis=0) - half, points.max(axis=0) + half


@pytest.mark.parametrize("radius, voxel, tolerance", [(0.004, VOXEL, 0.02), (0.01, VOXEL, 0.02), (0.01, 0.01, 0.01)])
def test_iou_of_two_boxes_matches_analytic_value(radius, voxel, tolerance):
    # Box faces deliberately off the voxel centres.
    a = box_lattice([0.003, 0.007, 0.011], [0.403, 0.327, 0.251], radius)
    a_lo, a_hi = _extent(a, radius)
    shift = np.array([0.1, 0.06, 0.04])
    b = a + shift
    grid = shape.VoxelGrid.for_points([a, b], voxel, 0.1)
    support = shape.occupancy_support_radius([radius], voxel, 2.0)
    intersection = np.prod(np.clip(a_hi - (a_lo + shift), 0, None))
    volume = np.prod(a_hi - a_lo)
    expected = intersection / (2 * volume - intersection)
    # faces are placed to within half a voxel: the error shrinks with the voxel size
    assert shape.iou(_occupied(grid, a, radius, support), _occupied(grid, b, radius, support)) == pytest.approx(
        expected, abs=tolerance)


def test_occupancy_does_not_depend_on_particle_count():
    fine, coarse = 0.004, 0.02
    # sides in whole coarse cells, so both samplings tile the very same box
    lower = np.array([0.003, 0.007, 0.011])
    upper = lower + shape.rest_spacing(coarse) * np.array([11, 9, 7])
    support = shape.occupancy_support_radius([fine, coarse], VOXEL, 2.0)
    grid = shape.VoxelGrid.spanning(lower, upper, VOXEL, 0.2)
    fine_points, coarse_points = box_lattice(lower, upper, fine), box_lattice(lower, upper, coarse)
    assert len(fine_points) > 100 * len(coarse_points)
    fine_field = shape.volume_fraction(grid, fine_points, fine, support)
    coarse_field = shape.volume_fraction(grid, coarse_points, coarse, support)
    # the field is a volume fraction: it integrates to the particles' volume and is ~1 inside
    for field, points, radius in ((fine_field, fine_points, fine), (coarse_field, coarse_points, coarse)):
        assert field.sum() * grid.cell_volume == pytest.approx(len(points) * shape.particle_volume(radius), rel=1e-9)
        assert field.max() == pytest.approx(1.0, abs=0.02)
    assert shape.iou(shape.occupancy(fine_field, 0.5), shape.occupancy(coarse_field, 0.5)) > 0.98


def test_volume_outside_grid_is_reported():
    points = box_lattice([0.0, 0.0, 0.0], [0.2, 0.2, 0.2], RADIUS)
    grid = shape.VoxelGrid.spanning([0.0, 0.0, 0.0], [0.1, 0.2, 0.2], VOXEL, 0.0)
    field = shape.volume_fraction(grid, points, RADIUS, 0.04)
    assert shape.volume_outside(grid, field, len(points), RADIUS) == pytest.approx(0.5, abs=0.1)
    inside = shape.VoxelGrid.for_points([points], VOXEL, 0.06)
    field = shape.volume_fraction(inside, points, RADIUS, 0.04)
    assert shape.volume_outside(inside, field, len(points), RADIUS) < 1e-9


def test_time_averaged_occupancy_ignores_a_one_frame_splash():
    body = box_lattice([0.0, 0.0, 0.0], [0.4, 0.2, 0.1], RADIUS)
    splash = box_lattice([0.1, 0.05, 0.2], [0.2, 0.15, 0.3], RADIUS)
    grid = shape.VoxelGrid.for_points([body, splash], VOXEL, 0.1)
    support = shape.occupancy_support_radius([RADIUS], VOXEL, 2.0)
    truth, candidate = shape.TimeAveragedField(grid), shape.TimeAveragedField(grid)
    per_frame = []
    for frame in range(4):
        with_splash = np.vstack([body, splash]) if frame == 2 else body
        truth_field = shape.volume_fraction(grid, body, RADIUS, support)
        candidate_field = shape.volume_fraction(grid, with_splash, RADIUS, support)
        truth.add(truth_field)
        candidate.add(candidate_field)
        per_frame.append(shape.iou(shape.occupancy(candidate_field, 0.5), shape.occupancy(truth_field, 0.5)))
    assert min(per_frame) < 0.95
    averaged = shape.iou(shape.occupancy(candidate.mean(), 0.5), shape.occupancy(truth.mean(), 0.5))
    assert averaged == 1.0
    # an empty frame counts: water present in 1 of 4 frames is not part of the mean shape
    sometimes = shape.TimeAveragedField(grid)
    for frame in range(4):
        sometimes.add(truth_field if frame == 0 else None)
    assert not shape.occupancy(sometimes.mean(), 0.5).any()


def test_iou_of_empty_grids_is_nan_and_support_rejects_sub_voxel_reach():
    empty = np.zeros((3, 3, 3), dtype=bool)
    assert np.isnan(shape.iou(empty, empty))
    with pytest.raises(ValueError, match="support_voxels"):
        shape.occupancy_support_radius([0.001], VOXEL, 0.5)


def _reference_deposit(positions, values, volume_per_cell, support_radius, origin, voxel_size, shape_):
    # the deposit in plain Python, channels last as it was stored before: the reference
    field = np.zeros(shape_ + (values.shape[1],))
    reach = support_radius / voxel_size
    inv_support_sq = 1.0 / (support_radius * support_radius)

    def weight(dx, dy, dz):
        q2 = (dx * dx + dy * dy + dz * dz) * inv_support_sq
        return 0.0 if q2 >= 1.0 else (1.0 - q2) * (1.0 - q2) * (1.0 - q2)

    for p in range(len(positions)):
        c = [(positions[p, a] - origin[a]) / voxel_size - 0.5 for a in range(3)]
        low = [int(np.ceil(c[a] - reach)) for a in range(3)]
        high = [int(np.floor(c[a] + reach)) for a in range(3)]
        cells = [(i, j, k) for i in range(low[0], high[0] + 1) for j in range(low[1], high[1] + 1)
                 for k in range(low[2], high[2] + 1)]
        weights = [weight((i - c[0]) * voxel_size, (j - c[1]) * voxel_size, (k - c[2]) * voxel_size)
                   for i, j, k in cells]
        total = 0.0
        for w in weights:
            total += w
        if total <= 0.0:
            continue
        scale = volume_per_cell / total
        for (i, j, k), w in zip(cells, weights):
            if 0 <= i < shape_[0] and 0 <= j < shape_[1] and 0 <= k < shape_[2] and w > 0.0:
                for channel in range(values.shape[1]):
                    field[i, j, k, channel] += scale * w * values[p, channel]
    return field


@pytest.mark.parametrize("support_voxels", [1.0, 2.0, 3.1])
def test_channel_first_deposit_equals_the_plain_stencil_sum(support_voxels):
    rng = np.random.default_rng(int(support_voxels * 10))
    voxel, radius = 0.02, 0.01
    grid = shape.VoxelGrid.spanning(np.zeros(3), np.array([0.2, 0.16, 0.1]), voxel, 0.0)
    positions = rng.uniform(-0.03, [0.23, 0.19, 0.13], size=(300, 3))  # some beyond the grid's faces
    positions[:20] = np.round(positions[:20] / voxel) * voxel  # on voxel faces: stencil ends on exact integers
    velocities = rng.normal(size=positions.shape)
    support = shape.occupancy_support_radius([radius], voxel, support_voxels)
    fraction, momentum = shape.volume_and_momentum(grid, positions, velocities, radius, support)
    expected = _reference_deposit(positions, np.column_stack([np.ones(len(positions)), velocities]),
                                  shape.particle_volume(radius) / grid.cell_volume, support, grid.origin,
                                  grid.voxel_size, grid.shape)
    assert np.count_nonzero(expected[..., 0]) > 100
    assert fraction.flags.c_contiguous and momentum.shape == grid.shape + (3,)
    np.testing.assert_array_equal(fraction, expected[..., 0])
    np.testing.assert_array_equal(momentum, expected[..., 1:])
    np.testing.assert_array_equal(shape.volume_fraction(grid, positions, radius, support), expected[..., 0])
    # a sum over the contiguous fraction is the sum over the former strided channel, to the last bit
    assert fraction.sum() == expected[..., 0].sum()
