"""Cubic kernel properties and the cell-grid neighbour search against brute force."""

import math

import numpy as np
import pytest
from scipy import integrate

from riverstudy.sph.kernels import cubic_kernel, cubic_kernel_derivative, cubic_kernel_gradient
from riverstudy.sph.neighbors import NeighbourSearch, SortedPoints, find_neighbours, grid_for_points, make_grid, \
    sort_into_cells

SUPPORT = 0.04


def test_kernel_integrates_to_one():
    value, _ = integrate.quad(lambda r: 4 * math.pi * r * r * cubic_kernel(r, SUPPORT), 0, SUPPORT, points=[SUPPORT / 2])
    assert value == pytest.approx(1.0, rel=1e-9)


def test_kernel_equals_the_textbook_two_piece_spline():
    # The kernel is evaluated branch-free (kernels.py); it must be the cubic spline of
    # SPlisHSPlasH's CubicKernel, piece by piece, and so must its derivative.
    k = 8.0 / (math.pi * SUPPORT**3)
    l = 48.0 / (math.pi * SUPPORT**4)
    for q in np.concatenate([np.linspace(0.0, 1.2, 121), [0.5 - 1e-12, 0.5 + 1e-12, 1.0]]):
        if q <= 0.5:
            value, slope = k * (6 * q * q * (q - 1) + 1), l * q * (3 * q - 2)
        elif q <= 1.0:
            value, slope = 2 * k * (1 - q) ** 3, -l * (1 - q) ** 2
        else:
            value, slope = 0.0, 0.0
        assert cubic_kernel(q * SUPPORT, SUPPORT) == pytest.approx(value, rel=1e-12, abs=1e-9 * k)
        assert cubic_kernel_derivative(q * SUPPORT, SUPPORT) == pytest.approx(slope, rel=1e-12, abs=1e-9 * l)


def test_kernel_is_compact_and_continuous():
    assert cubic_kernel(SUPPORT, SUPPORT) == pytest.approx(0.0, abs=1e-12)
    assert cubic_kernel(1.01 * SUPPORT, SUPPORT) == 0.0
    below = cubic_kernel(0.5 * SUPPORT * (1 - 1e-9), SUPPORT)
    above = cubic_kernel(0.5 * SUPPORT * (1 + 1e-9), SUPPORT)
    assert below == pytest.approx(above, rel=1e-6)


def test_derivative_matches_finite_difference():
    for r in np.linspace(0.01, 0.99, 23) * SUPPORT:
        step = 1e-7 * SUPPORT
        numeric = (cubic_kernel(r + step, SUPPORT) - cubic_kernel(r - step, SUPPORT)) / (2 * step)
        assert cubic_kernel_derivative(r, SUPPORT) == pytest.approx(numeric, rel=1e-5, abs=1e-3)


def test_gradient_is_odd_and_points_towards_the_neighbour():
    rng = np.random.default_rng(3)
    for r in rng.uniform(-0.6, 0.6, (50, 3)) * SUPPORT:
        g = np.array(cubic_kernel_gradient(*r, SUPPORT))
        g_back = np.array(cubic_kernel_gradient(*(-r), SUPPORT))
        np.testing.assert_allclose(g, -g_back, rtol=0, atol=1e-12 * np.abs(g).max())
        if np.linalg.norm(r) < SUPPORT:
            assert np.dot(g, r) < 0  # W decreases away from the neighbour
    assert cubic_kernel_gradient(0.0, 0.0, 0.0, SUPPORT) == (0.0, 0.0, 0.0)


def test_gradient_sums_to_zero_on_a_lattice():
    # Symmetric neighbourhoods: the SPH gradient of a constant vanishes.
    spacing = SUPPORT / 2
    offsets = np.arange(-3, 4) * spacing
    total = np.zeros(3)
    for x in offsets:
        for y in offsets:
            for z in offsets:
                total += cubic_kernel_gradient(x, y, z, SUPPORT)
    assert np.abs(total).max() < 1e-9


def _brute(query, source, radius, same_set):
    d2 = ((query[:, None, :] - source[None, :, :]) ** 2).sum(-1)
    hits = d2 < radius * radius
    if same_set:
        np.fill_diagonal(hits, False)
    return [set(np.flatnonzero(row)) for row in hits]


def _lists(offsets, indices):
    return [set(indices[offsets[i]:offsets[i + 1]].tolist()) for i in range(len(offsets) - 1)]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_neighbours_equal_brute_force_random(seed):
    rng = np.random.default_rng(seed)
    points = rng.uniform(-0.1, 0.15, (700, 3))
    offsets, indices = find_neighbours(points, points, SUPPORT, same_set=True)
    assert _lists(offsets, indices) == _brute(points, points, SUPPORT, True)
    other = rng.uniform(-0.12, 0.1, (300, 3))
    offsets, indices = find_neighbours(points, other, SUPPORT)
    assert _lists(offsets, indices) == _brute(points, other, SUPPORT, False)


def test_neighbours_on_cell_boundaries_and_outside_the_grid():
    # Points exactly on cell faces, at exactly the search radius, and outside the grid box.
    spacing = SUPPORT / 2
    lattice = np.stack(np.meshgrid(*[np.arange(-4, 5) * spacing] * 3), -1).reshape(-1, 3)
    outside = np.array([[1.0, 0.0, 0.0], [1.0 + 0.5 * SUPPORT, 0.0, 0.0], [-0.5, -0.5, 0.3], [-0.5, -0.5, 0.31]])
    points = np.concatenate([lattice, outside])
    grid = make_grid(lattice.min(0), lattice.max(0), SUPPORT)  # excludes the `outside` points
    offsets, indices = find_neighbours(points, points, SUPPORT, same_set=True, grid=grid)
    assert _lists(offsets, indices) == _brute(points, points, SUPPORT, True)


def test_quantile_grid_ignores_stray_points_and_stays_exact():
    # A block of points and two strays a metre off: the quantile box keeps the grid the
    # block's size, the strays are clamped into its border cells, and the search stays exact.
    rng = np.random.default_rng(6)
    block = rng.uniform(0.0, 0.2, (2000, 3))
    strays = np.array([[1.2, 0.1, 0.1], [1.2 + 0.5 * SUPPORT, 0.1, 0.1], [0.1, -0.9, 0.8]])
    points = np.concatenate([block, strays])
    full = grid_for_points(points, cell_size=SUPPORT)
    bulk = grid_for_points(points, cell_size=SUPPORT, outside_fraction=1e-3)
    assert bulk.n_cells * 20 < full.n_cells
    assert np.all(bulk.origin < block.min(0) + SUPPORT)
    assert np.all(bulk.origin + bulk.dims * SUPPORT > block.max(0) - SUPPORT)
    offsets, indices = find_neighbours(points, points, SUPPORT, same_set=True, grid=bulk)
    assert _lists(offsets, indices) == _brute(points, points, SUPPORT, True)


def test_counting_sort_groups_points_by_cell():
    rng = np.random.default_rng(5)
    points = rng.uniform(0, 0.2, (500, 3))
    grid = make_grid(np.zeros(3), np.full(3, 0.2), SUPPORT)
    cell_start, order = sort_into_cells(points, grid)
    assert sorted(order.tolist()) == list(range(500))
    cells = np.floor((points - grid.origin) / grid.cell_size).astype(int)
    flat = (cells[:, 2] * grid.dims[1] + cells[:, 1]) * grid.dims[0] + cells[:, 0]
    for c in np.unique(flat):
        members = order[cell_start[c]:cell_start[c + 1]]
        assert set(members.tolist()) == set(np.flatnonzero(flat == c).tolist())
        assert np.all(np.diff(members) > 0)  # stable


@pytest.mark.parametrize("cells_per_radius", [1.0, 2.0, 0.7])
def test_cell_ordered_search_equals_brute_force_with_points_outside_the_grid(cells_per_radius):
    # The solver's path: particles permuted into cell order and searched without ``order``,
    # boundary samples stored in cell order (SortedPoints cell_ordered); cells of the radius,
    # of half of it and larger than it; a grid that leaves points outside on every side.
    rng = np.random.default_rng(8)
    points = rng.uniform(-0.1, 0.1, (900, 3))
    points[:40] *= 2.5  # outside the grid below
    grid = make_grid(np.full(3, -0.08), np.full(3, 0.08), SUPPORT / cells_per_radius)
    cell_start, order = sort_into_cells(points, grid)
    ordered = np.ascontiguousarray(points[order])
    search = NeighbourSearch(capacity=4)  # too small: the overflow slot and the rescan are exercised
    offsets, indices = search(ordered, ordered, grid, cell_start, None, SUPPORT, True)
    assert _lists(offsets, indices) == _brute(ordered, ordered, SUPPORT, True)
    # Lists of cell-ordered particles come out in increasing index order.
    assert all(np.all(np.diff(indices[offsets[i]:offsets[i + 1]]) > 0) for i in range(len(ordered)))
    # Searched against itself (the same array) the scan finds each pair once and mirrors it:
    # exactly the lists of the full scan (a copy of the points as the source).
    full_offsets, full_indices = search(ordered, ordered.copy(), grid, cell_start, None, SUPPORT, True)
    np.testing.assert_array_equal(full_offsets, offsets)
    np.testing.assert_array_equal(full_indices, indices)
    # The same search through ``order`` on the unpermuted points gives the same lists, renamed.
    offsets_o, indices_o = search(points, points, grid, cell_start, order, SUPPORT, True)
    assert [set(order[sorted(lst)].tolist()) for lst in _lists(offsets, indices)] == \
        [_lists(offsets_o, indices_o)[j] for j in order]
    samples = rng.uniform(-0.2, 0.2, (500, 3))
    stored = SortedPoints.sort(samples, grid, cell_ordered=True)
    np.testing.assert_array_equal(stored.positions, samples[stored.order])
    offsets, indices = stored.neighbours(ordered, SUPPORT, search)
    assert [set(stored.order[sorted(lst)].tolist()) for lst in _lists(offsets, indices)] == \
        _brute(ordered, samples, SUPPORT, False)


def test_the_mirror_builds_the_same_full_lists_on_one_thread_and_on_several():
    """``_mirror`` splits the rows into one block per thread; every list must still be each point's
    lower neighbours, then its upper ones, each part in increasing order, whatever the thread count
    (the serial mirror's lists, built here in Python)."""
    import numba

    from riverstudy.sph.neighbors import _mirror

    rng = np.random.default_rng(12)
    n = 1501  # not a multiple of the thread count
    counts = rng.integers(0, 6, n)
    counts[-1] = 0  # the last point has no neighbour of higher index
    table = np.zeros((n, 7), dtype=np.int32)
    upper = []
    for i in range(n):
        choice = np.sort(rng.choice(np.arange(i + 1, n), size=min(counts[i], n - i - 1), replace=False)) if i < n - 1 else []
        counts[i] = len(choice)
        table[i, :len(choice)] = choice
        upper.append(list(choice))
    lower = [[] for _ in range(n)]
    for i in range(n):
        for j in upper[i]:
            lower[j].append(i)
    expected = [lower[i] + upper[i] for i in range(n)]
    previous = numba.get_num_threads()
    try:
        for threads in sorted({1, min(2, numba.config.NUMBA_NUM_THREADS), numba.config.NUMBA_NUM_THREADS}):
            numba.set_num_threads(threads)
            offsets, indices = _mirror(table, counts.astype(np.int64), numba.get_num_threads())
            assert [indices[offsets[i]:offsets[i + 1]].tolist() for i in range(n)] == expected, threads
    finally:
        numba.set_num_threads(previous)
