"""Method C through its plain-array API: known answers of a mass-preserving transfer."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from riverstudy.config import validate_config
from riverstudy.deform.field.method import interpolate
from riverstudy.deform.transfer.method import (
    PathSmoother,
    SmoothedFields,
    TimeKernel,
    TransferSettings,
    bin_particles,
    is_key_frame,
    frame_field,
    smooth_in_space,
    transfer,
    transfer_lattice,
    transport_plan,
)
from riverstudy.methods import deform_transfer
from riverstudy.sph.kernels import fluid_volume_of, spacing_of
from riverstudy.sph.scenes import block_lattice

CONFIG = validate_config({"study": {"name": "t"}, "terrain": {}})
HIGH, LOW = 0.01, 0.02  # particle radii of the reference and the target
BOX = np.array([1.2, 0.24, 0.08])  # a straight reach of river water, x along the flow


def settings(**changes) -> TransferSettings:
    base = TransferSettings.from_config(CONFIG["method_c"], CONFIG["method_a"])
    return dataclasses.replace(base, **changes)


def water(radius: float, box=BOX, jitter: float = 0.0, rng=None) -> np.ndarray:
    """Particles on the cubic lattice of spacing 2 r filling ``box``, optionally jittered."""
    points = block_lattice(np.zeros(3), box, radius)
    if jitter:
        points = points + rng.uniform(-jitter, jitter, points.shape)
    return points


def rotation_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def flow(points: np.ndarray) -> np.ndarray:
    """A smooth river velocity: along x, faster at the surface and mid-channel."""
    u = 0.3 * (1.0 + 2.0 * points[:, 2]) * (1.0 - ((points[:, 1] - 0.12) / 0.2) ** 2)
    return np.stack([u, 0.05 * np.sin(5.0 * points[:, 0]), np.zeros(len(points))], axis=1)


@pytest.mark.parametrize("solver", ["exact", "entropic"])
def test_identical_target_gives_back_the_reference_exactly(solver):
    rng = np.random.default_rng(1)
    positions = water(HIGH, jitter=0.002, rng=rng)
    velocities = flow(positions) + rng.normal(0.0, 0.02, positions.shape)
    carried, field, _ = transfer(positions, velocities, HIGH, positions, velocities, HIGH, settings(solver=solver))
    assert not field.any()
    np.testing.assert_array_equal(carried.positions, positions)
    np.testing.assert_array_equal(carried.velocities, velocities)
    assert carried.uncovered == 0


@pytest.mark.parametrize("solver", ["exact"])
def test_rigid_motion_of_the_reference_is_recovered_to_sampling_accuracy(solver):
    reference = water(HIGH)
    centre = reference.mean(axis=0)
    rotation, shift = rotation_z(np.radians(4.0)), np.array([0.06, 0.05, 0.01])

    def rigid(points):
        return (points - centre) @ rotation.T + centre + shift

    target = rigid(water(LOW))  # the moved water, sampled at the target's resolution
    carried, _, _ = transfer(reference, flow(reference), HIGH, target, np.zeros_like(target), LOW,
                             settings(solver=solver))
    error = carried.positions - rigid(reference)
    distance = np.linalg.norm(error, axis=1)
    motion = np.linalg.norm(rigid(reference) - reference, axis=1)
    # the motion is 1-3 target spacings; the bulk of it is recovered exactly, each particle to
    # within the target's sampling (its spacing), the thin slab's edges being the worst
    assert motion.mean() > 1.0 * spacing_of(LOW)
    assert np.abs(error.mean(axis=0)).max() < 0.05 * spacing_of(LOW), error.mean(axis=0)
    assert np.median(distance) < 0.35 * spacing_of(LOW), np.median(distance)
    assert np.percentile(distance, 90) < 0.6 * spacing_of(LOW), np.percentile(distance, 90)


def test_total_mass_is_conserved_and_the_plan_meets_both_masses():
    rng = np.random.default_rng(2)
    reference = water(HIGH, jitter=0.003, rng=rng)
    target = water(LOW, box=BOX * [0.8, 1.3, 1.0], jitter=0.005, rng=rng) + [0.1, -0.03, 0.0]
    config = settings()
    lattice = transfer_lattice([reference, target], config.lengths(LOW))
    ref_bins = bin_particles(lattice, reference, HIGH)
    tgt_bins = bin_particles(lattice, target, LOW)
    assert ref_bins.volumes.sum() == pytest.approx(len(reference) * fluid_volume_of(HIGH), rel=1e-12)
    plan, _ = transport_plan(ref_bins, tgt_bins, lattice.spacing, config)
    # every reference bin's water goes somewhere, every target bin receives its share of it
    np.testing.assert_allclose(plan.sum(axis=1), ref_bins.volumes / ref_bins.volumes.sum(), rtol=0, atol=1e-12)
    np.testing.assert_allclose(plan.sum(axis=0), tgt_bins.volumes / tgt_bins.volumes.sum(), rtol=0, atol=1e-12)
    carried, _, _ = transfer(reference, flow(reference), HIGH, target, flow(target), LOW, config, lattice)
    assert carried.positions.shape == reference.shape and np.isfinite(carried.positions).all()
    # the carried water fills the target's box: its bins hold the target's volumes (up to the smoothing)
    moved_bins = bin_particles(lattice, carried.positions, HIGH)
    inside = np.isin(moved_bins.nodes, tgt_bins.nodes)
    assert moved_bins.volumes[inside].sum() > 0.9 * moved_bins.volumes.sum()


def test_a_target_with_one_reach_removed_moves_that_reaches_water_and_not_the_rest():
    """Balanced transport (the default, exact plan): the removed reach's water leaves it; the rest
    moves only by what the mass balance asks, the 1D answer, nothing at the river's two ends."""
    reference = water(HIGH)
    low_water = water(LOW)
    gap = (0.5, 0.7)
    target = low_water[(low_water[:, 0] < gap[0]) | (low_water[:, 0] > gap[1])]
    carried, _, _ = transfer(reference, flow(reference), HIGH, target, flow(target), LOW, settings())
    moved = carried.positions - reference
    in_reach = (reference[:, 0] > gap[0]) & (reference[:, 0] < gap[1])
    landed = carried.positions[in_reach, 0]
    # the reach's water leaves it, but a smooth map cannot tear: at the gap's middle, where the water
    # splits upstream and downstream, the map passes through zero over about one map cell (0.08 m
    # of the 0.16 m inner gap), so up to half of the inner gap's water stays there, compressed
    inner = (landed > gap[0] + 0.02) & (landed < gap[1] - 0.02)
    assert inner.mean() < 0.35, inner.mean()
    assert np.abs(landed[inner] - 0.6).max() < 0.06  # and what stays is squeezed towards the middle
    assert np.abs(moved[in_reach, 0]).mean() > 1.0 * spacing_of(LOW)
    # 1D transport of a uniform reach onto [0, 0.5] + [0.7, 1.2]: x -> x * 0.5 / 0.6 left of the gap,
    # mirrored on the right; across and up the channel nothing moves
    expected = np.where(reference[:, 0] < 0.6, reference[:, 0] * (0.5 / 0.6 - 1.0),
                        (reference[:, 0] - 1.2) * (0.5 / 0.6 - 1.0))
    rest = ~in_reach & (np.abs(reference[:, 0] - 0.6) > 0.15)
    assert np.abs(moved[rest, 0] - expected[rest]).mean() < 0.2 * spacing_of(LOW)
    assert np.abs(moved[rest, 1:]).mean() < 0.1 * spacing_of(LOW)
    ends = (reference[:, 0] < 0.08) | (reference[:, 0] > 1.12)
    assert np.linalg.norm(moved[ends], axis=1).mean() < 0.3 * spacing_of(LOW)


def test_velocities_are_the_targets_large_scales_plus_the_references_small_scales():
    rng = np.random.default_rng(4)
    reference = water(HIGH)
    detail = rng.normal(0.0, 0.05, reference.shape)  # the reference's small scales
    target = water(LOW)
    target_velocity = np.tile([0.1, -0.2, 0.03], (len(target), 1))  # the new flow, uniform
    carried, _, _ = transfer(reference, flow(reference) + detail, HIGH, target, target_velocity, LOW, settings())
    np.testing.assert_allclose(carried.positions, reference, atol=1e-9)  # same water: nothing moves
    small = carried.velocities - target_velocity[0]
    # the reference's large-scale flow is gone, its detail (uncorrelated from particle to particle) kept
    assert np.abs(small.mean(axis=0)).max() < 0.01
    correlation = np.corrcoef(small.ravel(), detail.ravel())[0, 1]
    assert correlation > 0.9, correlation
    assert np.linalg.norm(flow(reference) + detail - carried.velocities, axis=1).mean() > 0.2


# ------------------------------------------------------------------------ coherence in time
SEQUENCE_FRAMES = 13
SHORT_BOX = np.array([0.6, 0.24, 0.08])
FLICKERING = {"plan_stride": 1, "time_sigma": 0.0, "space_sigma": 0.0, "path_sigma": 0.0}  # a raw plan per frame


def carried_sequence(velocity: float, jitter: float, rng, **keys) -> np.ndarray:
    """(frames, N, 3) carried positions of a still reference block onto a low-res target moving by
    ``velocity`` target spacings per frame along x, its particles jittered by up to ``jitter``
    spacings afresh in every frame (the sampling noise), through the public API."""
    spacing = spacing_of(LOW)
    reference, low = water(HIGH, SHORT_BOX), water(LOW, SHORT_BOX)
    frames = [{"positions": reference, "velocities": np.zeros_like(reference), "time": 0.1 * k}
              for k in range(SEQUENCE_FRAMES)]
    targets = [{"positions": low + [velocity * spacing * k, 0.02, 0.0] + rng.uniform(-jitter, jitter, low.shape) * spacing,
                "velocities": np.zeros_like(low), "time": 0.1 * k} for k in range(SEQUENCE_FRAMES)]
    result = deform_transfer(frames, targets, reference_radius=HIGH, target_radius=LOW,
                             settings=TransferSettings.defaults(**keys))
    return np.array([frame.positions for frame in result.frames])


def per_frame_rms(steps: np.ndarray) -> np.ndarray:
    """RMS over the particles of each frame's vector (frames, N, 3), in target spacings."""
    return np.sqrt((steps**2).sum(axis=-1).mean(axis=1)) / spacing_of(LOW)


def test_a_stationary_target_gives_maps_that_change_by_less_than_the_sampling_noise():
    """The target's particles jitter by 0.2 spacings from frame to frame; a plan per frame follows
    that jitter (its maps move the water by ~0.09 spacings a frame), the default fits in time and
    along the paths must not: the carried water stays put to well below the noise."""
    rng = np.random.default_rng(5)
    smooth = per_frame_rms(np.diff(carried_sequence(0.0, 0.2, rng), axis=0))
    flicker = per_frame_rms(np.diff(carried_sequence(0.0, 0.2, rng, **FLICKERING), axis=0))
    assert flicker.mean() > 0.05, flicker  # the test sees a flickering map
    # at most a seventh of the noise at any frame: the one-sided fit at the sequence's ends varies most
    assert smooth.max() < 0.03, smooth
    assert smooth.mean() < 0.25 * flicker.mean()


def test_a_target_at_constant_velocity_gives_displacements_linear_in_time_across_plan_frames():
    """A target moving 0.3 spacings per frame (sampled afresh each frame): the carried water moves
    with it, linearly in time: zero second difference up to the sampling noise at every frame,
    the plan frames (every 3rd) and the sequence's ends included, and no lag. Linear interpolation
    between plans (time_sigma 0) puts each plan's error into a kink at its frame, a plan per frame
    into every frame: both fail the bound."""
    rng = np.random.default_rng(8)
    velocity = 0.3
    carried = carried_sequence(velocity, 0.2, rng, plan_stride=3)
    second = per_frame_rms(carried[2:] - 2 * carried[1:-1] + carried[:-2])
    assert second.max() < 0.01, second
    mean_move = (carried - carried[0]).mean(axis=1)[:, 0] / spacing_of(LOW)
    np.testing.assert_allclose(mean_move, velocity * np.arange(SEQUENCE_FRAMES), rtol=0, atol=0.05)
    for keys in (dict(plan_stride=3, time_sigma=0.0, space_sigma=0.0, path_sigma=0.0), FLICKERING):
        moving = carried_sequence(velocity, 0.2, rng, **keys)
        assert per_frame_rms(moving[2:] - 2 * moving[1:-1] + moving[:-2]).max() > 0.02, keys


@pytest.mark.parametrize("frames, stride, sigma", [(13, 3, 6.0), (13, 3, 0.0), (20, 6, 2.0), (8, 1, 1.5), (1, 3, 6.0),
                                                   (7, 4, 30.0)])
def test_time_kernel_keeps_a_map_linear_in_time_at_every_frame(frames, stride, sigma):
    rng = np.random.default_rng(7)
    start, slope = rng.normal(size=(2, 2, 2, 3)), rng.normal(size=(2, 2, 2, 3))
    truth = [start + slope * t for t in range(frames)]
    kernel = TimeKernel(frames, stride, sigma)
    assert list(kernel.keys) == [i for i in range(frames) if is_key_frame(i, frames, stride)]
    smoothed = SmoothedFields(kernel)
    held = SmoothedFields.most_held(kernel)
    fields = []
    for key in kernel.keys:
        fields += smoothed.add(truth[key])
        assert len(smoothed.fields) <= held
    fields += smoothed.finish()
    assert len(fields) == frames
    for frame, (got, want) in enumerate(zip(fields, truth)):
        chosen, weights = kernel.weights(frame)
        assert weights.sum() == pytest.approx(1.0, abs=1e-12)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)
    with pytest.raises(ValueError, match="key"):
        smoothed.add(truth[0])


def test_time_kernel_of_zero_width_is_linear_interpolation_between_plans_and_wider_averages_noise():
    kernel = TimeKernel(8, 3, 0.0)
    assert list(kernel.keys) == [0, 3, 6, 7]
    chosen, weights = kernel.weights(4)
    np.testing.assert_allclose(weights, [2 / 3, 1 / 3], rtol=0, atol=1e-12)
    assert list(kernel.keys[chosen]) == [3, 6]
    assert list(kernel.weights(3)[0]) == [1]  # a plan frame keeps its own plan
    # independent noise on every plan: the wide fit's fields vary much less than the plans'
    rng = np.random.default_rng(3)
    noisy = TimeKernel(60, 1, 6.0)
    plans = rng.normal(size=(60, 1))
    fitted = np.array([weights @ plans[chosen] for chosen, weights in map(noisy.weights, range(60))])
    assert np.std(np.diff(fitted[10:-10], axis=0)) < 0.1 * np.std(np.diff(plans, axis=0))


def test_smoothing_in_space_keeps_rigid_and_uniform_maps_and_removes_dither():
    rng = np.random.default_rng(12)
    shape = (9, 7, 5)
    grid = np.stack(np.meshgrid(*[np.arange(n, dtype=float) for n in shape], indexing="ij"), axis=-1)
    linear = grid @ rng.normal(size=(3, 3)) + rng.normal(size=3)  # any affine map of the nodes
    np.testing.assert_allclose(smooth_in_space(linear, 1.0), linear, rtol=0, atol=1e-10)
    zero = np.zeros(shape + (3,))
    assert smooth_in_space(zero, 1.0) is zero
    assert smooth_in_space(linear, 0.0) is linear
    dither = rng.choice([-0.5, 0.5], size=shape + (3,))  # the plan's floor-or-ceiling of a sub-cell shift
    left = (smooth_in_space(linear + dither, 1.0) - linear)[1:-1, 1:-1, 1:-1]  # the faces keep theirs
    assert np.sqrt(np.mean(left**2)) < 0.3 * 0.5, np.sqrt(np.mean(left**2))


def test_path_smoothing_keeps_displacements_linear_in_time_as_particles_come_and_go():
    """Particles enter and leave (an emitter, an outlet) and frames hold them in any order: each
    particle's displacement, linear in time, comes back exactly; noise on it is averaged down."""
    rng = np.random.default_rng(13)
    frames, particles = 12, 40
    start, slope = rng.normal(size=(particles, 3)), rng.normal(size=(particles, 3))
    born, dies = rng.integers(0, 6, particles), rng.integers(6, frames + 1, particles)
    jitter = rng.normal(0.0, 0.1, (frames, particles, 3))
    for noise in (0.0, 1.0):
        paths = PathSmoother(1.5)
        out = []
        for t in range(frames):
            ids = rng.permutation(np.flatnonzero((born <= t) & (t < dies)))
            out += paths.push(ids, start[ids] + slope[ids] * t + noise * jitter[t, ids], (t, ids))
            assert len(paths.held) <= 2 * paths.reach + 1
        out += paths.finish()
        assert [t for (t, _), _ in out] == list(range(frames))
        errors = np.concatenate([smoothed - (start[ids] + slope[ids] * t) for (t, ids), smoothed in out])
        if noise == 0.0:
            np.testing.assert_allclose(errors, 0.0, rtol=0, atol=1e-9)
        else:  # a particle seen in one frame keeps its own value; the rest are averaged
            assert np.sqrt(np.mean(errors**2)) < 0.75 * 0.1
    values = rng.normal(size=(5, 3))
    (payload, same), = PathSmoother(0.0).push(np.arange(5), values, "frame")  # 0: at once, unchanged
    assert payload == "frame"
    np.testing.assert_array_equal(same, values)


def rigid_case():
    """A reach of reference water and its rigidly moved copy (4 degrees, (6, 5, 1) cm), sampled at the
    target's resolution: (reference, target, the motion as a function)."""
    reference = water(HIGH)
    centre = reference.mean(axis=0)
    rotation, shift = rotation_z(np.radians(4.0)), np.array([0.06, 0.05, 0.01])

    def rigid(points):
        return (points - centre) @ rotation.T + centre + shift

    return reference, rigid(water(LOW)), rigid


def test_a_looser_map_stop_changes_the_map_by_far_less_than_the_plans_dither():
    reference, target, _ = rigid_case()
    tight_settings, loose_settings = settings(), settings(map_tolerance=1e-4)
    assert tight_settings.laplace_tolerance == CONFIG["method_a"]["cg_tolerance"]
    assert loose_settings.laplace_tolerance == 1e-4
    lattice = transfer_lattice([reference, target], tight_settings.lengths(LOW))
    tight, _ = frame_field(lattice, reference, HIGH, target, LOW, tight_settings)
    loose, _ = frame_field(lattice, reference, HIGH, target, LOW, loose_settings)
    # the plan's dither is about 0.4 cells; the stop moves the map by a small fraction of a percent of that
    assert np.abs(loose - tight).max() < 0.002 * spacing_of(LOW), np.abs(loose - tight).max()


def test_coarser_transport_bins_on_the_maps_own_lattice_still_recover_a_rigid_motion():
    """quick.yaml's and scaling.yaml's transport (bins of 1.5 target spacings, one per map node): fewer
    bins, a map as accurate as the default's (same bounds), without bias, conserving the mass."""
    reference, target, rigid = rigid_case()
    coarse = settings(cell=1.5, map_cells=1, map_tolerance=1e-4)
    carried, _, stats = transfer(reference, flow(reference), HIGH, target, np.zeros_like(target), LOW, coarse)
    assert stats["plan_mass"] == pytest.approx(1.0, abs=1e-12)
    error = carried.positions - rigid(reference)
    distance = np.linalg.norm(error, axis=1)
    assert np.abs(error.mean(axis=0)).max() < 0.05 * spacing_of(LOW), error.mean(axis=0)
    assert np.median(distance) < 0.35 * spacing_of(LOW), np.median(distance)
    assert np.percentile(distance, 90) < 0.6 * spacing_of(LOW), np.percentile(distance, 90)


@pytest.mark.parametrize("cell", [1.5, 2.0])
def test_coarser_transport_bins_still_give_back_an_identical_target_exactly(cell):
    rng = np.random.default_rng(1)
    positions = water(HIGH, jitter=0.002, rng=rng)
    velocities = flow(positions)
    carried, field, _ = transfer(positions, velocities, HIGH, positions, velocities, HIGH,
                                 settings(cell=cell, map_cells=1, map_tolerance=1e-4))
    assert not field.any()
    np.testing.assert_array_equal(carried.positions, positions)
    np.testing.assert_array_equal(carried.velocities, velocities)


def trapezoid_water(radius: float, half_bottom: float, bank_slope: float, depth: float = 0.06,
                    length: float = 0.8) -> np.ndarray:
    """Water in a straight channel with sloping banks: |y| < half_bottom + bank_slope z, on the
    cubic lattice of spacing 2 r (thin water at the edges, as over a river's banks)."""
    points = block_lattice(np.array([0.0, -0.5, 0.0]), np.array([length, 0.5, depth]), radius)
    return points[np.abs(points[:, 1]) < half_bottom + bank_slope * points[:, 2]]


def lateral_extent(points: np.ndarray) -> float:
    return float(np.percentile(points[:, 1], 97.5) - np.percentile(points[:, 1], 2.5))


def test_further_passes_take_back_the_narrowing_of_a_barycentric_map_at_shallow_edges():
    """The reference's channel is narrow with steep banks, the target's wide with shallow ones (the
    water at its edges a wedge a few particles thick). One plan's barycentric map pulls the split
    edge bins in: the carried water is narrower than the target's shape sampled at the reference's
    resolution; carrying it onto the target twice more takes back at least 40 % of the gap."""
    high, low = 0.005, 0.01
    reference = trapezoid_water(high, 0.06, 1.5)
    target = trapezoid_water(low, 0.05, 3.0)
    ideal = lateral_extent(trapezoid_water(high, 0.05, 3.0))
    gaps, stats = {}, {}
    for passes in (1, 3):
        carried, _, stats[passes] = transfer(reference, np.zeros_like(reference), high, target, np.zeros_like(target),
                                             low, settings(passes=passes, cell=1.5, map_cells=1))
        gaps[passes] = 1.0 - lateral_extent(carried.positions) / ideal
    assert gaps[1] > 0.03, gaps
    assert 0.0 <= gaps[3] < 0.6 * gaps[1], gaps
    assert "passes" not in stats[1] and len(stats[3]["passes"]) == 2
    assert all(p["bins"][1] == stats[3]["bins"][1] for p in stats[3]["passes"])  # the same target every pass


def test_several_passes_give_back_an_identical_target_exactly_and_still_recover_a_rigid_motion():
    rng = np.random.default_rng(4)
    reference = water(HIGH, jitter=0.002, rng=rng)
    velocities = flow(reference)
    same, field, _ = transfer(reference, velocities, HIGH, reference, velocities, HIGH, settings(passes=3))
    assert not np.any(field)
    np.testing.assert_array_equal(same.positions, reference)
    np.testing.assert_array_equal(same.velocities, velocities)

    reference = water(HIGH)
    centre = reference.mean(axis=0)
    rotation, shift = rotation_z(np.radians(4.0)), np.array([0.06, 0.05, 0.01])

    def rigid(points):
        return (points - centre) @ rotation.T + centre + shift

    target = rigid(water(LOW))
    carried, _, _ = transfer(reference, flow(reference), HIGH, target, np.zeros_like(target), LOW, settings(passes=3))
    distance = np.linalg.norm(carried.positions - rigid(reference), axis=1)
    assert np.median(distance) < 0.35 * spacing_of(LOW), np.median(distance)
    assert np.percentile(distance, 90) < 0.6 * spacing_of(LOW), np.percentile(distance, 90)
