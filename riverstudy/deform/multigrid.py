"""Multigrid-preconditioned conjugate gradients for Laplace problems on a regular lattice.

Method A's system has a few thousand scattered fixed nodes in a lattice of 10^5-10^6 nodes,
so most of the lattice is far from any Dirichlet value: Jacobi-preconditioned CG needs
hundreds of iterations and a sparse LU fills in to 10^8 entries. A geometric multigrid
V-cycle fixes both: coarse lattices halve every axis, prolongation is trilinear
interpolation (restricted to the unknowns, so fixed nodes need no special coarse treatment),
coarse operators are Galerkin products P^T A P, smoothing is damped Jacobi. With equal pre-
and post-smoothing the V-cycle is a symmetric positive definite preconditioner, so CG
converges in a dozen or two iterations independent of the lattice size.

Everything works on blocks of right-hand sides (n, k) so the x, y and z components share
each pass over the matrices.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sparse
import scipy.sparse.linalg as sparse_linalg

COARSEST_UNKNOWNS = 4000  # solved directly below this size
MIN_REDUCTION = 0.7  # stop coarsening once a level keeps more than this fraction
SMOOTHING_SWEEPS = 2
POWER_ITERATIONS = 20  # spectral radius estimate for the Jacobi weight


def interpolation_1d(n_fine: int) -> sparse.csr_matrix:
    """Linear interpolation from n_fine // 2 + 1 coarse nodes (fine index 2 I) to n_fine nodes."""
    n_coarse = n_fine // 2 + 1
    fine = np.arange(n_fine)
    even = fine % 2 == 0
    rows = np.concatenate([fine[even], fine[~even], fine[~even]])
    cols = np.concatenate([fine[even] // 2, (fine[~even] - 1) // 2, (fine[~even] + 1) // 2])
    vals = np.concatenate([np.ones(even.sum()), np.full(2 * (~even).sum(), 0.5)])
    return sparse.csr_matrix((vals, (rows, cols)), shape=(n_fine, n_coarse))


def lattice_interpolation(shape: tuple[int, int, int]) -> tuple[sparse.csr_matrix, tuple[int, int, int]]:
    """Trilinear prolongation from the half-resolution lattice (C order, like the fine one)."""
    factors = [interpolation_1d(n) for n in shape]
    prolongation = sparse.kron(factors[0], sparse.kron(factors[1], factors[2], format="csr"), format="csr")
    return prolongation, tuple(f.shape[1] for f in factors)


class _Level:
    def __init__(self, matrix: sparse.csr_matrix, rng: np.random.Generator):
        self.matrix = matrix
        diagonal = matrix.diagonal()
        self.inverse_diagonal = (1.0 / diagonal)[:, None]
        self.weight = 4.0 / (3.0 * _jacobi_spectral_radius(matrix, self.inverse_diagonal[:, 0], rng))
        self.prolongation: sparse.csr_matrix | None = None
        self.restriction: sparse.csr_matrix | None = None

    def smooth(self, x: np.ndarray, rhs: np.ndarray) -> np.ndarray:
        return x + self.weight * self.inverse_diagonal * (rhs - self.matrix @ x)


def _jacobi_spectral_radius(matrix, inverse_diagonal, rng) -> float:
    vector = rng.standard_normal(matrix.shape[0])
    estimate = 1.0
    for _ in range(POWER_ITERATIONS):
        vector = inverse_diagonal * (matrix @ vector)
        norm = np.linalg.norm(vector)
        if norm == 0.0:
            return 1.0
        estimate = norm
        vector /= norm
    # Power iteration approaches the radius from below; a small margin keeps the smoother stable.
    return 1.05 * estimate


class MultigridPreconditioner:
    """One symmetric V-cycle for ``matrix``, whose unknowns are the lattice nodes ``nodes``.

    ``nodes`` are the flat (C-order) indices in a lattice of ``shape`` of the matrix's rows.
    """

    def __init__(
        self,
        matrix: sparse.spmatrix,
        shape: tuple[int, int, int],
        nodes: np.ndarray,
        coarsest_unknowns: int = COARSEST_UNKNOWNS,
    ):
        rng = np.random.default_rng(0)  # fixed: the preconditioner, hence the result, is reproducible
        matrix = sparse.csr_matrix(matrix)
        nodes = np.asarray(nodes, dtype=np.int64)
        self.levels = [_Level(matrix, rng)]
        while matrix.shape[0] > coarsest_unknowns:
            full, coarse_shape = lattice_interpolation(shape)
            prolongation = full[nodes]
            reached = np.flatnonzero(prolongation.getnnz(axis=0) > 0)
            if len(reached) > MIN_REDUCTION * len(nodes):
                break
            prolongation = prolongation[:, reached].tocsr()
            restriction = prolongation.T.tocsr()
            matrix = (restriction @ matrix @ prolongation).tocsr()
            level = self.levels[-1]
            level.prolongation, level.restriction = prolongation, restriction
            self.levels.append(_Level(matrix, rng))
            shape, nodes = coarse_shape, reached
        self.coarsest = sparse_linalg.splu(matrix.tocsc(), permc_spec="MMD_AT_PLUS_A")

    @property
    def n_levels(self) -> int:
        return len(self.levels)

    def __call__(self, residual: np.ndarray) -> np.ndarray:
        return self._cycle(0, residual)

    def _cycle(self, index: int, rhs: np.ndarray) -> np.ndarray:
        if index == len(self.levels) - 1:
            return self.coarsest.solve(rhs)
        level = self.levels[index]
        x = level.weight * level.inverse_diagonal * rhs
        for _ in range(SMOOTHING_SWEEPS - 1):
            x = level.smooth(x, rhs)
        coarse_rhs = level.restriction @ (rhs - level.matrix @ x)
        x = x + level.prolongation @ self._cycle(index + 1, coarse_rhs)
        for _ in range(SMOOTHING_SWEEPS):
            x = level.smooth(x, rhs)
        return x


def jacobi_preconditioner(matrix: sparse.spmatrix):
    inverse_diagonal = (1.0 / matrix.diagonal())[:, None]
    return lambda residual: inverse_diagonal * residual


def block_pcg(
    matrix: sparse.spmatrix,
    rhs: np.ndarray,
    preconditioner,
    tol: float,
    max_iterations: int,
) -> tuple[np.ndarray, np.ndarray, bool]:
    """Independent preconditioned CG runs for the columns of ``rhs`` (n, k), in lockstep.

    Each column stops at ||r|| <= tol ||b||; a zero column stays exactly zero. Returns
    (solution, iterations per column, converged).
    """
    matrix = sparse.csr_matrix(matrix)
    rhs = np.asarray(rhs, dtype=np.float64)
    solution = np.zeros_like(rhs)
    target = tol * np.linalg.norm(rhs, axis=0)
    active = np.linalg.norm(rhs, axis=0) > 0.0
    iterations = np.zeros(rhs.shape[1], dtype=np.int64)
    if not active.any():
        return solution, iterations, True
    columns = np.flatnonzero(active)
    residual = rhs[:, columns].copy()
    x = np.zeros_like(residual)
    z = preconditioner(residual)
    direction = z.copy()
    rz = np.einsum("ij,ij->j", residual, z)
    running = np.ones(len(columns), dtype=bool)
    for _ in range(max_iterations):
        product = matrix @ direction
        curvature = np.einsum("ij,ij->j", direction, product)
        step = np.divide(rz, curvature, out=np.zeros_like(rz), where=running & (curvature > 0))
        x += step * direction
        residual -= step * product
        iterations[columns] += running
        running &= np.linalg.norm(residual, axis=0) > target[columns]
        if not running.any():
            break
        z = preconditioner(residual)
        rz_new = np.einsum("ij,ij->j", residual, z)
        beta = np.divide(rz_new, rz, out=np.zeros_like(rz), where=running)
        direction = z + beta * direction
        rz = np.where(running, rz_new, rz)
    solution[:, columns] = x
    return solution, iterations, not running.any()
