"""Static boundaries as particles with Akinci et al. (2012) volumes.

Akinci volume of boundary sample b: Psi_b = 1 / sum_k W(x_b - x_k), k over all boundary
samples including b, so densely sampled patches do not over-count. Boundaries are one
layer of samples spaced ``spacing_factor * r`` (default ``DEFAULT_SPACING_FACTOR``, the
schema's ``simulation.boundary_spacing``).

- ``terrain_boundary``: the height field, sampled only in the channel band plus a margin
  (where water can reach), with extra samples on steep banks so the surface spacing stays
  close to the target spacing.
- ``river_walls``: an inlet plate behind the emitter and the domain's side/upstream walls
  where the band reaches them.
- ``box_walls``: the faces of an axis-aligned box (the validation tanks).
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from riverstudy.sph.kernels import cubic_kernel, support_radius_of
from riverstudy.sph.neighbors import cell_span, grid_for_points, sort_into_cells

DEFAULT_SPACING_FACTOR = 1.5  # boundary sample spacing in particle radii
MAX_BANK_SUBDIVISION = 8
# A cell is split along an axis only where the surface across it is more than this many
# spacings long. Splitting at any slope at all (the rule before) split every cell of the
# gently sloping plain and bed in two or four: three times the samples the spacing asks for,
# which every density sum of the solver and the correction paid for. Akinci volumes make a
# surface spacing up to 1.25 x 1.5 r = 1.9 r (still under the 2 r of the fluid) count right.
MAX_SURFACE_STRETCH = 1.25


@njit(cache=True, parallel=True, fastmath=True)
def _inverse_kernel_sums(positions, cell_start, origin, cell_size, dims, support_radius):
    # positions in the order of the grid's cells (cell_start indexes them directly).
    n = positions.shape[0]
    volumes = np.empty(n)
    self_term = cubic_kernel(0.0, support_radius)
    for i in prange(n):
        xi = positions[i, 0]
        yi = positions[i, 1]
        zi = positions[i, 2]
        x0, x1 = cell_span(xi, origin[0], cell_size, dims[0])
        y0, y1 = cell_span(yi, origin[1], cell_size, dims[1])
        z0, z1 = cell_span(zi, origin[2], cell_size, dims[2])
        total = self_term
        for z in range(z0, z1):
            for y in range(y0, y1):
                row = (z * dims[1] + y) * dims[0]
                for k in range(cell_start[row + x0], cell_start[row + x1]):
                    if k == i:
                        continue
                    dx = xi - positions[k, 0]
                    dy = yi - positions[k, 1]
                    dz = zi - positions[k, 2]
                    total += cubic_kernel(np.sqrt(dx * dx + dy * dy + dz * dz), support_radius)
        volumes[i] = 1.0 / total
    return volumes


def akinci_volumes(positions: np.ndarray, particle_radius: float) -> np.ndarray:
    """Akinci volumes Psi_b (M,) of boundary samples (M, 3), all treated as one boundary."""
    positions = np.ascontiguousarray(positions, dtype=np.float64).reshape(-1, 3)
    if len(positions) == 0:
        return np.zeros(0)
    support = support_radius_of(particle_radius)
    grid = grid_for_points(positions, cell_size=support)
    cell_start, order = sort_into_cells(positions, grid)
    # One pass over the samples in cell order, summing over the 27 cells around each: the
    # sums are needed once, so neighbour lists would cost their build for nothing (2x slower).
    volumes = np.empty(len(positions))
    volumes[order] = _inverse_kernel_sums(np.ascontiguousarray(positions[order]), cell_start, grid.origin,
                                          grid.cell_size, grid.dims, support)
    return volumes


def _spacing(particle_radius: float, spacing_factor: float | None) -> float:
    factor = DEFAULT_SPACING_FACTOR if spacing_factor is None else float(spacing_factor)
    if factor <= 0:
        raise ValueError(f"boundary spacing factor must be > 0, got {factor}")
    return factor * float(particle_radius)


def terrain_samples(terrain, particle_radius: float, margin: float, spacing_factor: float | None = None) -> np.ndarray:
    """Surface samples (M, 3) of the height field in the channel band plus ``margin``."""
    spacing = _spacing(particle_radius, spacing_factor)
    (x0, x1), (y0, y1) = terrain.x_range, terrain.y_range
    nx = max(int(np.ceil((x1 - x0) / spacing)), 1)
    ny = max(int(np.ceil((y1 - y0) / spacing)), 1)
    step_x, step_y = (x1 - x0) / nx, (y1 - y0) / ny
    gx, gy = np.meshgrid(x0 + (np.arange(nx) + 0.5) * step_x, y0 + (np.arange(ny) + 0.5) * step_y)
    inside, nearest = terrain.band(gx, gy, margin)
    cx, cy = gx[inside], gy[inside]
    # The cell centre's nearest sample serves the four difference points of its gradient,
    # which only picks how finely the cell is split (the heights below search exactly).
    near = nearest[inside.ravel()]
    # Split cells on steep banks so samples along the surface stay about one spacing apart
    # (at most MAX_SURFACE_STRETCH spacings).
    hx, hy = terrain.gradient(cx, cy, near=near)
    kx = np.clip(np.ceil(np.sqrt(1.0 + hx**2) / MAX_SURFACE_STRETCH), 1, MAX_BANK_SUBDIVISION).astype(int)
    ky = np.clip(np.ceil(np.sqrt(1.0 + hy**2) / MAX_SURFACE_STRETCH), 1, MAX_BANK_SUBDIVISION).astype(int)
    xs, ys = [], []
    for sx, sy in sorted(set(zip(kx.tolist(), ky.tolist()))):
        pick = (kx == sx) & (ky == sy)
        ox = ((np.arange(sx) + 0.5) / sx - 0.5) * step_x
        oy = ((np.arange(sy) + 0.5) / sy - 0.5) * step_y
        offx, offy = np.meshgrid(ox, oy)
        xs.append((cx[pick][:, None] + offx.ravel()[None, :]).ravel())
        ys.append((cy[pick][:, None] + offy.ravel()[None, :]).ravel())
    if not xs:
        return np.zeros((0, 3))
    x = np.concatenate(xs)
    y = np.concatenate(ys)
    return np.column_stack([x, y, terrain.height(x, y)])


def terrain_boundary(terrain, particle_radius: float, margin: float,
                     spacing_factor: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Terrain boundary particles in the channel band + ``margin``: positions (M, 3), Akinci volumes (M,)."""
    positions = terrain_samples(terrain, particle_radius, margin, spacing_factor)
    return positions, akinci_volumes(positions, particle_radius)


def rectangle_samples(corner, u_edge, v_edge, spacing: float) -> np.ndarray:
    """Regular samples (M, 3) of the parallelogram corner + a u_edge + b v_edge, a, b in [0, 1]."""
    corner, u_edge, v_edge = (np.asarray(a, dtype=np.float64) for a in (corner, u_edge, v_edge))
    nu = max(int(np.ceil(np.linalg.norm(u_edge) / spacing)), 1) + 1
    nv = max(int(np.ceil(np.linalg.norm(v_edge) / spacing)), 1) + 1
    a, b = np.meshgrid(np.linspace(0.0, 1.0, nu), np.linspace(0.0, 1.0, nv))
    return corner + a.ravel()[:, None] * u_edge + b.ravel()[:, None] * v_edge


def box_walls(lower, upper, particle_radius: float, spacing_factor: float | None = None,
              closed_top: bool = False) -> np.ndarray:
    """Samples (M, 3) on the faces of the box [lower, upper] (floor, four sides, optional lid)."""
    spacing = _spacing(particle_radius, spacing_factor)
    lo = np.asarray(lower, dtype=np.float64)
    size = np.asarray(upper, dtype=np.float64) - lo
    ex, ey, ez = np.diag(size)
    faces = [
        (lo, ex, ey),  # floor
        (lo, ey, ez), (lo + ex, ey, ez),  # x walls
        (lo, ex, ez), (lo + ey, ex, ez),  # y walls
    ]
    if closed_top:
        faces.append((lo + ez, ex, ey))
    points = np.concatenate([rectangle_samples(c, u, v, spacing) for c, u, v in faces])
    # Edges and corners are shared by two or three faces: keep each sample once.
    return np.unique(np.round(points, 12), axis=0)


def river_walls(terrain, particle_radius: float, margin: float, top: float, inlet_s: float,
                spacing_factor: float | None = None) -> np.ndarray:
    """Vertical walls (M, 3) that keep river water in the domain, up to height ``top``.

    An inlet plate across the band at arc length ``inlet_s`` (just behind the emitter) stops
    water running upstream; the upstream and side faces of the domain get walls only where
    the channel band plus ``margin`` reaches them. The downstream end stays open (outlet).
    """
    spacing = _spacing(particle_radius, spacing_factor)
    walls = []
    # Inlet plate: a straight line across the channel at s = inlet_s, from below the bed to `top`.
    halfwidth = float(terrain.halfwidth(np.array([inlet_s]))[0]) + margin
    n = np.linspace(-halfwidth, halfwidth, max(int(np.ceil(2 * halfwidth / spacing)), 1) + 1)
    x, y = terrain.from_channel(np.full_like(n, inlet_s), n)
    walls.append(_vertical_columns(x, y, terrain.height(x, y) - spacing, top, spacing))
    # Domain faces x = x0 (upstream), y = y0 and y = y1 (sides), only within the band.
    (x0, x1), (y0, y1) = terrain.x_range, terrain.y_range
    along_y = np.linspace(y0, y1, max(int(np.ceil((y1 - y0) / spacing)), 1) + 1)
    along_x = np.linspace(x0, x1, max(int(np.ceil((x1 - x0) / spacing)), 1) + 1)
    for x, y in ((np.full_like(along_y, x0), along_y), (along_x, np.full_like(along_x, y0)),
                 (along_x, np.full_like(along_x, y1))):
        keep = terrain.band_mask(x, y, margin)
        if keep.any():
            walls.append(_vertical_columns(x[keep], y[keep], terrain.height(x[keep], y[keep]) - spacing, top, spacing))
    return np.concatenate(walls) if walls else np.zeros((0, 3))


def _vertical_columns(x: np.ndarray, y: np.ndarray, bottom: np.ndarray, top: float, spacing: float) -> np.ndarray:
    columns = []
    for xi, yi, zi in zip(x, y, bottom):
        z = np.arange(zi, top + 0.5 * spacing, spacing)
        columns.append(np.column_stack([np.full_like(z, xi), np.full_like(z, yi), z]))
    return np.concatenate(columns) if columns else np.zeros((0, 3))
