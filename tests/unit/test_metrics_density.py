"""Compressibility statistics: rest lattice, known compression, terrain boundary contribution."""

import numpy as np
import pytest

from riverstudy.config import load_config
from riverstudy.metrics.density import CandidateDensity
from riverstudy.metrics.shape import rest_spacing
from riverstudy.metrics.synthetic import box_lattice, channel_slab
from riverstudy.sph.density import DENSITY_METRICS, density_statistics
from riverstudy.terrain.from_config import terrain_from_config

RADIUS = 0.01
REST = 1000.0


def _lattice(cells=16):
    a = rest_spacing(RADIUS)
    return box_lattice([0.0, 0.0, 0.0], [cells * a] * 3, RADIUS)


def test_statistics_of_known_densities():
    density = np.array([1000.0, 1020.0, 1005.0, 950.0, 700.0])
    interior = np.array([True, True, True, True, False])
    stats = density_statistics(density, REST, interior, 0.01)
    assert stats["compression_mean"] == pytest.approx((0.02 + 0.005) / 4)
    assert stats["compression_max"] == pytest.approx(0.02)
    assert stats["compression_fraction"] == pytest.approx(0.25)
    assert stats["expansion_mean"] == pytest.approx(0.05 / 4)
    assert stats["expansion_max"] == pytest.approx(0.05)  # the free-surface particle is excluded
    assert stats["expansion_fraction"] == pytest.approx(0.25)
    assert stats["interior_fraction"] == pytest.approx(0.8)
    assert all(np.isnan(v) for k, v in density_statistics(density, REST, np.zeros(5, dtype=bool), 0.01).items()
               if k != "interior_fraction")


def test_rest_lattice_interior_is_at_rest_density():
    points = _lattice()
    evaluate = CandidateDensity.free(RADIUS, REST, 25, 0.01)
    density, neighbours = evaluate.density(points)
    interior = neighbours >= 25
    assert 0.5 < interior.mean() < 1.0  # the surface layers are excluded
    np.testing.assert_allclose(density[interior], REST, rtol=0.01)
    stats = evaluate(points)
    assert stats["compression_max"] < 0.01 and stats["expansion_max"] < 0.01
    assert stats["compression_fraction"] == 0.0 and stats["expansion_fraction"] == 0.0


@pytest.mark.parametrize("factor", [0.99, 0.98])
def test_compressed_lattice_gives_the_expected_compression(factor):
    points = _lattice()
    centre = points.mean(axis=0)
    evaluate = CandidateDensity.free(RADIUS, REST, 25, 0.01)
    stats = evaluate(centre + factor * (points - centre))
    expected = factor**-3 - 1.0  # same particles in a volume smaller by factor^3
    assert stats["compression_mean"] == pytest.approx(expected, abs=0.006)
    assert stats["compression_fraction"] == 1.0
    assert stats["expansion_max"] == 0.0


def test_terrain_boundary_contributes_near_the_bed_only():
    config = load_config("workflows/config/tiny.yaml")
    terrain = terrain_from_config(config, "bend")
    radius = config["simulation"]["resolutions"]["high"]
    a = rest_spacing(radius)
    on_bed = channel_slab(terrain, radius, 6 * a, 4 * a, (0.3, 0.7), lattice="channel")
    lifted = on_bed + [0.0, 0.0, 0.2]  # far above the terrain (more than a support radius)
    with_terrain = CandidateDensity.from_config(terrain, radius, config)
    free = CandidateDensity.free(radius, config["simulation"]["rest_density"],
                                 config["metrics"]["interior_min_neighbours"], config["metrics"]["density_excess"])
    assert len(with_terrain.boundary_positions) > 0
    np.testing.assert_allclose(with_terrain.density(lifted)[0], free.density(lifted)[0], rtol=1e-12)
    bed_density, bed_neighbours = with_terrain.density(on_bed)
    free_density, free_neighbours = free.density(on_bed)
    bottom = on_bed[:, 2] - terrain.height(on_bed[:, 0], on_bed[:, 1]) < a
    assert (bed_density[bottom] > free_density[bottom]).all()
    assert (bed_neighbours[bottom] > free_neighbours[bottom]).all()
    assert set(with_terrain(on_bed)) == set(DENSITY_METRICS)
