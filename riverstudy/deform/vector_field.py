"""Method A (paper section 3): a Laplace-smoothed displacement field from terrain correspondences.

Corresponding point pairs (p0 on the base terrain, p1 on the deformed one) give displacements
d = p1 - p0. They are assigned to the nodes of a regular lattice enclosing terrains and water
(nearest node, or a trilinear splat onto the cell's 8 corners), those nodes are fixed
(Dirichlet), and every other node solves the discrete Laplace equation with the standard
7-point stencil, the outer faces being natural (Neumann) boundaries. The paper's method is
reproduced as printed: the field interpolates between terrain points and extrapolates into
the water above them; its weaknesses are part of the study.

Neumann faces use the mirror (ghost node) condition v[-1] = v[1], the second-order central
difference of dv/dn = 0 at the face node. Scaling each boundary node's equation by its dual
cell volume (1/2 on faces, 1/4 on edges, 1/8 at corners) makes the system symmetric: it is the
weighted graph Laplacian whose edge weight is the area of the dual face the edge crosses. The
free-node block of that matrix is the same for x, y and z and is factorised (or
preconditioned) once for all three components.

Displacements and their gradient between nodes come from trilinear interpolation; the
Jacobian I + grad(v) is the exact derivative of the piecewise-trilinear map that moves the
particles, so det(I + grad(v)) - 1 is the map's actual local volume change.
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.sparse as sparse
import scipy.sparse.linalg as sparse_linalg
from numba import njit, prange

from riverstudy.deform.multigrid import MultigridPreconditioner, block_pcg, jacobi_preconditioner

log = logging.getLogger(__name__)

SPLAT_MODES = ("nearest", "trilinear")
SOLVERS = ("direct", "cg")
PRECONDITIONERS = ("multigrid", "jacobi")
CORRESPONDENCE_COLUMNS = ("x0", "y0", "z0", "x1", "y1", "z1")
# Points this close to a lattice face (in spacings) count as on it, so rounding in the
# enclosing-box arithmetic never rejects a point the box was built around.
BOX_TOLERANCE = 1e-9


# ---------------------------------------------------------------------------- lattice
@dataclass(frozen=True)
class Lattice:
    """Regular lattice: node (i, j, k) sits at ``origin + spacing * (i, j, k)``."""

    origin: np.ndarray  # (3,)
    spacing: float
    shape: tuple[int, int, int]

    def __post_init__(self) -> None:
        origin = np.asarray(self.origin, dtype=np.float64).reshape(3)
        object.__setattr__(self, "origin", origin)
        object.__setattr__(self, "shape", tuple(int(n) for n in self.shape))
        if not (np.isfinite(self.spacing) and self.spacing > 0):
            raise ValueError(f"lattice spacing must be a positive number, got {self.spacing}")
        if len(self.shape) != 3 or min(self.shape) < 2:
            raise ValueError(f"lattice shape must have at least 2 nodes per axis, got {self.shape}")

    @classmethod
    def enclosing(
        cls,
        point_sets,
        spacing: float,
        padding: float,
        max_nodes: int | None = None,
    ) -> "Lattice":
        """The lattice covering every point of ``point_sets`` (arrays (M, 3)) plus ``padding``.

        Boxes are point sets too: pass a terrain's ``bounds()`` or a frame's min/max rows.
        """
        if not (np.isfinite(spacing) and spacing > 0):
            raise ValueError(f"lattice spacing must be a positive number, got {spacing}")
        if not (np.isfinite(padding) and padding >= 0):
            raise ValueError(f"lattice padding must be >= 0, got {padding}")
        lows, highs = [], []
        for points in point_sets:
            points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
            if len(points) == 0:
                continue
            if not np.isfinite(points).all():
                raise ValueError("cannot build a lattice around non-finite (NaN or inf) points")
            lows.append(points.min(axis=0))
            highs.append(points.max(axis=0))
        if not lows:
            raise ValueError("cannot build a lattice: no points to enclose")
        low = np.min(lows, axis=0) - padding
        high = np.max(highs, axis=0) + padding
        cells = np.maximum(np.ceil((high - low) / spacing - BOX_TOLERANCE).astype(np.int64), 1)
        # Centre the rounding slack so the padding is the same on both sides of each axis.
        origin = low - 0.5 * (cells * spacing - (high - low))
        lattice = cls(origin, float(spacing), tuple(int(c) + 1 for c in cells))
        if max_nodes is not None and lattice.n_nodes > max_nodes:
            raise ValueError(
                f"lattice of shape {lattice.shape} ({lattice.n_nodes} nodes) for box {lattice.describe_box()} "
                f"exceeds the limit of {max_nodes} nodes (method_a.max_lattice_nodes); "
                f"increase method_a.lattice_spacing (now {spacing}) or the limit"
            )
        return lattice

    @property
    def n_nodes(self) -> int:
        return int(np.prod(self.shape))

    @property
    def upper(self) -> np.ndarray:
        return self.origin + self.spacing * (np.asarray(self.shape) - 1)

    def describe_box(self) -> str:
        low = ", ".join(f"{v:.4g}" for v in self.origin)
        high = ", ".join(f"{v:.4g}" for v in self.upper)
        return f"[{low}] .. [{high}] m"

    def node_positions(self) -> np.ndarray:
        """(nx, ny, nz, 3) node coordinates."""
        axes = [self.origin[a] + self.spacing * np.arange(self.shape[a]) for a in range(3)]
        return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)

    def contains(self, points: np.ndarray) -> np.ndarray:
        """Mask of points inside the lattice box (faces included)."""
        slack = BOX_TOLERANCE * self.spacing
        points = np.asarray(points, dtype=np.float64)
        return np.all((points >= self.origin - slack) & (points <= self.upper + slack), axis=-1)

    def lattice_coordinates(self, points: np.ndarray) -> np.ndarray:
        """Positions in units of nodes, clipped to the box (callers check containment first)."""
        u = (np.asarray(points, dtype=np.float64) - self.origin) / self.spacing
        return np.clip(u, 0.0, np.asarray(self.shape, dtype=np.float64) - 1.0)


def check_spacing_resolves_channel(spacing: float, channel_width: float, where: str = "terrain") -> None:
    """A lattice coarser than the channel puts no node inside the water: refuse it."""
    if spacing >= channel_width:
        raise ValueError(
            f"method_a.lattice_spacing {spacing} m is too coarse for the {where}: its narrowest channel is "
            f"{channel_width:.4g} m wide; allowed: lattice_spacing < {channel_width:.4g}"
        )


# --------------------------------------------------------------------- correspondences
def check_correspondences(p0: np.ndarray, p1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Validate pairs: equal (N, 3) shapes, N >= 1, all finite. Returns float64 copies."""
    p0 = np.asarray(p0, dtype=np.float64)
    p1 = np.asarray(p1, dtype=np.float64)
    if p0.ndim != 2 or p0.shape[1:] != (3,) or p0.shape != p1.shape:
        raise ValueError(
            f"correspondence arrays must both be (N, 3); got p0 {p0.shape} and p1 {p1.shape}"
        )
    if len(p0) == 0:
        raise ValueError("no correspondences: at least one point pair is needed to fix the field")
    bad = np.flatnonzero(~(np.isfinite(p0).all(axis=1) & np.isfinite(p1).all(axis=1)))
    if len(bad):
        raise ValueError(
            f"{len(bad)} correspondence pair(s) contain NaN or inf, at pair index(es) {_preview(bad)}"
        )
    return p0, p1


def _preview(indices: np.ndarray, limit: int = 20) -> str:
    shown = ", ".join(str(int(i)) for i in indices[:limit])
    return shown + (f", ... ({len(indices) - limit} more)" if len(indices) > limit else "")


def read_correspondence_csv(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """Pairs from a CSV with columns x0,y0,z0,x1,y1,z1 (``#`` comment lines allowed)."""
    import pandas as pd

    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: correspondence file does not exist")
    try:
        table = pd.read_csv(path, comment="#", skipinitialspace=True)
    except pd.errors.EmptyDataError as err:
        raise ValueError(f"{path}: correspondence file is empty: no correspondences") from err
    except (pd.errors.ParserError, UnicodeDecodeError) as err:
        raise ValueError(f"{path}: not a readable CSV file: {err}") from err
    table.columns = [str(c).strip() for c in table.columns]
    missing = [c for c in CORRESPONDENCE_COLUMNS if c not in table.columns]
    if missing:
        raise ValueError(
            f"{path}: missing column(s) {', '.join(missing)}; a correspondence file needs the columns "
            f"{','.join(CORRESPONDENCE_COLUMNS)} (found: {','.join(table.columns)})"
        )
    if len(table) == 0:
        raise ValueError(f"{path}: no correspondences (the file has a header but no rows)")
    values = table[list(CORRESPONDENCE_COLUMNS)].apply(pd.to_numeric, errors="coerce").to_numpy(np.float64)
    bad = np.flatnonzero(~np.isfinite(values).all(axis=1))
    if len(bad):
        raise ValueError(
            f"{path}: {len(bad)} row(s) hold NaN, inf or non-numbers: data row(s) {_preview(bad + 1)} "
            "(1-based, header and comment lines not counted)"
        )
    return values[:, :3].copy(), values[:, 3:].copy()


def assign_correspondences(
    lattice: Lattice,
    p0: np.ndarray,
    p1: np.ndarray,
    splat: str = "nearest",
) -> tuple[np.ndarray, np.ndarray]:
    """Fix lattice nodes to the displacements p1 - p0, placed at p0.

    ``nearest``: each pair fixes its nearest node; several pairs on one node are averaged.
    ``trilinear``: each pair reaches the 8 corners of its cell with the trilinear weights;
    a node's value is the weight-averaged displacement of the pairs reaching it (corners
    with weight zero, e.g. for a pair exactly on a node, are not fixed by that pair).
    Returns (fixed_mask (nx, ny, nz) bool, fixed_values (nx, ny, nz, 3), zero where free).
    """
    if splat not in SPLAT_MODES:
        raise ValueError(f"splat mode {splat!r} is not allowed; allowed: {', '.join(SPLAT_MODES)}")
    p0, p1 = check_correspondences(p0, p1)
    inside = lattice.contains(p0)
    if not inside.all():
        outside = np.flatnonzero(~inside)
        raise ValueError(
            f"{len(outside)} of {len(p0)} correspondence point(s) lie outside the lattice box "
            f"{lattice.describe_box()} (pair index(es) {_preview(outside)}); enlarge method_a.lattice_padding "
            "or check the correspondences"
        )
    displacement = p1 - p0
    u = lattice.lattice_coordinates(p0)
    shape = np.asarray(lattice.shape)
    if splat == "nearest":
        flat = np.ravel_multi_index(tuple(np.rint(u).astype(np.int64).T), lattice.shape)
        weights = np.ones(len(p0))
    else:
        base = np.minimum(np.floor(u).astype(np.int64), shape - 2)
        frac = u - base
        flats, weight_list, rows = [], [], []
        for corner in np.ndindex(2, 2, 2):
            offset = np.asarray(corner)
            w = np.prod(np.where(offset == 1, frac, 1.0 - frac), axis=1)
            flats.append(np.ravel_multi_index(tuple((base + offset).T), lattice.shape))
            weight_list.append(w)
            rows.append(np.arange(len(p0)))
        flat = np.concatenate(flats)
        weights = np.concatenate(weight_list)
        displacement = displacement[np.concatenate(rows)]
        keep = weights > 0.0
        flat, weights, displacement = flat[keep], weights[keep], displacement[keep]
    total_weight = np.bincount(flat, weights=weights, minlength=lattice.n_nodes)
    fixed = total_weight > 0.0
    values = np.zeros((lattice.n_nodes, 3))
    for axis in range(3):
        sums = np.bincount(flat, weights=weights * displacement[:, axis], minlength=lattice.n_nodes)
        values[fixed, axis] = sums[fixed] / total_weight[fixed]
    return fixed.reshape(lattice.shape), values.reshape(lattice.shape + (3,))


# ---------------------------------------------------------------------- Laplace solve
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
    solution, iterations, converged = block_pcg(matrix, rhs, apply_preconditioner, tol, max_iterations)
    info["cg_iterations"] = [int(i) for i in iterations]
    if not converged:
        residual = np.linalg.norm(rhs - matrix @ solution, axis=0) / np.maximum(np.linalg.norm(rhs, axis=0), 1e-300)
        raise ValueError(
            f"CG ({preconditioner} preconditioner) did not reach method_a.cg_tolerance {tol:g} within "
            f"method_a.cg_max_iterations = {max_iterations} iterations (relative residuals x, y, z: "
            f"{', '.join(f'{r:.3g}' for r in residual)}); raise cg_max_iterations or loosen cg_tolerance"
        )
    return solution


# ------------------------------------------------------------------------ evaluation
@njit(cache=True, parallel=True)
def _sample_trilinear(field, origin, spacing, points, displacement, jacobian, clamped):
    nx, ny, nz = field.shape[0], field.shape[1], field.shape[2]
    sizes = (nx, ny, nz)
    for p in prange(points.shape[0]):
        base = np.empty(3, dtype=np.int64)
        frac = np.empty(3)
        slope = np.ones(3)  # 0 along axes where the point was clamped: constant extension
        outside = False
        for a in range(3):
            u = (points[p, a] - origin[a]) / spacing
            top = sizes[a] - 1.0
            if u < 0.0:
                u = 0.0
                outside = True
                slope[a] = 0.0
            elif u > top:
                u = top
                outside = True
                slope[a] = 0.0
            cell = min(int(np.floor(u)), sizes[a] - 2)
            base[a] = cell
            frac[a] = u - cell
        clamped[p] = outside
        for c in range(3):
            displacement[p, c] = 0.0
            for a in range(3):
                jacobian[p, c, a] = 0.0
        for corner in range(8):
            ox = corner & 1
            oy = (corner >> 1) & 1
            oz = (corner >> 2) & 1
            wx = frac[0] if ox else 1.0 - frac[0]
            wy = frac[1] if oy else 1.0 - frac[1]
            wz = frac[2] if oz else 1.0 - frac[2]
            sx = 1.0 if ox else -1.0
            sy = 1.0 if oy else -1.0
            sz = 1.0 if oz else -1.0
            weight = wx * wy * wz
            dx = sx * wy * wz * slope[0] / spacing
            dy = wx * sy * wz * slope[1] / spacing
            dz = wx * wy * sz * slope[2] / spacing
            i, j, k = base[0] + ox, base[1] + oy, base[2] + oz
            for c in range(3):
                value = field[i, j, k, c]
                displacement[p, c] += weight * value
                jacobian[p, c, 0] += dx * value
                jacobian[p, c, 1] += dy * value
                jacobian[p, c, 2] += dz * value


def interpolate(field: np.ndarray, lattice: Lattice, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Trilinear displacement (N, 3), its gradient (N, 3, 3) [component, axis] and a clamped mask.

    A point outside the lattice is evaluated at its nearest point of the lattice box (the
    field extends constantly outwards, so the gradient along a clamped axis is zero).
    """
    field = np.ascontiguousarray(field, dtype=np.float64)
    if field.shape != lattice.shape + (3,):
        raise ValueError(f"field shape {field.shape} does not match the lattice {lattice.shape + (3,)}")
    points = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
    displacement = np.empty((len(points), 3))
    jacobian = np.empty((len(points), 3, 3))
    clamped = np.empty(len(points), dtype=np.bool_)
    _sample_trilinear(field, lattice.origin, float(lattice.spacing), points, displacement, jacobian, clamped)
    return displacement, jacobian, clamped


@dataclass(frozen=True)
class DeformedParticles:
    positions: np.ndarray  # (N, 3)
    velocities: np.ndarray  # (N, 3)
    volume_change: np.ndarray  # (N,) det(I + grad v) - 1
    clamped: np.ndarray  # (N,) bool: evaluated at the nearest point of the lattice box


def deform_frame(field: np.ndarray, lattice: Lattice, positions: np.ndarray, velocities: np.ndarray) -> DeformedParticles:
    """Move particles by the field and map velocities by its Jacobian (I + grad v).

    Written as x + v(x) and u + grad(v) u so that a zero field returns the inputs bit for bit.
    """
    positions = np.asarray(positions, dtype=np.float64)
    velocities = np.asarray(velocities, dtype=np.float64)
    if positions.shape != velocities.shape or positions.ndim != 2 or positions.shape[1:] != (3,):
        raise ValueError(f"positions {positions.shape} and velocities {velocities.shape} must both be (N, 3)")
    displacement, gradient, clamped = interpolate(field, lattice, positions)
    new_positions = positions + displacement
    new_velocities = velocities + np.einsum("nij,nj->ni", gradient, velocities)
    volume_change = np.linalg.det(gradient + np.eye(3)) - 1.0
    return DeformedParticles(new_positions, new_velocities, volume_change, clamped)


def summarize(values: np.ndarray) -> dict[str, float]:
    """mean, std, p1, p99, min, max of a sample (all NaN for an empty one)."""
    values = np.asarray(values, dtype=np.float64)
    if values.size == 0:
        return {key: float("nan") for key in ("mean", "std", "p1", "p99", "min", "max")}
    p1, p99 = np.percentile(values, [1, 99])
    return {
        "mean": float(values.mean()),
        "std": float(values.std()),
        "p1": float(p1),
        "p99": float(p99),
        "min": float(values.min()),
        "max": float(values.max()),
    }
