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


@pytest.mark.parametrize("radius", [0.004, 0.01])
def test_iou_of_two_boxes_matches_analytic_value(radius):
    # Box faces deliberately off the voxel centres.
    a_lo = np.array([0.003, 0.007, 0.011])
    a_hi = a_lo + [0.4, 0.32, 0.24]
    shift = np.array([0.1, 0.06, 0.04])
    a = box_lattice(a_lo, a_hi, radius)
    b = box_lattice(a_lo + shift, a_hi + shift, radius)
    grid = shape.VoxelGrid.for_points([a, b], VOXEL, 0.1)
    support = shape.occupancy_support_radius([radius], VOXEL, 2.0)
    intersection = np.prod(np.clip(a_hi - (a_lo + shift), 0, None))
    volume = np.prod(a_hi - a_lo)
    expected = intersection / (2 * volume - intersection)
    assert shape.iou(_occupied(grid, a, radius, support), _occupied(grid, b, radius, support)) == pytest.approx(
        expected, abs=0.01)


def test_occupancy_does_not_depend_on_particle_count():
    lower, upper = np.array([0.003, 0.007, 0.011]), np.array([0.403, 0.327, 0.251])
    fine, coarse = 0.004, 0.02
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
