"""Method B core (riverstudy.deform.pca.method): grouping, frames, PCA transforms, blending, degenerate cases."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from riverstudy.deform.pca.method import (
    BinnedSums,
    FitOptions,
    GroupStatistics,
    blend_transform,
    fit_transforms,
    group_indices,
    group_statistics,
    group_sums,
    plane_frames,
    pool_statistics,
    range_report,
    set_statistics,
    trajectory_tangents,
)

OPTIONS = FitOptions(min_group_particles=10, min_std=1e-6)


def tube(rng, count, length=2.0, half_width=0.15, half_depth=0.05, amplitude=0.2, x0=0.0,
         width_profile=None):
    """Particles filling an elliptic tube around the curve y = amplitude sin(x), z = 0."""
    x = rng.uniform(x0, x0 + length, count)
    radius = np.sqrt(rng.uniform(0.0, 1.0, count))
    angle = rng.uniform(0.0, 2.0 * np.pi, count)
    widen = 1.0 if width_profile is None else width_profile(x)
    u = half_width * widen * radius * np.cos(angle)
    v = half_depth * radius * np.sin(angle)
    slope = amplitude * np.cos(x)
    norm = np.hypot(1.0, slope)
    lateral = np.column_stack([-slope / norm, 1.0 / norm])
    return np.column_stack([x + u * lateral[:, 0], amplitude * np.sin(x) + u * lateral[:, 1], v])


def distance(points, emitter):
    return np.linalg.norm(points - emitter, axis=1)


def fit_sets(ref, tgt, ref_emitter, tgt_emitter, n_groups, options=OPTIONS, binning="equal_width"):
    ref_stats = set_statistics(ref, distance(ref, ref_emitter), n_groups, binning, origin=ref_emitter)
    tgt_stats = set_statistics(tgt, distance(tgt, tgt_emitter), n_groups, binning, origin=tgt_emitter)
    return fit_transforms(ref_stats, tgt_stats, options)


def chamfer(a, b):
    """Symmetric mean nearest-neighbour distance between two point clouds."""
    return 0.5 * (cKDTree(b).query(a)[0].mean() + cKDTree(a).query(b)[0].mean())


def rigid():
    rotation = Rotation.from_euler("zx", [35.0, 10.0], degrees=True).as_matrix()
    return rotation, np.array([0.3, -0.2, 0.1])


# ------------------------------------------------------------------------------ grouping
def test_group_indices_borders_and_outside():
    edges = np.array([0.0, 1.0, 2.0, 3.0])
    q = np.array([-5.0, 0.0, 0.999, 1.0, 2.5, 3.0, 7.0])
    assert group_indices(q, edges).tolist() == [0, 0, 0, 1, 2, 2, 2]


def test_group_statistics_matches_numpy():
    rng = np.random.default_rng(3)
    points = rng.normal(size=(500, 3)) * [1.0, 0.5, 0.2] + [10.0, -3.0, 2.0]
    groups = rng.integers(0, 4, 500)
    centroids, covariances, counts = group_statistics(points, groups, 5)
    for g in range(4):
        members = points[groups == g]
        assert counts[g] == len(members)
        np.testing.assert_allclose(centroids[g], members.mean(axis=0), atol=1e-12)
        np.testing.assert_allclose(covariances[g], np.cov(members.T, bias=True), atol=1e-12)
    assert counts[4] == 0 and np.all(centroids[4] == 0) and np.all(covariances[4] == 0)


def test_streamed_sums_equal_one_batch():
    rng = np.random.default_rng(4)
    points = tube(rng, 6000)
    q = distance(points, np.zeros(3))
    whole = BinnedSums(1e-3, np.zeros(3))
    whole.add(points, q)
    streamed = BinnedSums(1e-3, np.zeros(3))
    for chunk in np.array_split(np.arange(len(q)), 7):
        streamed.add(points[chunk], q[chunk])
    for binning in ("equal_width", "equal_count"):
        a, b = whole.groups(6, binning), streamed.groups(6, binning)
        np.testing.assert_array_equal(a.counts, b.counts)
        np.testing.assert_allclose(a.centroids, b.centroids, atol=1e-12)
        np.testing.assert_allclose(a.covariances, b.covariances, atol=1e-12)
        np.testing.assert_allclose(a.edges, b.edges)


def test_equal_width_edges_exact_to_quantum_and_consistent_with_counts():
    rng = np.random.default_rng(5)
    points = tube(rng, 8000)
    q = distance(points, np.zeros(3))
    quantum = 2e-3
    stats = set_statistics(points, q, 8, "equal_width", quantum=quantum)
    exact = np.linspace(q.min(), q.max(), 9)
    assert np.abs(stats.edges - exact).max() <= quantum
    # The reported edges are the borders the counts were taken with.
    np.testing.assert_array_equal(np.bincount(group_indices(q, stats.edges), minlength=8), stats.counts)


def test_equal_count_balances_groups():
    rng = np.random.default_rng(6)
    points = tube(rng, 9000, width_profile=lambda x: 0.3 + x)  # density varies along the tube
    q = distance(points, np.zeros(3))
    stats = set_statistics(points, q, 9, "equal_count", quantum=1e-4)
    assert np.abs(stats.counts - 1000).max() <= 10
    width = set_statistics(points, q, 9, "equal_width", quantum=1e-4)
    assert np.abs(width.counts - 1000).max() > 100  # the two binnings really differ here


# ------------------------------------------------------------------------ known transforms
def test_rigid_transform_recovered_exactly_for_same_particles():
    rng = np.random.default_rng(7)
    ref = tube(rng, 20000)
    velocities = rng.normal(size=ref.shape)
    rotation, shift = rigid()
    emitter = np.array([-0.1, 0.0, 0.0])
    tgt = ref @ rotation.T + shift
    fit = fit_sets(ref, tgt, emitter, rotation @ emitter + shift, 8)
    moved, moved_velocities = fit.apply(ref, distance(ref, emitter), velocities)
    assert np.abs(moved - tgt).max() < 1e-9
    np.testing.assert_allclose(moved_velocities, velocities @ rotation.T, atol=1e-9)
    np.testing.assert_allclose(fit.det_s, 1.0, atol=1e-9)
    assert all(not flags for flags in fit.flags)


def test_rigid_transform_recovered_in_shape_for_another_sample():
    rng = np.random.default_rng(8)
    ref = tube(rng, 20000)
    rotation, shift = rigid()
    emitter = np.array([-0.1, 0.0, 0.0])
    other = tube(rng, 5000)  # a different (coarser) sample of the same shape, moved rigidly
    tgt = other @ rotation.T + shift
    fit = fit_sets(ref, tgt, emitter, rotation @ emitter + shift, 8)
    moved, _ = fit.apply(ref, distance(ref, emitter))
    exact = ref @ rotation.T + shift
    noise_floor = chamfer(exact, tgt)  # what a perfect deformation scores against this target
    assert chamfer(moved, tgt) < 1.05 * noise_floor
    # Per particle, only the target's sampling noise remains: well below the tube half width (0.15).
    assert np.linalg.norm(moved - exact, axis=1).mean() < 0.1 * 0.15
    assert chamfer(ref, tgt) > 20 * noise_floor


def _mirrored_straight_tube(rng, count):
    """A tube along x whose per-slice covariance is exactly diagonal (mirror images in y and z)."""
    base = np.column_stack([rng.uniform(0.0, 2.0, count), rng.normal(0, 0.12, count), rng.normal(0, 0.04, count)])
    signs = [(1, 1), (-1, 1), (1, -1), (-1, -1)]
    return np.vstack([base * [1.0, sy, sz] for sy, sz in signs])


def test_anisotropic_per_group_scaling_recovered_exactly():
    rng = np.random.default_rng(9)
    ref = _mirrored_straight_tube(rng, 3000)
    n_groups = 6
    edges = np.linspace(0.0, 2.0, n_groups + 1)
    labels = group_indices(ref[:, 0], edges)
    lateral_scale = np.array([0.5, 0.8, 1.0, 1.3, 1.7, 2.0])
    vertical_scale = np.array([3.0, 2.0, 1.2, 1.0, 0.7, 0.4])  # first groups end up deeper than wide
    tgt = ref * np.column_stack([np.ones(len(ref)), lateral_scale[labels], vertical_scale[labels]])

    def stats(points):
        return GroupStatistics(edges, group_sums(points, points[:, 0], labels, n_groups, np.zeros(3)), (0.0, 2.0))

    fit = fit_transforms(stats(ref), stats(tgt), OPTIONS)
    np.testing.assert_allclose(fit.scales[:, 1], lateral_scale, rtol=1e-10)
    np.testing.assert_allclose(fit.scales[:, 2], vertical_scale, rtol=1e-10)
    np.testing.assert_allclose(fit.scales[:, 0], 1.0)
    np.testing.assert_allclose(fit.det_s, lateral_scale * vertical_scale, rtol=1e-10)
    # Axis order follows the channel (lateral first), not the variance: no 90 degree roll.
    np.testing.assert_allclose(np.abs(fit.tgt_frames[:, 1, 1]), 1.0, atol=1e-12)
    np.testing.assert_allclose(fit.ref_frames, fit.tgt_frames, atol=1e-12)


def test_smooth_anisotropic_scaling_recovered_through_binned_grouping():
    rng = np.random.default_rng(10)
    ref = _mirrored_straight_tube(rng, 10000)
    lateral = lambda x: 1.0 + 0.5 * x  # noqa: E731
    vertical = lambda x: 1.5 - 0.4 * x  # noqa: E731
    tgt = ref * np.column_stack([np.ones(len(ref)), lateral(ref[:, 0]), vertical(ref[:, 0])])
    # Grouped by the along-channel coordinate (x here, as B-flow's s on a straight channel): the
    # scaling does not move particles between groups, so only the in-group variation of the
    # scale is left. (Straight-line distance would mix the cross-section into q.)
    origin = np.array([-0.2, 0.0, 0.0])
    ref_stats = set_statistics(ref, ref[:, 0], 10, origin=origin)
    tgt_stats = set_statistics(tgt, tgt[:, 0], 10, origin=origin)
    fit = fit_transforms(ref_stats, tgt_stats, OPTIONS)
    x_mean = fit.ref_centroids[:, 0]
    np.testing.assert_allclose(fit.scales[:, 1], lateral(x_mean), rtol=0.005)
    np.testing.assert_allclose(fit.scales[:, 2], vertical(x_mean), rtol=0.005)


def test_one_group_is_the_global_pca_alignment():
    rng = np.random.default_rng(11)
    ref_axes = Rotation.from_euler("zyx", [20.0, 5.0, -8.0], degrees=True).as_matrix()
    tgt_axes = Rotation.from_euler("zyx", [-15.0, -6.0, 12.0], degrees=True).as_matrix()
    ref = rng.normal(size=(8000, 3)) * [1.0, 0.3, 0.1] @ ref_axes.T + [2.0, 0.5, 0.0]
    tgt = rng.normal(size=(3000, 3)) * [1.3, 0.45, 0.06] @ tgt_axes.T + [2.5, -0.4, 0.3]
    emitter = np.array([-3.0, 0.0, 0.0])
    fit = fit_sets(ref, tgt, emitter, emitter, 1)
    moved, _ = fit.apply(ref, distance(ref, emitter))

    def global_frame(points):
        values, vectors = np.linalg.eigh(np.cov(points.T, bias=True))
        order = np.argsort(values)[::-1]
        axes = vectors[:, order].T
        axes *= np.sign(np.einsum("ij,ij->i", axes, np.eye(3)))[:, None]  # towards +x, +y, +z
        axes[2] = np.cross(axes[0], axes[1])
        return points.mean(axis=0), axes, np.sqrt(values[order])

    ref_c, ref_f, ref_s = global_frame(ref)
    tgt_c, tgt_f, tgt_s = global_frame(tgt)
    scales = np.array([1.0, tgt_s[1] / ref_s[1], tgt_s[2] / ref_s[2]])  # tangent_scale: unit
    expected = tgt_c + (ref - ref_c) @ (tgt_f.T @ np.diag(scales) @ ref_f).T
    assert np.abs(moved - expected).max() < 1e-9


# ---------------------------------------------------------------------------- continuity
def test_blending_is_continuous_across_group_borders_and_nodes():
    rng = np.random.default_rng(12)
    emitter = np.zeros(3)
    ref = tube(rng, 20000)
    tgt = tube(rng, 6000, amplitude=0.35, half_depth=0.08, width_profile=lambda x: 0.6 + 0.5 * x) + [0.0, 0.0, 0.1]
    fit = fit_sets(ref, tgt, emitter, emitter, 8)
    assert fit.valid.all()
    step = 1e-7
    direction = np.array([np.cos(0.15), np.sin(0.15), 0.0])  # a ray from the emitter through the tube
    for border in np.concatenate([fit.ref_edges[1:-1], fit.node_coordinate]):
        probes = emitter + np.outer([border - step, border + step], direction)
        moved, _ = fit.apply(probes, distance(probes, emitter))
        jump = np.linalg.norm((moved - probes)[1] - (moved - probes)[0])
        assert jump < 1e-5
    # Transforming each group on its own would jump at the borders (so the test can fail).
    g = 3
    point = emitter + fit.ref_edges[g] * direction
    homogeneous = np.append(point, 1.0)
    unblended_jump = np.linalg.norm((fit.matrices[g] - fit.matrices[g - 1]) @ homogeneous)
    assert unblended_jump > 1e-3


def test_blend_weights_end_nodes_constant():
    matrices = np.stack([np.eye(4), np.eye(4)])
    matrices[1, :3, 3] = [1.0, 0.0, 0.0]
    nodes = np.array([1.0, 2.0])
    points = np.zeros((4, 3))
    moved, _ = blend_transform(points, np.array([0.0, 1.0, 1.5, 5.0]), nodes, matrices)
    np.testing.assert_allclose(moved[:, 0], [0.0, 0.0, 0.5, 1.0])


# ------------------------------------------------------------------------ degenerate cases
def _finite(fit, points, emitter):
    moved, velocities = fit.apply(points, distance(points, emitter), np.ones_like(points))
    for array in (moved, velocities, fit.matrices, fit.scales, fit.det_s, fit.ref_frames, fit.tgt_frames,
                  fit.ref_std, fit.tgt_std, fit.ref_centroids, fit.tgt_centroids):
        assert np.isfinite(array).all()
    return moved


def test_empty_group_interpolated_from_neighbours():
    rng = np.random.default_rng(13)
    emitter = np.array([-0.5, 0.0, 0.0])
    ref = tube(rng, 10000)
    ref = ref[(ref[:, 0] < 0.8) | (ref[:, 0] > 1.3)]  # a gap: middle groups get no particle
    tgt = tube(rng, 4000, half_width=0.2) + [0.0, 0.1, 0.0]
    fit = fit_sets(ref, tgt, emitter, emitter, 10)
    empty = [g for g, flags in enumerate(fit.flags) if "empty" in flags]
    assert empty and all(fit.ref_counts[g] == 0 for g in empty)
    assert not fit.valid[empty].any()
    for g in empty:
        below = max(k for k in np.flatnonzero(fit.valid) if k < g)
        above = min(k for k in np.flatnonzero(fit.valid) if k > g)
        q = fit.ref_coordinate
        w = (q[g] - q[below]) / (q[above] - q[below])
        np.testing.assert_allclose(fit.matrices[g], (1 - w) * fit.matrices[below] + w * fit.matrices[above], atol=1e-12)
    _finite(fit, ref, emitter)


def test_too_few_particles_group_interpolated():
    rng = np.random.default_rng(14)
    emitter = np.array([-0.5, 0.0, 0.0])
    ref = tube(rng, 10000)
    inside_gap = (ref[:, 0] > 0.8) & (ref[:, 0] < 1.3)
    ref = np.vstack([ref[~inside_gap], ref[inside_gap][:2]])  # two stragglers left in the gap
    tgt = tube(rng, 4000)
    fit = fit_sets(ref, tgt, emitter, emitter, 10)
    too_few = [g for g, flags in enumerate(fit.flags) if "too_few" in flags]
    assert too_few and all(0 < fit.ref_counts[g] < OPTIONS.min_group_particles for g in too_few)
    assert not fit.valid[too_few].any()
    _finite(fit, ref, emitter)


def test_zero_variance_gives_unit_scale():
    rng = np.random.default_rng(15)
    emitter = np.array([-0.5, 0.0, 0.0])
    ref = tube(rng, 10000)
    flat = tube(rng, 4000) * [1.0, 1.0, 0.0]  # a sheet: no vertical spread at all
    fit = fit_sets(ref, flat, emitter, emitter, 6)
    assert all("zero_variance" in flags for flags in fit.flags)
    np.testing.assert_allclose(fit.scales[:, 2], 1.0)
    assert (fit.det_s > 0).all()
    _finite(fit, ref, emitter)


def test_scales_clamped_to_limit():
    rng = np.random.default_rng(16)
    emitter = np.array([-0.5, 0.0, 0.0])
    ref = _mirrored_straight_tube(rng, 3000)
    wide = ref * [1.0, 50.0, 1.0]
    fit = fit_sets(ref, wide, emitter, emitter, 4, options=FitOptions(min_std=1e-6, scale_limit=10.0))
    assert all("scale_clamped" in flags for flags in fit.flags)
    assert fit.scales.max() <= 10.0 + 1e-12


def test_distance_ranges_differ_each_set_binned_over_its_own_range():
    rng = np.random.default_rng(17)
    emitter = np.array([-0.1, 0.0, 0.0])
    ref = tube(rng, 10000, length=2.0)
    short = tube(rng, 3000, length=1.0)  # the target water only reaches half as far
    ref_q, tgt_q = distance(ref, emitter), distance(short, emitter)
    ref_stats = set_statistics(ref, ref_q, 6, origin=emitter)
    tgt_stats = set_statistics(short, tgt_q, 6, origin=emitter)
    report = range_report(ref_stats.coordinate_range, tgt_stats.coordinate_range, 0.1)
    assert report["mismatch"] and report["relative_difference"] > 0.4
    assert tgt_stats.edges[0] == pytest.approx(tgt_q.min()) and tgt_stats.edges[-1] == pytest.approx(tgt_q.max())
    fit = fit_transforms(ref_stats, tgt_stats, OPTIONS)
    moved = _finite(fit, ref, emitter)
    assert distance(moved, emitter).max() < 1.3 * tgt_q.max()  # the reference is squeezed onto the target


def test_fold_back_reported_and_tangents_smoothed():
    centroids = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [1.6, 0.1, 0], [3, 0.2, 0], [4, 0.2, 0]], dtype=float)
    tangents, fold = trajectory_tangents(centroids)
    assert fold.tolist() == [False, False, True, True, False, False]
    np.testing.assert_allclose(np.linalg.norm(tangents, axis=1), 1.0)
    assert (tangents @ np.array([1.0, 0.0, 0.0]) > 0).all()
    assert (np.einsum("ij,ij->i", tangents[1:], tangents[:-1]) > 0).all()


def test_fold_back_flagged_in_fit():
    centroids = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [1.6, 0.1, 0], [3, 0.2, 0]], dtype=float)
    rng = np.random.default_rng(18)
    points = np.vstack([c + rng.normal(size=(50, 3)) * [0.05, 0.1, 0.03] for c in centroids])
    labels = np.repeat(np.arange(5), 50)
    q = labels + 0.5
    stats = GroupStatistics(np.arange(6.0), group_sums(points, q, labels, 5, np.zeros(3)), (0.0, 5.0))
    fit = fit_transforms(stats, stats, OPTIONS)
    assert {"fold_back"} <= fit.flags[2] and {"fold_back"} <= fit.flags[3]
    assert np.isfinite(fit.matrices).all()


def test_coincident_and_single_centroids_give_finite_tangents():
    same = np.zeros((4, 3))
    tangents, _ = trajectory_tangents(same, np.repeat(np.diag([1.0, 0.1, 0.1])[None], 4, axis=0))
    np.testing.assert_allclose(tangents, [[1.0, 0.0, 0.0]] * 4)
    repeated = np.array([[0, 0, 0], [1, 0, 0], [1, 0, 0], [2, 0, 0]], dtype=float)
    tangents, _ = trajectory_tangents(repeated)
    np.testing.assert_allclose(tangents, [[1.0, 0.0, 0.0]] * 4)


def test_vertical_tangent_gets_a_frame():
    tangents = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])
    planes, vertical = plane_frames(tangents)
    assert vertical.tolist() == [False, True, False]
    assert np.isfinite(planes).all()
    for k in range(3):
        frame = np.vstack([tangents[k], planes[k]])
        np.testing.assert_allclose(frame @ frame.T, np.eye(3), atol=1e-12)


def test_isotropic_cross_section_uses_plane_frame():
    rng = np.random.default_rng(19)
    emitter = np.array([-0.5, 0.0, 0.0])
    base = np.column_stack([rng.uniform(0, 2, 4000), rng.normal(0, 0.1, 4000), rng.normal(0, 0.1, 4000)])
    round_tube = np.vstack([base * [1, sy, sz] for sy in (1, -1) for sz in (1, -1)])
    fit = fit_sets(round_tube, round_tube * [1.0, 1.5, 1.0], emitter, emitter, 4)
    assert all("isotropic" in flags for flags in fit.flags)
    np.testing.assert_allclose(np.abs(fit.ref_frames[:, 1, 1]), 1.0, atol=1e-9)  # axis 1 = lateral (y)
    np.testing.assert_allclose(fit.scales[:, 1], 1.5, rtol=0.05)


def test_all_particles_at_one_distance():
    rng = np.random.default_rng(23)
    directions = rng.normal(size=(500, 3))
    shell = directions / np.linalg.norm(directions, axis=1, keepdims=True) * [1.0, 0.5, 0.2]
    shell /= np.linalg.norm(shell, axis=1, keepdims=True)  # every point at distance 1 from the origin
    fit = fit_sets(shell, shell * 1.2, np.zeros(3), np.zeros(3), 5)
    assert fit.valid.sum() == 1 and sum("empty" in flags for flags in fit.flags) == 4
    _finite(fit, shell, np.zeros(3))


def test_no_valid_group_is_an_error():
    rng = np.random.default_rng(20)
    emitter = np.zeros(3)
    ref = tube(rng, 30)
    with pytest.raises(ValueError, match="min_group_particles"):
        fit_sets(ref, ref, emitter, emitter, 6)


def test_spacing_ratio_stretches_along_the_flow():
    rng = np.random.default_rng(21)
    ref = _mirrored_straight_tube(rng, 5000)
    emitter = np.array([-0.5, 0.0, 0.0])
    stretched = ref * [1.5, 1.0, 1.0] + [-0.25, 0.0, 0.0]  # keeps the emitter-side gap similar
    options = FitOptions(min_std=1e-6, tangent_scale="spacing_ratio")
    ref_stats = set_statistics(ref, ref[:, 0], 6, origin=emitter)
    tgt_stats = set_statistics(stretched, stretched[:, 0], 6, origin=emitter)
    fit = fit_transforms(ref_stats, tgt_stats, options)
    np.testing.assert_allclose(fit.scales[:, 0], 1.5, rtol=0.03)
    single = fit_transforms(set_statistics(ref, ref[:, 0], 1), set_statistics(stretched, stretched[:, 0], 1), options)
    assert single.flags[0] >= {"no_spacing"} and single.scales[0, 0] == 1.0


def test_pooled_statistics_equal_superimposed_sums():
    rng = np.random.default_rng(22)
    frames = [tube(rng, 2000) for _ in range(3)]
    stats = [set_statistics(p, p[:, 0], 4, quantum=1e-3) for p in frames]
    pooled = pool_statistics(stats, 1)
    assert pooled.counts.sum() == 6000
    np.testing.assert_array_equal(pooled.edges, stats[1].edges)
    np.testing.assert_allclose(pooled.sums.sum_position, sum(s.sums.sum_position for s in stats))


# ------------------------------------------------------------------------ stray particles
def test_one_stray_particle_does_not_move_the_group_borders():
    """Equal-width borders from the set's own min..max: one particle far downstream used to
    stretch every group of its set, and the fit then mapped each reference group onto the
    wrong slice of the target. The quantile-trimmed range (method_b.range_trim) ignores it."""
    rng = np.random.default_rng(31)
    ref = tube(rng, 20000)
    rotation, shift = rigid()
    emitter = np.array([-0.1, 0.0, 0.0])
    tgt_emitter = rotation @ emitter + shift
    tgt = ref @ rotation.T + shift
    stray = tgt_emitter + np.array([6.0, 0.0, 0.0])  # three tube lengths away
    tgt_with_stray = np.vstack([tgt, stray])
    q_ref, q_tgt = distance(ref, emitter), distance(tgt_with_stray, tgt_emitter)
    n_groups, trim = 8, 0.001
    clean = set_statistics(tgt, distance(tgt, tgt_emitter), n_groups, origin=tgt_emitter, quantum=1e-4, trim=trim)
    for trimmed in (True, False):
        ref_stats = set_statistics(ref, q_ref, n_groups, origin=emitter, quantum=1e-4, trim=trim if trimmed else 0)
        tgt_stats = set_statistics(tgt_with_stray, q_tgt, n_groups, origin=tgt_emitter, quantum=1e-4,
                                   trim=trim if trimmed else 0)
        fit = fit_transforms(ref_stats, tgt_stats, OPTIONS)
        moved, _ = fit.apply(ref, q_ref)
        # the stray joins the last group, which the group before blends with
        interior = group_indices(q_ref, ref_stats.edges) < n_groups - 2
        error = np.linalg.norm(moved - tgt, axis=1)[interior].max()
        if trimmed:
            assert np.abs(tgt_stats.edges[:-1] - clean.edges[:-1]).max() <= 1e-3  # a few quanta; groups are 0.25 wide
            assert abs(tgt_stats.edges[-1] - clean.edges[-1]) <= 1e-3 and q_tgt.max() > clean.edges[-1] + 3.0
            assert error < 2e-3  # only the few-quanta border shifts remain (tube half width 0.15)
        else:
            assert tgt_stats.edges[-1] == q_tgt.max()
            assert error > 0.1  # the untrimmed borders really do break the fit


def test_trimmed_range_leaves_out_the_given_fraction_at_each_end():
    rng = np.random.default_rng(32)
    q = rng.uniform(0.0, 10.0, 100000)
    sums = BinnedSums(1e-3, np.zeros(3))
    sums.add(np.zeros((len(q), 3)), q)
    assert sums.trimmed_range(0.0) == (q.min(), q.max())
    low, high = sums.trimmed_range(0.01)
    np.testing.assert_allclose([low, high], np.quantile(q, [0.01, 0.99]), atol=1e-3)
    with pytest.raises(ValueError, match=r"range_trim 0\.5 .* < 0\.5"):
        sums.trimmed_range(0.5)
