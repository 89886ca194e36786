"""Water surfaces from particles: closed, the right volume, independent of the particle radius."""

from __future__ import annotations

import numpy as np
import pytest

from riverstudy.metrics.shape import particle_volume, rest_spacing
from riverstudy.metrics.synthetic import box_lattice
from riverstudy.viz.surface import particle_surface

# whole cells at both radii used (r = 0.02 m cells are two r = 0.01 m cells): the same water
BOX = (np.zeros(3), rest_spacing(0.02) * np.array([10, 8, 5]))


def _distance(points_of, surface) -> np.ndarray:
    """Unsigned distance of the vertices of ``points_of`` to the surface ``surface``."""
    return np.abs(points_of.compute_implicit_distance(surface)["implicit_distance"])


@pytest.mark.parametrize("smoothing", [0, 20])
def test_box_surface_is_closed_and_holds_the_water_volume(smoothing):
    radius = 0.01
    particles = box_lattice(*BOX, radius)
    surface = particle_surface(particles, radius, 0.5 * radius, smoothing_iterations=smoothing)
    assert surface.n_open_edges == 0 and surface.is_manifold
    water = len(particles) * particle_volume(radius)
    # edges and corners are rounded by the 4r kernel: a little volume is lost there
    assert surface.volume == pytest.approx(water, rel=0.03)
    # the faces sit on the box: the particle cells tile it exactly
    lower, upper = np.asarray(surface.bounds).reshape(3, 2).T
    extent = particles.max(axis=0) - particles.min(axis=0) + (particle_volume(radius) ** (1 / 3))
    np.testing.assert_allclose(upper - lower, extent, atol=0.3 * radius)


def test_ball_surface_volume_and_roundness():
    radius = 0.01
    lattice = box_lattice(-0.2 * np.ones(3), 0.2 * np.ones(3), radius)
    ball = lattice[np.linalg.norm(lattice, axis=1) <= 0.15]
    surface = particle_surface(ball, radius, 0.5 * radius, smoothing_iterations=20)
    assert surface.n_open_edges == 0
    assert surface.volume == pytest.approx(len(ball) * particle_volume(radius), rel=0.03)
    distance_from_centre = np.linalg.norm(surface.points - ball.mean(axis=0), axis=1)
    equivalent_radius = (3.0 * surface.volume / (4.0 * np.pi)) ** (1 / 3)
    # the lattice ball's boundary is a staircase of up to half a cell, which the kernel smooths
    assert np.abs(distance_from_centre - equivalent_radius).max() < 0.5 * rest_spacing(radius)


def test_low_and_high_resolution_samplings_give_the_same_surface():
    high, low = 0.01, 0.02
    cell = 0.5 * high
    support = 4.0 * low  # the comparison of shapes: one kernel for both (as the metrics do)
    fine = particle_surface(box_lattice(*BOX, high), high, cell, support_radius=support, smoothing_iterations=20)
    coarse = particle_surface(box_lattice(*BOX, low), low, cell, support_radius=support, smoothing_iterations=20)
    assert _distance(fine, coarse).max() < 0.3 * high
    assert _distance(coarse, fine).max() < 0.3 * high
    # each with its own kernel (as the figures draw them) the faces still coincide; only
    # edges and corners are rounded more by the coarse kernel
    fine_own = particle_surface(box_lattice(*BOX, high), high, cell, smoothing_iterations=20)
    coarse_own = particle_surface(box_lattice(*BOX, low), low, cell, smoothing_iterations=20)
    distances = _distance(fine_own, coarse_own)
    assert np.median(distances) < 0.2 * high
    assert distances.max() < 2.5 * high


def test_coarsened_grid_still_gives_a_closed_surface_of_the_volume(caplog):
    radius = 0.01
    particles = box_lattice(*BOX, radius)
    with caplog.at_level("WARNING"):
        surface = particle_surface(particles, radius, 0.5 * radius, max_voxels=20_000)
    assert "coarsened" in caplog.text
    assert surface.n_open_edges == 0
    assert surface.volume == pytest.approx(len(particles) * particle_volume(radius), rel=0.08)


def test_empty_set_and_bad_arguments():
    assert particle_surface(np.zeros((0, 3)), 0.01, 0.005).n_points == 0
    with pytest.raises(ValueError, match="level"):
        particle_surface(np.zeros((4, 3)), 0.01, 0.005, level=1.0)
    with pytest.raises(ValueError, match="cell size"):
        particle_surface(np.zeros((4, 3)), 0.01, 0.0)
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        particle_surface(np.zeros((4, 2)), 0.01, 0.005)
