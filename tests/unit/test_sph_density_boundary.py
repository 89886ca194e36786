"""SPH density (with Akinci boundaries) and boundary sampling of the river terrain."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from riverstudy.config import validate_config
from riverstudy.sph.boundary import akinci_volumes, box_walls, rectangle_samples, terrain_boundary
from riverstudy.sph.density import sph_density
from riverstudy.sph.kernels import FLUID_VOLUME_FACTOR, cubic_kernel, fluid_volume_of, support_radius_of
from riverstudy.terrain.from_config import terrain_from_config

RADIUS = 0.01


def _lattice(count, spacing, offset=0.0):
    g = np.arange(count) * spacing + offset
    return np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)


def test_interior_density_of_the_sampling_lattice():
    points = _lattice(15, 2 * RADIUS)
    density, counts = sph_density(points, RADIUS, 1000.0)
    centre = np.argmin(np.linalg.norm(points - points.mean(0), axis=1))
    # The kernel sum over a lattice of spacing 2r is 1 / (2r)^3: FLUID_VOLUME_FACTOR rho_0.
    assert density[centre] == pytest.approx(FLUID_VOLUME_FACTOR * 1000.0, rel=2e-3)
    # 26 neighbours lie strictly inside 4r = 2 spacings; the 6 at exactly 2 spacings are
    # (W = 0 there) in or out by rounding.
    assert 26 <= counts[centre] <= 32


def test_density_equals_brute_force_with_boundary():
    rng = np.random.default_rng(7)
    fluid = rng.uniform(0, 0.12, (400, 3))
    boundary = rng.uniform(-0.02, 0.14, (300, 3))
    volumes = rng.uniform(1e-6, 3e-6, 300)
    density, counts = sph_density(fluid, RADIUS, 1000.0, boundary, volumes)
    h = support_radius_of(RADIUS)
    kernel = np.vectorize(lambda d: cubic_kernel(d, h))
    dff = np.linalg.norm(fluid[:, None] - fluid[None], axis=-1)
    dfb = np.linalg.norm(fluid[:, None] - boundary[None], axis=-1)
    expected = 1000.0 * (fluid_volume_of(RADIUS) * kernel(dff).sum(1) + (volumes[None] * kernel(dfb)).sum(1))
    np.testing.assert_allclose(density, expected, rtol=1e-10)
    expected_counts = (dff < h).sum(1) - 1 + (dfb < h).sum(1)
    np.testing.assert_array_equal(counts, expected_counts)


def test_akinci_volumes_equal_brute_force():
    # Psi_b = 1 / sum_k W(x_b - x_k) over all samples, b itself included; samples in arbitrary order.
    rng = np.random.default_rng(8)
    samples = rng.uniform(-0.05, 0.1, (600, 3)) * np.array([1.0, 1.0, 0.3])
    h = support_radius_of(RADIUS)
    kernel = np.vectorize(lambda d: cubic_kernel(d, h))
    expected = 1.0 / kernel(np.linalg.norm(samples[:, None] - samples[None], axis=-1)).sum(1)
    np.testing.assert_allclose(akinci_volumes(samples, RADIUS), expected, rtol=1e-12)


def test_akinci_volumes_make_the_wall_contribution_independent_of_sampling():
    contributions = []
    probe = np.array([[0.0, 0.0, 2 * RADIUS]])
    for spacing in (1.0 * RADIUS, 1.5 * RADIUS, 2.0 * RADIUS):
        plane = rectangle_samples([-0.2, -0.2, 0.0], [0.4, 0, 0], [0, 0.4, 0], spacing)
        volumes = akinci_volumes(plane, RADIUS)
        density, _ = sph_density(probe, RADIUS, 1.0, plane, volumes)
        contributions.append(density[0] - fluid_volume_of(RADIUS) * cubic_kernel(0.0, support_radius_of(RADIUS)))
    assert max(contributions) / min(contributions) < 1.03


def test_box_walls_cover_every_face_once():
    walls = box_walls([0, 0, 0], [0.2, 0.1, 0.1], RADIUS, spacing_factor=2.0)
    assert len(np.unique(walls, axis=0)) == len(walls)
    assert np.isclose(walls[:, 2], 0).any() and not np.isclose(walls[:, 2], 0.1).all()
    for axis, bound in ((0, 0.2), (1, 0.1)):
        assert np.isclose(walls[:, axis], 0).any() and np.isclose(walls[:, axis], bound).any()
    nearest, _ = cKDTree(walls).query(walls, k=2)
    assert nearest[:, 1].max() <= 2 * RADIUS + 1e-12


@pytest.fixture(scope="module")
def terrain():
    config = validate_config({"study": {"name": "t"}, "terrain": {"length": 1.2, "width": 0.8, "channel_width": 0.24,
                                                                     "channel_depth": 0.1, "meander_amplitude": 0.08,
                                                                     "meander_wavelength": 1.2}})
    return terrain_from_config(config, "base")


def test_terrain_boundary_lies_on_the_band_only(terrain):
    margin = 0.05
    positions, volumes = terrain_boundary(terrain, RADIUS, margin)
    assert positions.shape == (len(volumes), 3) and (volumes > 0).all()
    np.testing.assert_allclose(positions[:, 2], terrain.height(positions[:, 0], positions[:, 1]), atol=1e-12)
    s, n = terrain.to_channel(positions[:, 0], positions[:, 1])
    # Cell centres are in the band; sub-samples of a cell can reach half a cell beyond it.
    assert (np.abs(n) <= terrain.halfwidth(s) + margin + 1.5 * RADIUS).all()


def test_terrain_boundary_has_no_holes_on_steep_banks(terrain):
    positions, _ = terrain_boundary(terrain, RADIUS, 0.05)
    # Every point of the surface in the band has a sample within about one spacing.
    rng = np.random.default_rng(1)
    s = rng.uniform(0.05, terrain.length - 0.05, 3000)
    n = rng.uniform(-1, 1, 3000) * terrain.halfwidth(s)
    probes = terrain.surface_point(s, n)
    distance, _ = cKDTree(positions).query(probes)
    assert distance.max() < 1.5 * 1.5 * RADIUS


def test_terrain_boundary_splits_only_steep_cells(terrain):
    # Most of the band is gently sloping plain and bed: one sample per cell there, so samples
    # sit one spacing (1.5 r) from their nearest neighbour; splitting every sloped cell (as
    # once) put most of them half a spacing apart.
    positions, _ = terrain_boundary(terrain, RADIUS, 0.05)
    distance, _ = cKDTree(positions).query(positions, k=2)
    assert np.median(distance[:, 1]) > 0.9 * 1.5 * RADIUS


def test_outlet_removes_only_water_at_the_outlet_not_an_upstream_reach_beyond_its_plane():
    """A channel that bends back puts upstream water beyond the outlet plane, far to its side."""
    from riverstudy.sph.emitter import ESCAPED, KEEP, OUTLET, removal_codes

    lower, upper = np.array([-5.0, -5.0, -1.0]), np.array([5.0, 5.0, 1.0])
    point, normal = np.array([1.0, 0.0, 0.0]), np.array([1.0, 0.0, 0.0])
    positions = np.array([
        [1.1, 0.2, 0.0],   # just past the outlet, within the reach: leaves
        [0.9, 0.2, 0.0],   # before the plane: stays
        [2.0, 3.0, 0.0],   # beyond the plane but 3 m to the side (an upstream reach): stays
        [1.1, 0.0, 3.0],   # beyond the outlet within reach (above the box): counted at the outlet
        [1.1, 0.1, 0.9],   # high above the outlet point, within reach horizontally: leaves
    ])
    codes = removal_codes(positions, lower, upper, point, normal, 0.5)
    assert codes.tolist() == [OUTLET, KEEP, KEEP, OUTLET, OUTLET]
    # an unbounded reach is the plain half-space
    assert removal_codes(positions, lower, upper, point, normal, np.inf).tolist() == [OUTLET, KEEP, OUTLET, OUTLET,
                                                                                       OUTLET]
