"""The fused density / DFSPH factor kernel against brute force and against the density every stage uses."""

import numpy as np

from riverstudy.sph.density import relative_density
from riverstudy.sph.dfsph import FACTOR_EPSILON, density_factor_and_gradients
from riverstudy.sph.kernels import cubic_kernel, cubic_kernel_derivative, fluid_volume_of, support_radius_of
from riverstudy.sph.neighbors import find_neighbours, grid_for_points

RADIUS = 0.01


def _brute_gradient(r, h):
    d = np.linalg.norm(r, axis=-1)
    slope = np.vectorize(lambda x: cubic_kernel_derivative(x, h))(d)
    inside = (d > 1e-12 * h) & (d < h)
    scale = np.where(inside, slope / np.where(inside, d, 1.0), 0.0)
    return scale[..., None] * r


def test_fused_density_factor_equals_brute_force_and_the_shared_density():
    rng = np.random.default_rng(11)
    fluid = rng.uniform(0, 0.1, (300, 3))
    fluid[1] = fluid[0]  # a coincident pair: W(0) counts, its gradient is zero
    boundary = rng.uniform(-0.02, 0.12, (200, 3))
    volumes = rng.uniform(1e-6, 3e-6, 200)
    h = support_radius_of(RADIUS)
    volume = fluid_volume_of(RADIUS)
    grid = grid_for_points(fluid, boundary, cell_size=h)
    fo, fi = find_neighbours(fluid, fluid, h, same_set=True, grid=grid)
    bo, bi = find_neighbours(fluid, boundary, h, grid=grid)
    n = len(fluid)
    density, pairs, boundary_gradient, alpha = np.empty(n), np.empty((len(fi), 3)), np.empty((n, 3)), np.empty(n)
    density_factor_and_gradients(fluid, fo, fi, boundary, bo, bi, volumes, volume, h, density, pairs,
                                 boundary_gradient, alpha)
    # The solver's density is the metrics' density (sph_density uses relative_density).
    np.testing.assert_allclose(density, relative_density(fluid, fo, fi, boundary, bo, bi, volumes, volume, h),
                               rtol=1e-12)
    kernel = np.vectorize(lambda d: cubic_kernel(d, h))
    rff = fluid[:, None] - fluid[None]
    rfb = fluid[:, None] - boundary[None]
    dff = np.linalg.norm(rff, axis=-1)
    dfb = np.linalg.norm(rfb, axis=-1)
    near_f = (dff < h) & ~np.eye(n, dtype=bool)
    near_b = dfb < h
    expected_density = volume * (kernel(0.0) + np.where(near_f, kernel(dff), 0).sum(1)) + \
        (np.where(near_b, kernel(dfb), 0) * volumes).sum(1)
    np.testing.assert_allclose(density, expected_density, rtol=1e-10)
    gff = volume * np.where(near_f[..., None], _brute_gradient(rff, h), 0.0)
    gfb = (volumes[None, :, None] * np.where(near_b[..., None], _brute_gradient(rfb, h), 0.0)).sum(1)
    for i in range(n):
        np.testing.assert_allclose(pairs[fo[i]:fo[i + 1]], gff[i, fi[fo[i]:fo[i + 1]]], rtol=1e-10, atol=1e-9)
    np.testing.assert_allclose(boundary_gradient, gfb, rtol=1e-10, atol=1e-9)
    total = gff.sum(1) + gfb
    denominator = (total**2).sum(1) + (gff**2).sum((1, 2))
    expected_alpha = np.where(denominator > FACTOR_EPSILON, 1.0 / denominator, 0.0)
    np.testing.assert_allclose(alpha, expected_alpha, rtol=1e-9)
    assert np.all(pairs[fo[0]:fo[1]][fi[fo[0]:fo[1]] == 1] == 0.0)  # the coincident pair
    assert (alpha > 0).mean() > 0.5


def test_the_warm_start_goes_to_compressed_particles_only_unless_asked_for_everywhere():
    """Two lone particles (no neighbours) with a stored stiffness: one compressed (density 1.01), one
    at rest density. One Jacobi iteration applies the first iterate, so what the solve returns as
    this step's stiffness is that iterate: the stored one times ``warm_start`` where the particle is
    compressed, and, without ``warm_start_compressed_only``, also where it is not."""
    from riverstudy.sph.dfsph import DENSITY, jacobi_solve

    dt, warm_start = 0.004, 0.5
    stored = np.array([2e-6, 3e-6])  # kappa dt^2, below SPlisHSPlasH's cap
    returned = {}
    for compressed_only in (True, False):
        kappa_total = stored.copy()
        jacobi_solve(DENSITY, np.zeros((2, 3)), np.array([1.01, 1.0]), np.ones(2), np.empty((0, 3)),
                     np.zeros((2, 3)), np.zeros(3, dtype=np.int64), np.empty(0, dtype=np.int32),
                     np.zeros(2, dtype=np.int64), 0, dt, 1.0, 1, 1, kappa_total, warm_start, compressed_only)
        returned[compressed_only] = kappa_total
    np.testing.assert_allclose(returned[True], [warm_start * stored[0], 0.0], rtol=1e-12)
    np.testing.assert_allclose(returned[False], warm_start * stored, rtol=1e-12)
