"""Global first stage of the correction: a pressure-Poisson projection on a grid (implicit density projection).

The particle iteration in ``method.py`` removes compression from the free surface inwards,
so a deep uniformly compressed layer needs many Jacobi sweeps. This stage removes the smooth
part in one linear solve, in the spirit of Kugelstadt et al. (2019), "Implicit density
projection for volume conserving liquids":

- cells of ``cell_size`` hold the particles; a cell is fluid if it holds one, solid if its
  centre lies below the terrain, air otherwise;
- the source of a fluid cell is the mean compression max(rho/rho0 - 1, 0) of its particles
  (compression only: expanded water is left alone, as in the particle iteration);
- solve -lap p = source with p = 0 in air (free surface) and zero flux into solid cells
  (7-point stencil, sparse direct solve), so that the displacement u = -grad p has
  div u = source: each compressed cell expands by its compression to first order;
- u lives on the cell faces (MAC layout) and reaches the particles by trilinear interpolation.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sparse
import scipy.sparse.linalg as sparse_linalg
from numba import njit, prange

AIR, FLUID, SOLID = 0, 1, 2
# Faces (axis, offset) of a cell: the 6 neighbours of the 7-point stencil.
NEIGHBOURS = ((0, -1), (0, 1), (1, -1), (1, 1), (2, -1), (2, 1))


@njit(cache=True, inline="always")
def _lower_and_weight(value, count):
    index = min(max(int(np.floor(value)), 0), count - 2)
    return index, min(max(value - index, 0.0), 1.0)


@njit(cache=True, parallel=True, fastmath=True)
def _face_displacement(positions, faces, axis, origin, cell_size, out):
    # Trilinear interpolation of one MAC component: faces[i, j, k] sits at the centre of the
    # face between cells i - 1 and i along `axis` (at cell centres along the other two axes).
    nx, ny, nz = faces.shape
    shift_x = 0.0 if axis == 0 else 0.5
    shift_y = 0.0 if axis == 1 else 0.5
    shift_z = 0.0 if axis == 2 else 0.5
    for p in prange(positions.shape[0]):
        i0, fx = _lower_and_weight((positions[p, 0] - origin[0]) / cell_size - shift_x, nx)
        j0, fy = _lower_and_weight((positions[p, 1] - origin[1]) / cell_size - shift_y, ny)
        k0, fz = _lower_and_weight((positions[p, 2] - origin[2]) / cell_size - shift_z, nz)
        value = 0.0
        for a in range(2):
            wx = fx if a else 1.0 - fx
            for b in range(2):
                wy = fy if b else 1.0 - fy
                for c in range(2):
                    wz = fz if c else 1.0 - fz
                    value += wx * wy * wz * faces[i0 + a, j0 + b, k0 + c]
        out[p, axis] = value


def grid_displacement(positions: np.ndarray, compression: np.ndarray, cell_size: float, solid_below) -> np.ndarray:
    """Displacement (N, 3) that expands compressed water by its compression, from one Poisson solve.

    ``compression`` (N,) is max(rho/rho0 - 1, 0) per particle; ``solid_below(xy) -> z`` the
    terrain height (cells whose centre is below it are solid; None = no terrain).
    """
    count = len(positions)
    if count == 0 or not (compression > 0).any():
        return np.zeros((count, 3))
    origin = positions.min(axis=0) - 1.5 * cell_size
    dims = np.ceil((positions.max(axis=0) + 1.5 * cell_size - origin) / cell_size).astype(np.int64)
    cell = np.floor((positions - origin) / cell_size).astype(np.int64)
    flat = np.ravel_multi_index(cell.T, dims)

    kind = np.full(int(np.prod(dims)), AIR, dtype=np.int8)
    if solid_below is not None:
        centres = origin + cell_size * (np.stack(np.unravel_index(np.arange(kind.size), dims), axis=1) + 0.5)
        kind[centres[:, 2] < solid_below(centres[:, :2])] = SOLID
    kind[flat] = FLUID
    fluid = np.flatnonzero(kind == FLUID)
    unknown = np.full(kind.size, -1, dtype=np.int64)
    unknown[fluid] = np.arange(len(fluid))
    source = np.bincount(unknown[flat], weights=compression, minlength=len(fluid))
    source /= np.bincount(unknown[flat], minlength=len(fluid))

    # -lap p = source, scaled by h^2: diagonal = fluid + air neighbours, -1 per fluid neighbour.
    fluid_index = np.stack(np.unravel_index(fluid, dims), axis=1)
    diagonal = np.zeros(len(fluid))
    rows, columns = [], []
    for axis, offset in NEIGHBOURS:
        neighbour = fluid_index.copy()
        neighbour[:, axis] += offset
        inside = (neighbour[:, axis] >= 0) & (neighbour[:, axis] < dims[axis])
        neighbour_kind = np.full(len(fluid), AIR, dtype=np.int8)
        neighbour_flat = np.zeros(len(fluid), dtype=np.int64)
        neighbour_flat[inside] = np.ravel_multi_index(neighbour[inside].T, dims)
        neighbour_kind[inside] = kind[neighbour_flat[inside]]
        diagonal += neighbour_kind != SOLID
        linked = neighbour_kind == FLUID
        rows.append(np.flatnonzero(linked))
        columns.append(unknown[neighbour_flat[linked]])
    rows, columns = np.concatenate(rows), np.concatenate(columns)
    # A pocket sealed by terrain has no air: a tiny shift keeps the matrix regular there.
    matrix = sparse.csr_matrix((np.concatenate([diagonal + 1e-9, -np.ones(len(rows))]),
                                (np.concatenate([np.arange(len(fluid)), rows]),
                                 np.concatenate([np.arange(len(fluid)), columns]))), shape=(len(fluid),) * 2)
    pressure_fluid = sparse_linalg.spsolve(matrix.tocsc(), source * cell_size**2)
    pressure = np.zeros(kind.size)
    pressure[fluid] = pressure_fluid
    pressure = pressure.reshape(dims)
    kind = kind.reshape(dims)

    displacement = np.zeros((count, 3))
    for axis in range(3):
        # Face between cells m - 1 and m along `axis`: u = -(p_m - p_{m-1}) / h, zero at solid faces.
        shape = list(dims)
        shape[axis] += 1
        faces = np.zeros(shape)
        upper = [slice(None)] * 3
        lower = [slice(None)] * 3
        inner = [slice(None)] * 3
        upper[axis], lower[axis], inner[axis] = slice(1, None), slice(None, -1), slice(1, -1)
        flux = -(pressure[tuple(upper)] - pressure[tuple(lower)]) / cell_size
        blocked = (kind[tuple(upper)] == SOLID) | (kind[tuple(lower)] == SOLID)
        faces[tuple(inner)] = np.where(blocked, 0.0, flux)
        _face_displacement(positions, faces, axis, origin, cell_size, displacement)
    return displacement
