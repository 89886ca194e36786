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
