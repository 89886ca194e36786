"""The discrete Laplace equation on a lattice: fixed (Dirichlet) nodes, natural (Neumann) faces.

Standard 7-point stencil, solved for the three displacement components at once. Neumann
faces use the mirror (ghost node) condition v[-1] = v[1], the second-order central
difference of dv/dn = 0 at the face node. Scaling each boundary node's equation by its dual
cell volume (1/2 on faces, 1/4 on edges, 1/8 at corners) makes the system symmetric: it is
the weighted graph Laplacian whose edge weight is the area of the dual face the edge
crosses. The free-node block of that matrix is the same for x, y and z, so it is
factorised (direct) or preconditioned (cg) once for all three components.
"""

from __future__ import annotations

import logging

import numpy as np
import scipy.sparse as sparse
import scipy.sparse.linalg as sparse_linalg
from numba import njit

from riverstudy.deform.field.lattice import Lattice
from riverstudy.deform.field.multigrid import MultigridPreconditioner, block_pcg, jacobi_preconditioner

log = logging.getLogger(__name__)

SOLVERS = ("direct", "cg")
PRECONDITIONERS = ("multigrid", "jacobi")


def boundary_factors(shape: tuple[int, int, int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per axis: 1/2 on the two end nodes, 1 inside (dual-cell extent in units of spacing)."""
    factors = []
    for n in shape:
        factor = np.ones(n)
        factor[[0, -1]] = 0.5
        factors.append(factor)
    return tuple(factors)


@njit(cache=True)
def _assemble_free_system(nx, ny, nz, values, fx, fy, fz, free_index, n_free):
    """CSR rows (sorted columns) of the free-node matrix and its 3 right-hand sides.

    The edge from (i, j, k) along axis a carries the product of the other two axes'
    boundary factors: the area of the dual face it crosses.
    """
    indptr = np.zeros(n_free + 1, dtype=np.int64)
    indices = np.empty(7 * n_free, dtype=np.int64)
    data = np.empty(7 * n_free)
    rhs = np.zeros((n_free, 3))
    steps = (ny * nz, nz, 1)
    entry = 0
    for i in range(nx):
        for j in range(ny):
            for k in range(nz):
                node = (i * ny + j) * nz + k
                row = free_index[node]
                if row < 0:
                    continue
                weights = (fy[j] * fz[k], fx[i] * fz[k], fx[i] * fy[j])
                coords = (i, j, k)
                sizes = (nx, ny, nz)
                diagonal = 0.0
                diagonal_slot = -1
                # neighbours in increasing flat index: -x, -y, -z, self, +z, +y, +x
                for slot in range(7):
                    if slot == 3:
                        diagonal_slot = entry
                        indices[entry] = row
                        entry += 1
                        continue
                    axis = slot if slot < 3 else 6 - slot
                    direction = -1 if slot < 3 else 1
                    coordinate = coords[axis] + direction
                    if coordinate < 0 or coordinate >= sizes[axis]:
                        continue
                    neighbour = node + direction * steps[axis]
                    weight = weights[axis]
                    diagonal += weight
                    column = free_index[neighbour]
                    if column >= 0:
                        indices[entry] = column
                        data[entry] = -weight
                        entry += 1
                    else:
                        for c in range(3):
                            rhs[row, c] += weight * values[neighbour, c]
                data[diagonal_slot] = diagonal
                indptr[row + 1] = entry
    return indptr, indices[:entry], data[:entry], rhs


def laplace_system(
    lattice: Lattice, fixed_mask: np.ndarray, fixed_values: np.ndarray
) -> tuple[sparse.csr_matrix, np.ndarray, np.ndarray]:
    """The free-node system K x = b (3 right-hand sides) of the Dirichlet-Neumann problem.

    K is the mirror-Neumann 7-point stencil scaled by each node's dual-cell volume, hence
    symmetric; positive definite whenever at least one node is fixed (the lattice is
    connected). Returns (K (n_free, n_free) CSR, b (n_free, 3), free node flat indices).
    """
    fixed = np.asarray(fixed_mask, dtype=bool).ravel()
    values = np.ascontiguousarray(fixed_values, dtype=np.float64).reshape(-1, 3)
    free_nodes = np.flatnonzero(~fixed)
    free_index = np.full(lattice.n_nodes, -1, dtype=np.int64)
    free_index[free_nodes] = np.arange(len(free_nodes))
    fx, fy, fz = boundary_factors(lattice.shape)
    indptr, indices, data, rhs = _assemble_free_system(
        *lattice.shape, values, fx, fy, fz, free_index, len(free_nodes)
    )
    matrix = sparse.csr_matrix((data, indices, indptr), shape=(len(free_nodes), len(free_nodes)))
    return matrix, rhs, free_nodes


def solve_laplace(
    lattice: Lattice,
    fixed_mask: np.ndarray,
    fixed_values: np.ndarray,
    solver: str = "cg",
    tol: float = 1e-10,
    max_iterations: int = 1000,
    preconditioner: str = "multigrid",
    direct_max_unknowns: int | None = None,
    stats: dict | None = None,
) -> np.ndarray:
    """Field (nx, ny, nz, 3): fixed nodes keep ``fixed_values`` exactly, the rest is harmonic.

    ``cg``: conjugate gradients on the three components in lockstep, preconditioned by a
    multigrid V-cycle (or Jacobi, for comparison), stopped at relative residual ``tol``.
    ``direct``: one sparse LU (SuperLU, nested-dissection order) for all three components;
    its fill-in grows fast with the lattice, so it is meant for small lattices and as a reference
    (``direct_max_unknowns`` refuses larger systems instead of exhausting memory).
    ``stats``, if given, receives the free-node count and the solver's iteration counts.
    """
    if solver not in SOLVERS:
        raise ValueError(f"solver {solver!r} is not allowed; allowed: {', '.join(SOLVERS)}")
    if preconditioner not in PRECONDITIONERS:
        raise ValueError(
            f"preconditioner {preconditioner!r} is not allowed; allowed: {', '.join(PRECONDITIONERS)}"
        )
    fixed_mask = np.asarray(fixed_mask, dtype=bool)
    fixed_values = np.asarray(fixed_values, dtype=np.float64)
    if fixed_mask.shape != lattice.shape or fixed_values.shape != lattice.shape + (3,):
        raise ValueError(
            f"fixed mask {fixed_mask.shape} / values {fixed_values.shape} do not match the lattice "
            f"shape {lattice.shape} (expected {lattice.shape} and {lattice.shape + (3,)})"
        )
    n_fixed = int(fixed_mask.sum())
    if n_fixed == 0:
        raise ValueError(
            "no lattice node is fixed by a correspondence: the Laplace problem with only Neumann "
            "boundaries has no unique solution; provide correspondences inside the lattice"
        )
    if not np.isfinite(fixed_values[fixed_mask]).all():
        raise ValueError("fixed node values contain NaN or inf")
    n_free = lattice.n_nodes - n_fixed
    if solver == "direct" and direct_max_unknowns is not None and n_free > direct_max_unknowns:
        raise ValueError(
            f"method_a.solver 'direct' on {n_free} unknowns (lattice {lattice.shape}) exceeds "
            f"method_a.direct_max_unknowns = {direct_max_unknowns}: the sparse LU would need too much "
            "memory and time; use method_a.solver: cg"
        )
    field = np.where(fixed_mask[..., None], fixed_values, 0.0).reshape(-1, 3)
    matrix, rhs, free_nodes = laplace_system(lattice, fixed_mask, fixed_values)
    info: dict = {"n_fixed": n_fixed, "n_free": n_free, "solver": solver}
    if n_free:
        if solver == "direct":
            field[free_nodes] = _solve_direct(lattice, matrix, rhs, free_nodes)
        else:
            field[free_nodes] = _solve_cg(lattice, matrix, rhs, free_nodes, tol, max_iterations, preconditioner, info)
    log.debug("Laplace solve on lattice %s: %s", lattice.shape, info)
    if stats is not None:
        stats.update(info)
    return field.reshape(lattice.shape + (3,))


def nested_dissection_order(shape: tuple[int, int, int], leaf: int = 8) -> np.ndarray:
    """All flat node indices, ordered by geometric nested dissection of the lattice.

    Each box is split across its longest axis by a one-node-thick plane that is numbered
    after both halves, which keeps the LU fill-in of a lattice Laplacian far below the
    general-purpose column orderings (3-6x fewer entries here).
    """
    index = np.arange(int(np.prod(shape))).reshape(shape)
    order: list[np.ndarray] = []

    def dissect(low: list[int], high: list[int]) -> None:
        extent = [h - l for l, h in zip(low, high)]
        if min(extent) <= 0:
            return
        if max(extent) <= leaf:
            order.append(index[low[0]:high[0], low[1]:high[1], low[2]:high[2]].ravel())
            return
        axis = int(np.argmax(extent))
        middle = (low[axis] + high[axis]) // 2
        first_high, second_low = list(high), list(low)
        first_high[axis], second_low[axis] = middle, middle + 1
        dissect(low, first_high)
        dissect(second_low, high)
        plane_low, plane_high = list(low), list(high)
        plane_low[axis], plane_high[axis] = middle, middle + 1
        order.append(index[plane_low[0]:plane_high[0], plane_low[1]:plane_high[1], plane_low[2]:plane_high[2]].ravel())

    dissect([0, 0, 0], list(shape))
    return np.concatenate(order)


def _solve_direct(lattice: Lattice, matrix: sparse.csr_matrix, rhs: np.ndarray, free_nodes: np.ndarray) -> np.ndarray:
    free_index = np.full(lattice.n_nodes, -1, dtype=np.int64)
    free_index[free_nodes] = np.arange(len(free_nodes))
    permutation = free_index[nested_dissection_order(lattice.shape)]
    permutation = permutation[permutation >= 0]
    permuted = matrix[permutation][:, permutation].tocsc()
    # SPD matrix: no pivoting is needed, so SuperLU keeps the nested-dissection order; a zero
    # right-hand side gives an exactly zero solution.
    factor = sparse_linalg.splu(permuted, permc_spec="NATURAL", diag_pivot_thresh=0.0)
    solution = np.empty_like(rhs)
    solution[permutation] = factor.solve(rhs[permutation])
    return solution


def _solve_cg(lattice, matrix, rhs, free_nodes, tol, max_iterations, preconditioner, info) -> np.ndarray:
    matrix = matrix.tocsr()
    if preconditioner == "multigrid":
        apply_preconditioner = MultigridPreconditioner(matrix, lattice.shape, free_nodes)
        info["multigrid_levels"] = apply_preconditioner.n_levels
    else:
        apply_preconditioner = jacobi_preconditioner(matrix)
    history: list[float] = []
    solution, iterations, converged = block_pcg(matrix, rhs, apply_preconditioner, tol, max_iterations, history)
    info["cg_iterations"] = [int(i) for i in iterations]
    if not converged:
        residual = np.linalg.norm(rhs - matrix @ solution, axis=0) / np.maximum(np.linalg.norm(rhs, axis=0), 1e-300)
        raise ValueError(
            f"CG ({preconditioner} preconditioner) did not reach method_a.cg_tolerance {tol:g} within "
            f"method_a.cg_max_iterations = {max_iterations} iterations (relative residuals x, y, z: "
            f"{', '.join(f'{r:.3g}' for r in residual)}); {cg_failure_advice(history, tol, preconditioner)}"
        )
    return solution


STAGNATION_FACTOR = 10.0  # less residual reduction than this over the second half = stagnation
STAGNATION_MIN_ITERATIONS = 10  # CG residuals are not monotone: judge only a longer run


def cg_failure_advice(history: list[float], tol: float, preconditioner: str = "multigrid") -> str:
    """What to change after an unconverged CG run, judged by its residual history.

    A run still converging steadily needs more iterations (or a looser tolerance); a run whose
    residual stopped falling would not reach ``tol`` with more iterations, so it says so and
    names the solvers that do not depend on the preconditioner.
    """
    if len(history) >= 2 and np.isfinite(history[-1]):
        middle = max(len(history) // 2 - 1, 0)
        half, final = history[middle], max(history[-1], 1e-300)
        other = next(p for p in PRECONDITIONERS if p != preconditioner)
        if len(history) >= STAGNATION_MIN_ITERATIONS and half < STAGNATION_FACTOR * final:
            return (
                f"the residual stagnated (it fell less than {STAGNATION_FACTOR:g}x over the last half of the "
                "iterations), so more iterations would not help: the preconditioned system is ill-conditioned; "
                f"use method_a.solver: direct (small lattices) or method_a.cg_preconditioner: {other}, "
                "or loosen method_a.cg_tolerance"
            )
        rate = np.log(max(half / final, 1.0 + 1e-12)) / (len(history) - 1 - middle)  # log reduction per iteration
        needed = int(np.ceil(len(history) + np.log(final / tol) / rate))
        return (
            f"the residual was still falling steadily: raise method_a.cg_max_iterations (about {needed} "
            "at the current rate) or loosen method_a.cg_tolerance"
        )
    if history and not np.isfinite(history[-1]):
        return "the residual is not finite: the system or the preconditioner is broken; use method_a.solver: direct"
    return "raise method_a.cg_max_iterations or loosen method_a.cg_tolerance"
