"""Multigrid-preconditioned conjugate gradients for Laplace problems on a regular lattice.

Method A's system has a few thousand scattered fixed nodes in a lattice of 10^5-10^6 nodes,
so most of the lattice is far from any Dirichlet value: Jacobi-preconditioned CG needs
hundreds of iterations and a sparse LU fills in to 10^8 entries. A geometric multigrid
V-cycle fixes both: coarse lattices halve every axis, prolongation is trilinear
interpolation restricted to the unknowns, coarse operators are Galerkin products P^T A P, smoothing is damped Jacobi (parallel Numba
kernels on CSR matrices). With equal pre- and post-smoothing the V-cycle is a symmetric
positive definite preconditioner, so CG converges in a dozen or so iterations whatever the
lattice size.

A coarse node is kept only where the fine node it sits on (its injection node) is free; a
coarse node on a fixed node is a Dirichlet node of the coarse problem, as in any geometric
multigrid. That rule is what keeps P of full column rank: each kept column has a row (its
injection node) where every other column is zero, so P^T A P is positive definite whatever
the pattern of fixed nodes. Keeping every coarse node that reaches *some* free node instead
fails: a trilinear splat fixes the 8 corners of a cell, two coarse nodes can then reach only
the same free node, their columns are parallel and the coarse operator is singular.

Everything works on blocks of right-hand sides (n, k) so the x, y and z components share
each pass over the matrices.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sparse
import scipy.sparse.linalg as sparse_linalg
from numba import njit, prange

COARSEST_UNKNOWNS = 4000  # solved directly below this size
MIN_REDUCTION = 0.7  # stop coarsening once a level keeps more than this fraction
SMOOTHING_SWEEPS = 2


def coarse_positions_1d(n_fine: int) -> np.ndarray:
    """Fine index of each of the n_fine // 2 + 1 coarse nodes: 2 I, the last one on the last
    fine node (index n_fine - 1, a half cell, when n_fine is even), so every coarse node has
    an injection node."""
    return np.minimum(2 * np.arange(n_fine // 2 + 1), n_fine - 1)


def interpolation_1d(n_fine: int) -> sparse.csr_matrix:
    """Linear interpolation from the coarse nodes at ``coarse_positions_1d`` to n_fine nodes."""
    positions = coarse_positions_1d(n_fine)
    fine = np.arange(n_fine)
    right = np.clip(np.searchsorted(positions, fine, side="left"), 0, len(positions) - 1)
    on_node = positions[right] == fine
    left = np.where(on_node, right, right - 1)
    weight_right = np.where(on_node, 1.0, (fine - positions[left]) / np.maximum(positions[right] - positions[left], 1))
    rows = np.concatenate([fine, fine[~on_node]])
    cols = np.concatenate([right, left[~on_node]])
    vals = np.concatenate([weight_right, 1.0 - weight_right[~on_node]])
    return sparse.csr_matrix((vals, (rows, cols)), shape=(n_fine, len(positions)))


def injection_nodes(shape: tuple[int, int, int]) -> np.ndarray:
    """Flat fine index of the node each coarse node (C order) sits on."""
    axes = [coarse_positions_1d(n) for n in shape]
    grid = np.meshgrid(*axes, indexing="ij")
    return np.ravel_multi_index(tuple(g.ravel() for g in grid), shape)


def lattice_interpolation(shape: tuple[int, int, int]) -> tuple[sparse.csr_matrix, tuple[int, int, int]]:
    """Trilinear prolongation from the half-resolution lattice (C order, like the fine one)."""
    factors = [interpolation_1d(n) for n in shape]
    prolongation = sparse.kron(factors[0], sparse.kron(factors[1], factors[2], format="csr"), format="csr")
    return prolongation, tuple(f.shape[1] for f in factors)


@njit(cache=True, parallel=True)
def _csr_block_product(indptr, indices, data, x, out):
    """out = A x for a CSR matrix A and a block of columns x (n, k)."""
    for row in prange(len(indptr) - 1):
        for c in range(x.shape[1]):
            out[row, c] = 0.0
        for entry in range(indptr[row], indptr[row + 1]):
            value = data[entry]
            column = indices[entry]
            for c in range(x.shape[1]):
                out[row, c] += value * x[column, c]


@njit(cache=True, parallel=True)
def _csr_residual(indptr, indices, data, x, rhs, out):
    """out = rhs - A x."""
    for row in prange(len(indptr) - 1):
        for c in range(x.shape[1]):
            out[row, c] = rhs[row, c]
        for entry in range(indptr[row], indptr[row + 1]):
            value = data[entry]
            column = indices[entry]
            for c in range(x.shape[1]):
                out[row, c] -= value * x[column, c]


@njit(cache=True, parallel=True)
def _csr_jacobi_sweep(indptr, indices, data, scale, x, rhs, out):
    """out = x + scale * (rhs - A x): one damped Jacobi sweep, fused with its residual."""
    for row in prange(len(indptr) - 1):
        for c in range(x.shape[1]):
            out[row, c] = rhs[row, c]
        for entry in range(indptr[row], indptr[row + 1]):
            value = data[entry]
            column = indices[entry]
            for c in range(x.shape[1]):
                out[row, c] -= value * x[column, c]
        for c in range(x.shape[1]):
            out[row, c] = x[row, c] + scale[row] * out[row, c]


class CsrOperator:
    """A CSR matrix applied to blocks of columns (n, k) by parallel Numba kernels."""

    def __init__(self, matrix: sparse.spmatrix):
        matrix = sparse.csr_matrix(matrix)
        matrix.sort_indices()
        self.shape = matrix.shape
        # 32-bit column indices (always enough here) cut the kernels' memory traffic.
        index_type = np.int32 if max(matrix.shape) < 2**31 else np.int64
        self.indptr = matrix.indptr.astype(np.int64, copy=False)
        self.indices = matrix.indices.astype(index_type, copy=False)
        self.data = matrix.data.astype(np.float64, copy=False)

    def __matmul__(self, x: np.ndarray) -> np.ndarray:
        x = np.ascontiguousarray(x, dtype=np.float64)
        out = np.empty((self.shape[0], x.shape[1]))
        _csr_block_product(self.indptr, self.indices, self.data, x, out)
        return out

    def residual(self, x: np.ndarray, rhs: np.ndarray) -> np.ndarray:
        out = np.empty_like(x)
        _csr_residual(self.indptr, self.indices, self.data, x, np.ascontiguousarray(rhs), out)
        return out

    def jacobi_sweep(self, scale: np.ndarray, x: np.ndarray, rhs: np.ndarray) -> np.ndarray:
        out = np.empty_like(x)
        _csr_jacobi_sweep(self.indptr, self.indices, self.data, scale, x, np.ascontiguousarray(rhs), out)
        return out


class _Level:
    def __init__(self, matrix: sparse.csr_matrix):
        self.matrix = CsrOperator(matrix)
        diagonal = matrix.diagonal()
        # Gershgorin bound on the spectral radius of D^-1 A: exact (2) for the fine stencil,
        # safe for the Galerkin operators; weight 4 / (3 rho) as in smoothed aggregation.
        # (Every row holds at least its diagonal, so reduceat sees no empty row.)
        row_sums = np.add.reduceat(np.abs(self.matrix.data), self.matrix.indptr[:-1])
        radius = float(np.max(row_sums / diagonal))
        self.scale = 4.0 / (3.0 * radius) / diagonal
        self.prolongation: CsrOperator | None = None
        self.restriction: CsrOperator | None = None


class MultigridPreconditioner:
    """One symmetric V-cycle for ``matrix``, whose unknowns are the lattice nodes ``nodes``.

    ``nodes`` are the flat (C-order) indices, in a lattice of ``shape``, of the matrix's rows.
    """

    def __init__(
        self,
        matrix: sparse.spmatrix,
        shape: tuple[int, int, int],
        nodes: np.ndarray,
        coarsest_unknowns: int = COARSEST_UNKNOWNS,
    ):
        matrix = sparse.csr_matrix(matrix)
        nodes = np.asarray(nodes, dtype=np.int64)
        self.levels = [_Level(matrix)]
        while matrix.shape[0] > coarsest_unknowns:
            full, coarse_shape = lattice_interpolation(shape)
            is_unknown = np.zeros(int(np.prod(shape)), dtype=bool)
            is_unknown[nodes] = True
            kept = np.flatnonzero(is_unknown[injection_nodes(shape)])
            if len(kept) == 0 or len(kept) > MIN_REDUCTION * len(nodes):
                break
            prolongation = full[nodes][:, kept].tocsr()
            restriction = prolongation.T.tocsr()
            matrix = (restriction @ matrix @ prolongation).tocsr()
            level = self.levels[-1]
            level.prolongation, level.restriction = CsrOperator(prolongation), CsrOperator(restriction)
            self.levels.append(_Level(matrix))
            shape, nodes = coarse_shape, kept
        try:
            self.coarsest = sparse_linalg.splu(matrix.tocsc(), permc_spec="MMD_AT_PLUS_A")
        except RuntimeError as err:  # cannot happen for an SPD fine matrix (see the module doc)
            raise RuntimeError(
                f"multigrid: the coarsest operator ({matrix.shape[0]} unknowns, level {len(self.levels)}) "
                f"is singular ({err}); the fine matrix is not positive definite or the coarse space "
                "lost rank. Work around it with method_a.cg_preconditioner: jacobi or "
                "method_a.solver: direct, and report the case"
            ) from err

    @property
    def n_levels(self) -> int:
        return len(self.levels)

    def __call__(self, residual: np.ndarray) -> np.ndarray:
        return self._cycle(0, np.ascontiguousarray(residual, dtype=np.float64))

    def _cycle(self, index: int, rhs: np.ndarray) -> np.ndarray:
        if index == len(self.levels) - 1:
            return self.coarsest.solve(rhs)
        level = self.levels[index]
        x = level.scale[:, None] * rhs  # the first sweep from x = 0
        for _ in range(SMOOTHING_SWEEPS - 1):
            x = level.matrix.jacobi_sweep(level.scale, x, rhs)
        coarse_rhs = level.restriction @ level.matrix.residual(x, rhs)
        x = x + level.prolongation @ self._cycle(index + 1, coarse_rhs)
        for _ in range(SMOOTHING_SWEEPS):
            x = level.matrix.jacobi_sweep(level.scale, x, rhs)
        return x


def jacobi_preconditioner(matrix: sparse.spmatrix):
    inverse_diagonal = (1.0 / sparse.csr_matrix(matrix).diagonal())[:, None]
    return lambda residual: inverse_diagonal * residual


def block_pcg(
    matrix: sparse.spmatrix,
    rhs: np.ndarray,
    preconditioner,
    tol: float,
    max_iterations: int,
    history: list | None = None,
) -> tuple[np.ndarray, np.ndarray, bool]:
    """Independent preconditioned CG runs for the columns of ``rhs`` (n, k), in lockstep.

    Each column stops at ||r|| <= tol ||b||; a zero column stays exactly zero. Returns
    (solution, iterations per column, converged). ``history``, if given, receives the
    largest relative residual over the columns after each iteration.
    """
    operator = CsrOperator(matrix)
    rhs = np.asarray(rhs, dtype=np.float64)
    solution = np.zeros_like(rhs)
    norms = np.linalg.norm(rhs, axis=0)
    iterations = np.zeros(rhs.shape[1], dtype=np.int64)
    columns = np.flatnonzero(norms > 0.0)
    if len(columns) == 0:
        return solution, iterations, True
    target = tol * norms[columns]
    residual = np.ascontiguousarray(rhs[:, columns])
    x = np.zeros_like(residual)
    z = preconditioner(residual)
    direction = z.copy()
    rz = np.einsum("ij,ij->j", residual, z)
    running = np.ones(len(columns), dtype=bool)
    for _ in range(max_iterations):
        product = operator @ direction
        curvature = np.einsum("ij,ij->j", direction, product)
        step = np.divide(rz, curvature, out=np.zeros_like(rz), where=running & (curvature > 0))
        x += step * direction
        residual -= step * product
        iterations[columns] += running
        residual_norms = np.linalg.norm(residual, axis=0)
        if history is not None:
            history.append(float(np.max(residual_norms / norms[columns])))
        running &= residual_norms > target
        if not running.any():
            break
        z = preconditioner(residual)
        rz_new = np.einsum("ij,ij->j", residual, z)
        beta = np.divide(rz_new, rz, out=np.zeros_like(rz), where=running)
        direction = z + beta * direction
        rz = np.where(running, rz_new, rz)
    solution[:, columns] = x
    return solution, iterations, not running.any()
