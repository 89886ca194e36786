"""Flow width/depth per s-bin: synthetic slabs of known width in straight and curved channels."""

import numpy as np
import pytest

from riverstudy.config import validate_config
from riverstudy.metrics import shape, width
from riverstudy.metrics.synthetic import channel_slab
from riverstudy.terrain.from_config import terrain_from_config

PERCENTILES = (5.0, 95.0)


def _terrain(meander_amplitude):
    config = validate_config({
        "study": {"name": "t"},
        "terrain": {"length": 1.2, "width": 0.8, "channel_width": 0.24, "channel_depth": 0.1,
                    "meander_amplitude": meander_amplitude, "meander_wavelength": 1.2,
                    "emitter": {"s": 0.1}, "outlet_margin": 0.1},
    })
    return terrain_from_config(config, "base")


def _profile(terrain, points, radius, bins=8):
    channel = width.ChannelCoordinates(terrain)
    s, n, height = channel(points)
    return width.width_profile(s, n, height, radius, width.s_bin_edges(terrain, bins), PERCENTILES, 20)


def test_interval_percentiles_match_dense_sampling():
    rng = np.random.default_rng(5)
    centres = rng.normal(size=400)
    half = 0.3
    dense = (centres[:, None] + np.linspace(-half, half, 2001)[None, :]).ravel()
    for p in (1.0, 5.0, 50.0, 95.0, 99.0):
        assert width.interval_percentiles(centres, half, [p])[0] == pytest.approx(np.percentile(dense, p), abs=2e-3)


def test_equivalent_extent_recovers_uniform_bounds():
    # intervals tiling [-1, 3] exactly
    centres = np.arange(-1.0, 3.0, 0.2) + 0.1
    assert width.equivalent_extent(centres, 0.1, 5.0, 95.0) == pytest.approx((-1.0, 3.0), abs=1e-12)
    with pytest.raises(ValueError, match="percentiles"):
        width.equivalent_extent(centres, 0.1, 95.0, 5.0)


@pytest.mark.parametrize("meander_amplitude", [0.0, 0.08])
@pytest.mark.parametrize("radius", [0.004, 0.01])
def test_slab_width_and_depth(meander_amplitude, radius):
    # Rows along the channel at the rest spacing a: the slab is exactly rows * a wide.
    terrain = _terrain(meander_amplitude)
    spacing = shape.rest_spacing(radius)
    rows, layers = round(0.16 / spacing), round(0.04 / spacing)
    # Offset so no lattice row sits exactly on an s-bin edge, where rounding picks the bin.
    points = channel_slab(terrain, radius, rows * spacing, layers * spacing,
                          (0.05 + 1e-6, terrain.length - 0.05), lattice="channel")
    profile = _profile(terrain, points, radius)
    assert np.all(profile.count >= 20)
    np.testing.assert_allclose(profile.width, rows * spacing, rtol=1e-3)
    np.testing.assert_allclose(profile.depth, layers * spacing, rtol=1e-3)


def test_slab_of_uniform_areal_density_in_a_bend():
    # Water uniform in area (a Cartesian lattice) in a bend: the area element (1 - curvature n)
    # and the lattice's jagged edges move the width by at most a few percent.
    terrain = _terrain(0.08)
    radius = 0.004
    spacing = shape.rest_spacing(radius)
    layers = round(0.04 / spacing)
    points = channel_slab(terrain, radius, 0.2, layers * spacing, (0.05, terrain.length - 0.05), lattice="xy")
    profile = _profile(terrain, points, radius)
    np.testing.assert_allclose(profile.width, 0.2, rtol=0.01)
    np.testing.assert_allclose(profile.depth, layers * spacing, rtol=1e-3)


def test_offset_narrow_slab_ratio_profile():
    terrain = _terrain(0.08)
    radius = 0.005
    s_range = (0.05, terrain.length - 0.05)
    spacing = shape.rest_spacing(radius)
    truth = _profile(terrain, channel_slab(terrain, radius, 25 * spacing, 0.04, s_range, lattice="channel"), radius)
    narrow = _profile(terrain, channel_slab(terrain, radius, 20 * spacing, 0.04, s_range, n_centre=0.02,
                                            lattice="channel"), radius)
    ratio = width.ratio_profile(narrow.width, truth.width)
    np.testing.assert_allclose(ratio, 0.8, rtol=1e-3)
    assert width.mean_abs_deviation_from_one(ratio) == pytest.approx(0.2, abs=1e-3)


def test_sparse_bins_are_nan_and_excluded():
    terrain = _terrain(0.0)
    radius = 0.01
    slab_width = 8 * shape.rest_spacing(radius)
    points = channel_slab(terrain, radius, slab_width, 0.04, (0.1, 0.5), lattice="channel")  # lower reach is dry
    profile = _profile(terrain, points, radius)
    assert np.isnan(profile.width[-1]) and np.isfinite(profile.width[0])
    ratio = width.ratio_profile(profile.width, np.full_like(profile.width, slab_width))
    assert np.isnan(ratio[-1])
    assert width.mean_abs_deviation_from_one(ratio) == pytest.approx(0.0, abs=0.01)
    assert np.isnan(width.mean_abs_deviation_from_one(np.full(3, np.nan)))


def test_profile_average_over_frames():
    edges = np.array([0.0, 1.0, 2.0])
    average = width.ProfileAverage(edges)
    average.add(width.WidthProfile(edges, np.array([1.0, np.nan]), np.array([0.1, np.nan]), np.array([30, 0])))
    average.add(width.WidthProfile(edges, np.array([3.0, 2.0]), np.array([0.3, 0.2]), np.array([30, 30])))
    mean = average.mean()
    np.testing.assert_allclose(mean.width, [2.0, 2.0])
    np.testing.assert_allclose(mean.depth, [0.2, 0.2])
    np.testing.assert_array_equal(mean.count, [2, 1])


# ------------------------------------------------- the compiled profile against the former NumPy loop
def _reference_interval_percentiles(centres, half_width, percentiles):
    # the NumPy formulation the compiled kernel replaced, kept as the reference
    centres = np.asarray(centres, dtype=np.float64)
    fractions = np.asarray(percentiles, dtype=np.float64) / 100.0
    if len(centres) == 0:
        return np.full(fractions.shape, np.nan)
    ends = np.concatenate([centres - half_width, centres + half_width])
    order = np.argsort(ends, kind="stable")
    ends = ends[order]
    open_count = np.cumsum(np.where(order < len(centres), 1.0, -1.0))
    mass = np.concatenate([[0.0], np.cumsum(open_count[:-1] * np.diff(ends))])
    mass /= mass[-1]
    return np.interp(fractions, mass, ends)


def _reference_width_profile(s, n, height, radius, s_edges, percentiles, min_particles):
    # the former per-bin Python loop
    lower, upper = percentiles
    half_cell = 0.5 * shape.rest_spacing(radius)
    bins = len(s_edges) - 1
    index = np.searchsorted(s_edges, s, side="right") - 1
    inside = (index >= 0) & (index < bins)
    index, n, height = index[inside], n[inside], height[inside]
    order = np.argsort(index, kind="stable")
    index, n, height = index[order], n[order], height[order]
    bounds = np.searchsorted(index, np.arange(bins + 1))
    count = np.diff(bounds)
    result = np.full((2, bins), np.nan)
    for b in range(bins):
        if count[b] < min_particles:
            continue
        part = slice(bounds[b], bounds[b + 1])
        extents = []
        for values in (n[part], height[part]):
            low, high = _reference_interval_percentiles(values, half_cell, [lower, upper])
            span = (high - low) / (upper - lower)
            extents.append((float(low - lower * span), float(high + (100.0 - upper) * span)))
        result[0, b] = extents[0][1] - extents[0][0]
        result[1, b] = extents[1][1]
    return result, count


def _clumpy_centres(rng, size):
    # gaps between clusters (a CDF with flat stretches), repeated values and exact ties of interval ends
    centres = np.concatenate([rng.normal(0.0, 0.05, size // 2), rng.normal(0.6, 0.02, size // 4),
                              np.round(rng.uniform(-0.2, 0.2, size - size // 2 - size // 4), 2)])
    return rng.permutation(centres)


@pytest.mark.parametrize("seed", range(6))
def test_interval_percentiles_equal_the_former_numpy_code(seed):
    rng = np.random.default_rng(seed)
    half = [0.005, 0.01, 0.05][seed % 3]  # 0.01: half the rounding step, so interval ends coincide
    percentiles = [0.0, 1.0, 5.0, 37.5, 50.0, 95.0, 100.0]
    for size in (1, 2, 3, 17, 400):
        centres = _clumpy_centres(rng, size)
        np.testing.assert_array_equal(width.interval_percentiles(centres, half, percentiles),
                                      _reference_interval_percentiles(centres, half, percentiles))
    assert np.isnan(width.interval_percentiles([], half, [5.0, 95.0])).all()
    # intervals that tile a line exactly (binary fractions): every upper end equals the next lower end
    tiles = rng.permutation(np.repeat(np.arange(12) * 0.25, [1, 2, 1, 3, 1, 1, 1, 2, 1, 1, 4, 1]))
    np.testing.assert_array_equal(width.interval_percentiles(tiles, 0.125, percentiles),
                                  _reference_interval_percentiles(tiles, 0.125, percentiles))


@pytest.mark.parametrize("seed", range(4))
def test_width_profile_equals_the_former_per_bin_loop(seed):
    rng = np.random.default_rng(seed)
    size, radius = 3000, 0.005
    s = rng.uniform(-0.1, 1.1, size)  # some beyond the ends of the binned reach
    s[:40] = np.linspace(0.0, 1.0, 11).repeat(4)[:40]  # particles exactly on bin edges
    n, height = _clumpy_centres(rng, size), np.abs(_clumpy_centres(rng, size))
    s[(s > 0.35) & (s < 0.45)] = 0.3  # a dry bin and a crowded one
    edges = np.linspace(0.0, 1.0, 11)
    for min_particles in (0, 1, 20, 400):
        profile = width.width_profile(s, n, height, radius, edges, PERCENTILES, min_particles)
        expected, count = _reference_width_profile(s, n, height, radius, edges, PERCENTILES, min_particles)
        np.testing.assert_array_equal(profile.count, count)
        np.testing.assert_array_equal(profile.width, expected[0])
        np.testing.assert_array_equal(profile.depth, expected[1])
        assert np.isnan(profile.width[count < max(min_particles, 1)]).all()
