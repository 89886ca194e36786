"""Method C through its plain-array API: known answers of a mass-preserving transfer."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from riverstudy.config import validate_config
from riverstudy.deform.field.method import interpolate
from riverstudy.deform.transfer.method import (
    FieldWindow,
    KeyFrameFields,
    TransferSettings,
    bin_particles,
    is_key_frame,
    frame_field,
    transfer,
    transfer_lattice,
    transport_plan,
)
from riverstudy.sph.kernels import fluid_volume_of, spacing_of
from riverstudy.sph.scenes import block_lattice

CONFIG = validate_config({"study": {"name": "t"}, "terrain": {}})
HIGH, LOW = 0.01, 0.02  # particle radii of the reference and the target
BOX = np.array([1.2, 0.24, 0.08])  # a straight reach of river water, x along the flow


def settings(**changes) -> TransferSettings:
    base = TransferSettings.from_config(CONFIG["method_c"], CONFIG["method_a"])
    return dataclasses.replace(base, **({"time_window": 1} | changes))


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


def test_a_stationary_target_gives_successive_maps_within_the_sampling_noise():
    rng = np.random.default_rng(5)
    reference = water(HIGH)
    noise = 0.2 * spacing_of(LOW)  # the target's particles jitter by up to this from frame to frame
    config = settings()
    frames = [water(LOW, jitter=noise, rng=rng) + [0.03, 0.02, 0.0] for _ in range(5)]
    lattice = transfer_lattice([reference, *frames], config.lengths(LOW))
    fields = [frame_field(lattice, reference, HIGH, frame, LOW, config)[0]
              for frame in frames]

    def successive_change(fields):
        maps = [interpolate(field, lattice, reference)[0] for field in fields]
        return max(np.linalg.norm(b - a, axis=1).mean() for a, b in zip(maps, maps[1:]))

    raw = successive_change(fields)
    own = max(np.linalg.norm(b - a, axis=1).mean() for a, b in zip(frames, frames[1:]))
    assert raw < 0.5 * own, (raw, own)  # the maps change by less than half the target's own particles
    window = FieldWindow(3)
    smoothed = [out for field in fields for out in window.push(field)] + window.finish()
    assert len(smoothed) == len(fields)
    assert successive_change(smoothed) < raw


def test_field_window_is_the_truncated_centred_mean():
    rng = np.random.default_rng(6)
    fields = [rng.normal(size=(2, 2, 2, 3)) for _ in range(6)]
    for size in (1, 2, 3, 4):
        window = FieldWindow(size)
        out = [o for f in fields for o in window.push(f)] + window.finish()
        before, after = (size - 1) // 2, size // 2
        expected = [np.mean(fields[max(i - before, 0): i + after + 1], axis=0) for i in range(len(fields))]
        assert len(out) == len(expected)
        for got, want in zip(out, expected):
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-15)
        assert len(window.fields) <= size


def test_key_frames_and_the_fields_between_them_linear_in_time():
    assert [i for i in range(8) if is_key_frame(i, 8, 3)] == [0, 3, 6, 7]
    assert [i for i in range(5) if is_key_frame(i, 5, 1)] == [0, 1, 2, 3, 4]
    rng = np.random.default_rng(7)
    start, slope = rng.normal(size=(2, 2, 2, 3)), rng.normal(size=(2, 2, 2, 3))
    truth = [start + slope * t for t in range(8)]  # a map changing linearly in time is recovered exactly
    between = KeyFrameFields()
    fields = [f for i in range(8) if is_key_frame(i, 8, 3) for f in between.add(i, truth[i])]
    assert len(fields) == 8
    for got, want in zip(fields, truth):
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match="increase"):
        between.add(7, truth[7])
