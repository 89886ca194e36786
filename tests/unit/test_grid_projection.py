"""Grid pressure-Poisson stage: expands compressed water by its compression, no flux into the terrain."""

from __future__ import annotations

import numpy as np

from riverstudy.deform.correction.grid_projection import grid_displacement
from riverstudy.metrics.synthetic import box_lattice

SPACING = 0.02


def _cube(count=12):
    return box_lattice([0, 0, 0], [count * SPACING] * 3, 0.5 * SPACING)


def test_no_compression_no_displacement():
    points = _cube()
    assert not grid_displacement(points, np.zeros(len(points)), 2 * SPACING, None).any()


def test_uniform_compression_expands_the_volume_by_it():
    points = _cube()
    centre = points.mean(axis=0)
    moved = points + grid_displacement(points, np.full(len(points), 0.1), 2 * SPACING, None)
    ratio = np.ptp(moved, axis=0).prod() / np.ptp(points, axis=0).prod()
    assert 1.05 < ratio < 1.15
    # Symmetric source, symmetric answer: the expansion is about the centre, outward everywhere.
    np.testing.assert_allclose(moved.mean(axis=0), centre, atol=0.05 * SPACING)
    assert (np.einsum("ij,ij->i", moved - points, points - centre) >= -1e-12).all()


def test_terrain_takes_no_flux_so_water_in_a_tank_rises():
    points = _cube() + np.array([0.0, 0.0, 0.001])
    extent = points.max(axis=0) + 0.5 * SPACING

    def tank(xy):
        # A box open at the top: bed z = 0 under the water, walls elsewhere.
        inside = (xy >= 0).all(axis=1) & (xy <= extent[:2]).all(axis=1)
        return np.where(inside, 0.0, 1.0)

    source = np.full(len(points), 0.1)
    displacement = grid_displacement(points, source, 2 * SPACING, tank)
    bottom = points[:, 2] < SPACING
    low_wall, high_wall = points[:, 0] < SPACING, points[:, 0] > extent[0] - 1.5 * SPACING
    top = points[:, 2] > points[:, 2].max() - SPACING
    rise = displacement[top, 2].mean()
    assert np.abs(displacement[bottom, 2]).max() < 0.1 * rise
    # Nothing moves into the walls.
    assert displacement[low_wall, 0].min() > -0.1 * rise and displacement[high_wall, 0].max() < 0.1 * rise
    # All of the 10 % expansion goes up: the top rises by about 10 % of the depth.
    depth = np.ptp(points[:, 2]) + SPACING
    assert 0.6 * 0.1 * depth < rise < 1.2 * 0.1 * depth
