"""River terrain generator and the exact correspondence map of its deformations."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from riverstudy.terrain.deform import correspondence_map, deformed_params, sample_correspondences
from riverstudy.terrain.generate import RiverTerrain, load_terrain, save_terrain


def test_bed_below_banks_along_whole_centerline(base_terrain):
    s = np.linspace(0.0, base_terrain.length, 400)
    bed = base_terrain.bed_height(s)
    halfwidth = base_terrain.halfwidth(s)
    for side in (-1.0, 1.0):
        bank = base_terrain.surface_point(s, side * halfwidth)[:, 2]
        depth = bank - bed
        assert np.all(depth > 0.9 * base_terrain.params["channel_depth"])


def test_bed_runs_downhill(base_terrain):
    s = np.linspace(0.0, base_terrain.length, 400)
    assert np.all(np.diff(base_terrain.bed_height(s)) < 0)


def test_round_trip_point_to_channel_coordinates(base_terrain):
    rng = np.random.default_rng(3)
    s = rng.uniform(0.0, base_terrain.length, 2000)
    n = rng.uniform(-1.0, 1.0, 2000) * (base_terrain.halfwidth(s) + 0.1)
    x, y = base_terrain.from_channel(s, n)
    s_back, n_back = base_terrain.to_channel(x, y)
    np.testing.assert_allclose(s_back, s, atol=1e-7)
    np.testing.assert_allclose(n_back, n, atol=1e-7)


def test_channel_coordinates_of_straight_channel_are_cartesian(default_config):
    params = copy.deepcopy(default_config["terrain"])
    params["meander_amplitude"] = 0.0
    terrain = RiverTerrain(params)
    x = np.array([0.3, 1.0, 2.5])
    y = np.array([-0.2, 0.0, 0.15])
    s, n = terrain.to_channel(x, y)
    np.testing.assert_allclose(s, x, atol=1e-9)
    np.testing.assert_allclose(n, y, atol=1e-9)
    assert terrain.length == pytest.approx(params["length"])


def _grid_points(terrain, count=500, seed=0):
    rng = np.random.default_rng(seed)
    x = rng.uniform(terrain.x_range[0] + 0.2, terrain.x_range[1] - 0.2, count)
    s = np.interp(x, terrain.cl_points[:, 0], terrain.cl_s)
    n = rng.uniform(-1.0, 1.0, count) * (terrain.halfwidth(s) + 0.15)
    return terrain.from_channel(s, n)


def test_zero_strength_deformation_is_identity(default_config, base_terrain):
    spec = {"strength": 0.0, "change": {"meander_amplitude": 0.3, "slope": 0.05},
            "add_bends": [{"center": 1.0, "spread": 0.2, "amplitude": 0.4}]}
    deformed = RiverTerrain(deformed_params(default_config["terrain"], spec))
    x, y = _grid_points(base_terrain)
    mapped = correspondence_map(base_terrain, deformed, x, y)
    np.testing.assert_allclose(mapped[:, 0], x, atol=1e-9)
    np.testing.assert_allclose(mapped[:, 1], y, atol=1e-9)
    np.testing.assert_allclose(mapped[:, 2], base_terrain.height(x, y), atol=1e-9)


def test_translation_maps_by_the_offset(default_config, base_terrain):
    offset = [0.3, -0.1, 0.05]
    deformed = RiverTerrain(deformed_params(default_config["terrain"], {"strength": 1.0, "change": {"offset": offset}}))
    x, y = _grid_points(base_terrain)
    mapped = correspondence_map(base_terrain, deformed, x, y)
    expected = np.column_stack([x, y, base_terrain.height(x, y)]) + offset
    np.testing.assert_allclose(mapped, expected, atol=1e-7)


def test_slope_change_maps_vertically_by_the_analytic_drop(default_config, base_terrain):
    delta = 0.02
    deformed = RiverTerrain(deformed_params(default_config["terrain"], {"strength": 1.0, "change": {"slope": delta}}))
    x, y = _grid_points(base_terrain)
    mapped = correspondence_map(base_terrain, deformed, x, y)
    np.testing.assert_allclose(mapped[:, :2], np.column_stack([x, y]), atol=1e-9)
    np.testing.assert_allclose(mapped[:, 2], base_terrain.height(x, y) - delta * (x - base_terrain.x_range[0]), atol=1e-9)


def test_width_change_maps_banks_to_banks(default_config, base_terrain):
    deformed = RiverTerrain(deformed_params(default_config["terrain"], {"change": {"channel_width": 0.1}}))
    s = np.linspace(0.2, base_terrain.length - 0.2, 50)
    for side in (-1.0, 1.0):
        x, y = base_terrain.from_channel(s, side * base_terrain.halfwidth(s))
        mapped = correspondence_map(base_terrain, deformed, x, y)
        s1, n1 = deformed.to_channel(mapped[:, 0], mapped[:, 1])
        np.testing.assert_allclose(n1, side * deformed.halfwidth(s1), atol=1e-7)


def test_strength_interpolates_parameters(default_config):
    spec = {"strength": 0.5, "change": {"meander_amplitude": 0.2}, "add_bends": [{"center": 1, "spread": 0.2, "amplitude": 0.4}]}
    params = deformed_params(default_config["terrain"], spec)
    assert params["meander_amplitude"] == pytest.approx(default_config["terrain"]["meander_amplitude"] + 0.1)
    assert params["bends"][-1]["amplitude"] == pytest.approx(0.2)
    assert default_config["terrain"]["bends"] == []  # the base is not modified


def test_sampler_pairs_lie_on_both_surfaces(default_config, base_terrain):
    deformed = RiverTerrain(deformed_params(default_config["terrain"], default_config["deformations"]["bend"]))
    p0, p1 = sample_correspondences(base_terrain, deformed, 300, 0.2, np.random.default_rng(1))
    assert p0.shape == p1.shape == (300, 3)
    np.testing.assert_allclose(p0[:, 2], base_terrain.height(p0[:, 0], p0[:, 1]), atol=1e-12)
    np.testing.assert_allclose(p1[:, 2], deformed.height(p1[:, 0], p1[:, 1]), atol=1e-12)
    again = sample_correspondences(base_terrain, deformed, 300, 0.2, np.random.default_rng(1))
    np.testing.assert_array_equal(p0, again[0])


def test_roughness_is_seeded_and_follows_the_channel(default_config):
    params = copy.deepcopy(default_config["terrain"])
    params["roughness"] = {"amplitude": 0.01, "wavelength": 0.2, "seed": 4}
    one, two = RiverTerrain(params), RiverTerrain(params)
    x, y = _grid_points(one)
    np.testing.assert_array_equal(one.height(x, y), two.height(x, y))
    params["roughness"]["seed"] = 5
    assert np.abs(RiverTerrain(params).height(x, y) - one.height(x, y)).max() > 1e-4


def test_terrain_file_round_trip(tmp_path, base_terrain):
    path = tmp_path / "t.h5"
    save_terrain(base_terrain, path, config={"a": 1}, seed=3, name="base")
    loaded = load_terrain(path)
    x, y = _grid_points(base_terrain)
    np.testing.assert_array_equal(loaded.height(x, y), base_terrain.height(x, y))
    assert loaded.emitter.s == base_terrain.emitter.s


def test_channel_leaving_the_domain_is_rejected(default_config):
    spec = {"strength": 3.0, "add_bends": [{"center": 1.5, "spread": 0.3, "amplitude": 0.4}]}
    with pytest.raises(ValueError, match=r"channel's banks reach y = .* outside the domain"):
        RiverTerrain(deformed_params(default_config["terrain"], spec))


def test_emitter_outside_the_domain_is_rejected(default_config):
    params = copy.deepcopy(default_config["terrain"])
    params.update(meander_amplitude=0.9, width=3.0)  # the channel leaves the inlet wall steeply
    params["emitter"] = dict(params["emitter"], s=0.1, width_fraction=1.0)
    with pytest.raises(ValueError, match="emitter cross-section .* outside the domain"):
        RiverTerrain(params)


@pytest.mark.parametrize("deformation", ["base", "bend", "bendback"])
def test_band_mask_search_bound_keeps_every_band_point(deformation):
    """The bounded tree search in band_mask only skips work: the band is the |n| criterion itself,
    also on the quick study's terrain that bends back toward its emitter."""
    from riverstudy.config import load_config
    from riverstudy.terrain.from_config import terrain_from_config

    from tests.conftest import CONFIG_DIR

    terrain = terrain_from_config(load_config(CONFIG_DIR / "quick.yaml"), deformation)
    rng = np.random.default_rng(5)
    x = rng.uniform(*terrain.x_range, 60000)
    y = rng.uniform(*terrain.y_range, 60000)
    # and points up to 2 m before the start and beyond the end of the centerline (outside the
    # search's reach: the band there comes from the end tangents)
    start, end = terrain.cl_points[0], terrain.cl_points[-1]
    along = rng.uniform(0.0, 2.0, (2, 2000))
    across = rng.uniform(-0.5, 0.5, (2, 2000))
    ends = [point[:, None] + sign * t * tangent[:, None] + a * np.array([-tangent[1], tangent[0]])[:, None]
            for point, tangent, sign, t, a in ((start, terrain.cl_tangent[0], -1.0, along[0], across[0]),
                                               (end, terrain.cl_tangent[-1], 1.0, along[1], across[1]))]
    x = np.concatenate([x, ends[0][0], ends[1][0]])
    y = np.concatenate([y, ends[0][1], ends[1][1]])
    for margin in (0.0, 0.1, 0.3):
        s, n = terrain.to_channel(x, y)
        expected = np.abs(n) <= terrain.halfwidth(s) + margin
        assert expected[-4000:].any()
        np.testing.assert_array_equal(terrain.band_mask(x, y, margin), expected)
        # the nearest samples it hands on are those a search of their own finds
        inside, nearest = terrain.band(x, y, margin)
        np.testing.assert_array_equal(nearest[inside], terrain.nearest_sample(x[inside], y[inside]))
        assert (nearest[~inside] == -1).all()


def test_emitter_is_computed_once(base_terrain):
    assert base_terrain.emitter is base_terrain.emitter


def test_terrain_from_config_builds_the_named_terrain(default_config):
    from riverstudy.config import ConfigError
    from riverstudy.terrain.from_config import terrain_from_config, terrain_params

    base = terrain_from_config(default_config, "base")
    assert base.params == RiverTerrain(default_config["terrain"]).params
    bend = terrain_from_config(default_config, "bend")
    expected = RiverTerrain(deformed_params(default_config["terrain"], default_config["deformations"]["bend"]))
    assert bend.params == expected.params == terrain_params(default_config, "bend")
    x, y = np.meshgrid(np.linspace(*bend.x_range, 40), np.linspace(*bend.y_range, 30))
    np.testing.assert_array_equal(bend.height(x, y), expected.height(x, y))
    with pytest.raises(ConfigError, match="neither 'base' nor a key of 'deformations'"):
        terrain_from_config(default_config, "nosuch")


def test_nearest_centerline_sample_matches_a_kd_tree():
    """The sorted-x scan finds what scipy's k-d tree finds, with and without a distance bound."""
    from scipy.spatial import cKDTree

    from riverstudy.terrain.projection import nearest_sorted_sample

    rng = np.random.default_rng(4)
    x = np.linspace(-1.0, 2.0, 3001)
    points = np.column_stack([x, 0.4 * np.sin(3 * x) + 0.1 * np.sin(11 * x)])
    queries = np.column_stack([rng.uniform(-1.5, 2.5, 30000), rng.uniform(-1.5, 1.5, 30000)])  # parallel path too
    tree = cKDTree(points)
    for bound in (np.inf, 0.05):
        for xy in (queries, queries[:500]):  # the serial and the parallel kernel
            want_distance, want_index = tree.query(xy, distance_upper_bound=bound)
            distance, index = nearest_sorted_sample(xy, points, bound)
            assert np.array_equal(index, want_index)
            np.testing.assert_allclose(distance, want_distance, rtol=1e-12)
    assert np.isinf(nearest_sorted_sample(queries[:3], points, 0.0)[0]).all()
