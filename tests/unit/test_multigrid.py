"""Multigrid-preconditioned block CG against direct solves and its own invariants."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse.linalg as sparse_linalg

from riverstudy.deform.field.multigrid import (
    MultigridPreconditioner,
    block_pcg,
    coarse_positions_1d,
    injection_nodes,
    interpolation_1d,
    jacobi_preconditioner,
    lattice_interpolation,
)
from riverstudy.deform.field.laplace import laplace_system
from riverstudy.deform.field.lattice import Lattice


def random_problem(shape, fraction, seed):
    rng = np.random.default_rng(seed)
    lattice = Lattice(np.zeros(3), 0.1, shape)
    mask = rng.uniform(size=shape) < fraction
    mask.flat[0] = True
    values = np.where(mask[..., None], rng.normal(size=shape + (3,)), 0.0)
    return lattice, *laplace_system(lattice, mask, values)


@pytest.mark.parametrize("n_fine", [2, 3, 8, 9])
def test_interpolation_reproduces_linear_functions(n_fine):
    interpolation = interpolation_1d(n_fine)
    coarse = coarse_positions_1d(n_fine).astype(float)  # fine index of each coarse node
    assert coarse[0] == 0 and coarse[-1] == n_fine - 1 and len(coarse) == n_fine // 2 + 1
    np.testing.assert_allclose(interpolation @ (3.0 * coarse - 1.0), 3.0 * np.arange(n_fine) - 1.0)
    # every coarse node sits on a fine node: its row of the interpolation is a unit row
    np.testing.assert_array_equal(interpolation.toarray()[coarse.astype(int)], np.eye(len(coarse)))
    prolongation, coarse_shape = lattice_interpolation((n_fine, 5, 4))
    assert prolongation.shape == (n_fine * 5 * 4, int(np.prod(coarse_shape)))
    np.testing.assert_allclose(prolongation @ np.ones(prolongation.shape[1]), 1.0)


def test_injection_nodes_are_unit_rows_of_the_prolongation():
    shape = (6, 5, 4)
    prolongation, coarse_shape = lattice_interpolation(shape)
    rows = prolongation.toarray()[injection_nodes(shape)]
    np.testing.assert_array_equal(rows, np.eye(int(np.prod(coarse_shape))))


def test_coarse_space_of_a_lone_free_node_between_fixed_ones_is_not_singular():
    """Two coarse nodes whose only free fine node is the same one: the old rule kept both
    parallel columns and the coarsest LU failed with 'Factor is exactly singular'."""
    lattice = Lattice(np.zeros(3), 1.0, (5, 5, 5))
    fixed = np.ones(lattice.shape, dtype=bool)
    fixed[1, 0, 0] = fixed[3, 3, 3] = False  # odd nodes: each between two coarse nodes on fixed nodes
    values = np.where(fixed[..., None], 1.0, 0.0) * np.ones(3)
    matrix, rhs, free = laplace_system(lattice, fixed, values)
    preconditioner = MultigridPreconditioner(matrix, lattice.shape, free, coarsest_unknowns=0)
    solution, _, converged = block_pcg(matrix, rhs, preconditioner, 1e-12, 20)
    assert converged
    np.testing.assert_allclose(solution, 1.0)


def trilinear_problem(shape, pairs, seed):
    """Fixed nodes as a trilinear splat leaves them: the 8 corners of random cells."""
    rng = np.random.default_rng(seed)
    lattice = Lattice(np.zeros(3), 1.0, shape)
    corners = rng.integers(0, np.asarray(shape) - 1, size=(pairs, 3))
    mask = np.zeros(shape, dtype=bool)
    for offset in np.ndindex(2, 2, 2):
        index = corners + offset
        mask[tuple(index.T)] = True
    values = np.where(mask[..., None], rng.normal(size=shape + (3,)), 0.0)
    return lattice, *laplace_system(lattice, mask, values)


@pytest.mark.parametrize("seed", range(6))
def test_every_coarse_operator_is_positive_definite_on_trilinear_splats(seed):
    lattice, matrix, rhs, free = trilinear_problem((17, 13, 11), 120, seed)
    preconditioner = MultigridPreconditioner(matrix, lattice.shape, free, coarsest_unknowns=50)
    assert preconditioner.n_levels >= 3
    for level in preconditioner.levels[1:]:
        coarse = level.matrix
        dense = np.zeros(coarse.shape)
        for row in range(coarse.shape[0]):
            span = slice(coarse.indptr[row], coarse.indptr[row + 1])
            dense[row, coarse.indices[span]] = coarse.data[span]
        assert np.linalg.eigvalsh(dense).min() > 1e-10 * np.abs(dense).max()
    exact = sparse_linalg.splu(matrix.tocsc()).solve(rhs)
    solution, _, converged = block_pcg(matrix, rhs, preconditioner, 1e-12, 200)
    assert converged
    np.testing.assert_allclose(solution, exact, atol=1e-9 * np.abs(exact).max())


def test_v_cycle_is_symmetric_positive_definite():
    lattice, matrix, _, free = random_problem((17, 13, 9), 0.01, seed=1)
    preconditioner = MultigridPreconditioner(matrix, lattice.shape, free, coarsest_unknowns=100)
    assert preconditioner.n_levels >= 3
    rng = np.random.default_rng(2)
    a, b = rng.normal(size=(2, matrix.shape[0], 1))
    assert a[:, 0] @ preconditioner(b)[:, 0] == pytest.approx(b[:, 0] @ preconditioner(a)[:, 0], rel=1e-10)
    assert a[:, 0] @ preconditioner(a)[:, 0] > 0


@pytest.mark.parametrize("shape", [(17, 13, 9), (33, 25, 17)])
def test_multigrid_cg_matches_direct_in_few_iterations(shape):
    lattice, matrix, rhs, free = random_problem(shape, 0.004, seed=3)
    exact = sparse_linalg.splu(matrix.tocsc()).solve(rhs)
    preconditioner = MultigridPreconditioner(matrix, lattice.shape, free, coarsest_unknowns=150)
    solution, iterations, converged = block_pcg(matrix, rhs, preconditioner, 1e-12, 200)
    assert converged and preconditioner.n_levels >= 3
    assert iterations.max() < 40  # size-independent: Jacobi needs several hundred here
    np.testing.assert_allclose(solution, exact, atol=1e-9 * np.abs(exact).max())


def test_block_pcg_keeps_zero_columns_zero_and_reports_failure():
    lattice, matrix, rhs, free = random_problem((9, 9, 9), 0.02, seed=4)
    rhs[:, 1] = 0.0
    solution, iterations, converged = block_pcg(matrix, rhs, jacobi_preconditioner(matrix), 1e-10, 2000)
    assert converged and iterations[1] == 0
    assert np.all(solution[:, 1] == 0.0)
    _, _, converged = block_pcg(matrix, rhs, jacobi_preconditioner(matrix), 1e-14, 3)
    assert not converged


def test_laplace_system_matches_ghost_node_stencil():
    """Brute force: the mirror (ghost node) 7-point stencil, row by row, scaled by the dual-cell volume."""
    rng = np.random.default_rng(6)
    shape = (4, 5, 3)
    lattice = Lattice(np.zeros(3), 1.0, shape)
    fixed = rng.uniform(size=shape) < 0.3
    values = np.where(fixed[..., None], rng.normal(size=shape + (3,)), 0.0)
    matrix, rhs, free = laplace_system(lattice, fixed, values)
    n = lattice.n_nodes
    stencil = np.zeros((n, n))
    for node, (i, j, k) in enumerate(np.ndindex(shape)):
        coords = np.array([i, j, k])
        volume = np.prod([0.5 if c in (0, size - 1) else 1.0 for c, size in zip(coords, shape)])
        stencil[node, node] = 6.0 * volume
        for axis in range(3):
            for step in (-1, 1):
                neighbour = coords.copy()
                neighbour[axis] += step
                if neighbour[axis] < 0 or neighbour[axis] >= shape[axis]:
                    neighbour[axis] -= 2 * step  # ghost node mirrored onto the interior
                stencil[node, np.ravel_multi_index(tuple(neighbour), shape)] -= volume
    is_free = ~fixed.ravel()
    np.testing.assert_allclose(matrix.toarray(), stencil[np.ix_(is_free, is_free)], atol=1e-15)
    expected_rhs = -stencil[np.ix_(is_free, ~is_free)] @ values.reshape(-1, 3)[~is_free]
    np.testing.assert_allclose(rhs, expected_rhs, atol=1e-14)
    np.testing.assert_array_equal(free, np.flatnonzero(is_free))
    assert matrix.has_sorted_indices


@pytest.mark.parametrize("shape", [(2, 2, 2), (20, 9, 5), (3, 31, 2)])
def test_nested_dissection_order_is_a_permutation(shape):
    from riverstudy.deform.field.laplace import nested_dissection_order

    order = nested_dissection_order(shape, leaf=3)
    np.testing.assert_array_equal(np.sort(order), np.arange(np.prod(shape)))
