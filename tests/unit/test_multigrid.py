"""Multigrid-preconditioned block CG against direct solves and its own invariants."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse.linalg as sparse_linalg

from riverstudy.deform.field.multigrid import (
    MultigridPreconditioner,
    block_pcg,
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
    coarse = 2.0 * np.arange(interpolation.shape[1])  # coarse node I sits at fine index 2 I
    np.testing.assert_allclose(interpolation @ (3.0 * coarse - 1.0), 3.0 * np.arange(n_fine) - 1.0)
    prolongation, coarse_shape = lattice_interpolation((n_fine, 5, 4))
    assert prolongation.shape == (n_fine * 5 * 4, int(np.prod(coarse_shape)))
    np.testing.assert_allclose(prolongation @ np.ones(prolongation.shape[1]), 1.0)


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
