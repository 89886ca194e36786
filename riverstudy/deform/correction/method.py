"""Incompressibility correction of deformed particle positions (variants A+ and B+).

A unilateral (compression-only) position-based density projection on the particles, as in
Position Based Fluids (Macklin & Mueller 2013) without the tensile term:

- constraint per particle C_i = rho_i / rho_0 - 1, with exactly the SPH density of
  ``riverstudy.sph.density`` (cubic kernel, fluid volume V, Akinci terrain samples Psi_b);
- multiplier lambda_i = -max(C_i, 0) / (sum_k |grad_k C_i|^2 + epsilon): only compressed
  particles act (compressed by more than ``dead_band``, at most the tolerance), so
  free-surface particles (which read low densities) are never pulled inward and gaps are
  never closed;
- Jacobi update dx_i = omega (V sum_j (lambda_i + lambda_j) grad W_ij + lambda_i sum_b Psi_b grad W_ib):
  boundary samples add density but never move, so compressed water is pushed off the terrain;
- every move is capped at ``max_step`` particle spacings, then the terrain is a hard
  constraint z >= H(x, y) + clearance (bilinear lookup in the terrain's height-field grid
  inside the loop; exact ``terrain.height`` for the particles the grid cannot decide, at the end).
  Particles the method put below the floor move in the first update too, with the push the
  terrain samples around them give, and end on the floor.

Only what can have changed is computed again. An update moves the compressed particles and
their neighbours; afterwards only particles in the cells around a mover's old or new cell are
evaluated again (their neighbours are those within one support radius), and a particle's
terrain part only when it moved itself. Kernels search cells of one support radius directly:
with a few iterations per frame and most water never moving, neighbour lists would cost more
to build than they save (Verlet lists with a skin were measured 1.7x slower on the quick
study's method-B output). The loop stops when
the mean compression of the interior particles (fluid + boundary neighbours >=
``interior_min_neighbours``, the metric's definition) is at most ``tolerance`` and the
largest at most ``max_compression`` (a few particles that a method pushed deep into the
terrain would otherwise stay squeezed once the mean is fine), or after ``max_iterations``. The densities
and neighbour counts returned are those of the input and of the returned positions, equal to
``sph_density`` on them (tested), so callers need no extra density pass.

Optional global first stage (``grid_cell`` > 0): a pressure-Poisson projection on a grid
(``grid_projection``) removes the smooth part of a deep, uniform compression in one solve.
Measured: on method-B output of the quick study (thin river, 7 % mean compression) it saves
one of ~4 iterations and costs as much as it saves, with slightly more expansion, so it is
off by default; on deep channel water squeezed by 15 % it cuts the iterations from 21 to 11
and the time by about 2x (``benchmarks/correction_speed.py``). A Newton-type projection on the
particles (projected-Jacobi solve of J J^T lambda = -C per outer step) was also tried and
reached the same result at equal or higher cost than the plain iteration.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from riverstudy.config import default_config
from riverstudy.sph.kernels import cubic_kernel, cubic_kernel_gradient, fluid_volume_of, spacing_of, support_radius_of
from riverstudy.sph.neighbors import SortedPoints, cell_indices, cell_span, grid_for_points, sort_cells, sort_into_cells

log = logging.getLogger(__name__)

# The fluid grid spans the points' 0.1 % - 99.9 % quantiles (the rest is clamped into its
# border cells, exactly): a method's stray particles (method B on the bend-back terrain throws
# a few particles a metre off) made a 100x larger grid, and re-sorting it after every move
# took 20 % of the correction's time there.
GRID_OUTSIDE_FRACTION = 1e-3


@dataclass(frozen=True)
class CorrectionSettings:
    """The ``correction`` config section (lengths in particle spacings or radii, as named).

    No Python defaults: ``from_config`` reads the validated config, whose defaults are the schema's.
    """

    max_iterations: int
    tolerance: float  # mean interior compression to reach
    max_compression: float  # largest interior compression to reach
    max_step: float  # largest move per iteration, particle spacings
    relaxation: float  # Jacobi factor omega
    softness: float  # epsilon, in 1 / spacing^2
    terrain_clearance: float  # z >= H + clearance, particle radii
    grid_cell: float  # cell of the global grid stage in particle spacings; 0 = no grid stage
    grid_scale: float  # fraction of the grid stage's displacement applied
    interior_min_neighbours: int  # metrics.interior_min_neighbours
    dead_band: float  # compression rho/rho0 - 1 up to which a particle does not act (<= tolerance)
    late_band: float  # once the mean is met, the band in units of max_compression

    @classmethod
    def defaults(cls, **keys) -> "CorrectionSettings":
        """The config's ``correction`` (schema defaults), with ``keys`` overridden and validated."""
        return cls.from_config(default_config({"correction": keys}))

    @classmethod
    def from_config(cls, config: dict) -> "CorrectionSettings":
        section = config["correction"]
        tolerance = float(section["tolerance"] if section["tolerance"] is not None
                          else config["simulation"]["density_tolerance"])
        # validate_config keeps the band within the tolerance
        dead_band = tolerance if section["dead_band"] is None else float(section["dead_band"])
        return cls(
            max_iterations=int(section["max_iterations"]),
            tolerance=tolerance,
            max_compression=float(section["max_compression"]),
            max_step=float(section["max_step"]),
            relaxation=float(section["relaxation"]),
            softness=float(section["softness"]),
            terrain_clearance=float(section["terrain_clearance"]),
            grid_cell=float(section["grid_cell"]),
            grid_scale=float(section["grid_scale"]),
            interior_min_neighbours=int(config["metrics"]["interior_min_neighbours"]),
            dead_band=dead_band,
            late_band=float(section["late_band"]),
        )


@dataclass(frozen=True)
class CorrectionResult:
    positions: np.ndarray  # (N, 3) corrected
    relative_density: np.ndarray  # (N,) rho / rho_0 at the corrected positions
    neighbour_count: np.ndarray  # (N,) fluid + boundary neighbours within the support, corrected positions
    initial_relative_density: np.ndarray  # (N,) rho / rho_0 of the input
    initial_neighbour_count: np.ndarray  # (N,)
    iterations: int  # Jacobi position updates
    converged: bool  # the mean and the largest interior compression reached their tolerances
    # Mean interior compression of the input, after the grid stage (if any) and after each iteration.
    compression_history: np.ndarray
    pushed_out: np.ndarray  # (N,) bool: the input particle was below the floor z = H + clearance (now above)
    evaluations: float  # density evaluations per particle (1 for the input; moves add only those affected)


# ----------------------------------------------------------------------------- floor
@njit(cache=True, inline="always")
def _table_height(heights, origin_x, origin_y, spacing_x, spacing_y, x, y):
    # Bilinear in the table; outside it the border cells continue (exact check at the end).
    ny, nx = heights.shape
    u = (x - origin_x) / spacing_x
    v = (y - origin_y) / spacing_y
    i = int(np.floor(u))
    j = int(np.floor(v))
    i = min(max(i, 0), nx - 2)
    j = min(max(j, 0), ny - 2)
    fu = min(max(u - i, 0.0), 1.0)
    fv = min(max(v - j, 0.0), 1.0)
    bottom = heights[j, i] + fu * (heights[j, i + 1] - heights[j, i])
    top = heights[j + 1, i] + fu * (heights[j + 1, i + 1] - heights[j + 1, i])
    return bottom + fv * (top - bottom)


@njit(cache=True)
def _table_heights(heights, origin_x, origin_y, spacing_x, spacing_y, xy):
    out = np.empty(xy.shape[0])
    for k in range(xy.shape[0]):
        out[k] = _table_height(heights, origin_x, origin_y, spacing_x, spacing_y, xy[k, 0], xy[k, 1])
    return out


@njit(cache=True)
def _cell_values(values, origin_x, origin_y, spacing_x, spacing_y, xy):
    # Value of the table cell holding each point (border cells continue outwards).
    out = np.empty(xy.shape[0])
    rows, columns = values.shape
    for k in range(xy.shape[0]):
        i = min(max(int(np.floor((xy[k, 0] - origin_x) / spacing_x)), 0), columns - 1)
        j = min(max(int(np.floor((xy[k, 1] - origin_y) / spacing_y)), 0), rows - 1)
        out[k] = values[j, i]
    return out


BILINEAR_ERROR_SAFETY = 3.0  # curvature varies within a cell; measured errors stay below 0.6 of the bound


def _bilinear_error_bound(heights: np.ndarray) -> np.ndarray:
    """Per table cell, a bound on |bilinear interpolant - function| (ny - 1, nx - 1).

    Bilinear interpolation reproduces a + b x + c y + d x y exactly, so its error is at most
    (h^2 / 8)(max |H_xx| + max |H_yy|) over the cell; h^2 H_xx is estimated by the grid's second
    differences at the cell's corners.
    """
    padded = np.pad(heights, 1, mode="edge")
    second_x = np.abs(padded[1:-1, 2:] - 2.0 * padded[1:-1, 1:-1] + padded[1:-1, :-2])
    second_y = np.abs(padded[2:, 1:-1] - 2.0 * padded[1:-1, 1:-1] + padded[:-2, 1:-1])
    # The padded border repeats the edge, which halves edge second differences: use the
    # neighbouring interior value there instead.
    if heights.shape[1] > 2:
        second_x[:, 0], second_x[:, -1] = second_x[:, 1], second_x[:, -2]
    if heights.shape[0] > 2:
        second_y[0, :], second_y[-1, :] = second_y[1, :], second_y[-2, :]
    corner_x = np.maximum.reduce([second_x[:-1, :-1], second_x[:-1, 1:], second_x[1:, :-1], second_x[1:, 1:]])
    corner_y = np.maximum.reduce([second_y[:-1, :-1], second_y[:-1, 1:], second_y[1:, :-1], second_y[1:, 1:]])
    scale = np.abs(heights).max(initial=1.0)
    return BILINEAR_ERROR_SAFETY * (corner_x + corner_y) / 8.0 + 1e-12 * scale


class TerrainFloor:
    """The hard lower bound z >= H(x, y) + clearance of one terrain, with a fast lookup table.

    The table is the terrain's height-field grid (``terrain.grid()``, or the same grid read
    from the terrain file and passed as ``grid=(xs, ys, heights)``, which costs nothing):
    bilinear lookups in it drive the iteration, and ``below`` finds the particles under
    the exact ``terrain.height`` (evaluated only where the table cannot decide). ``terrain=None`` means no floor.
    """

    def __init__(self, terrain, clearance: float, grid: tuple | None = None):
        self.terrain = terrain
        self.clearance = float(clearance)
        if terrain is None:
            # Far below anything, but finite: the bilinear lookup of -inf would give NaN.
            self.heights, self.origin, self.spacing = np.full((2, 2), -1e300), (0.0, 0.0), (1.0, 1.0)
            self.cell_error = np.zeros((1, 1))
            return
        xs, ys, heights = terrain.grid() if grid is None else grid
        xs, ys = np.asarray(xs, dtype=np.float64), np.asarray(ys, dtype=np.float64)
        heights = np.asarray(heights, dtype=np.float64)
        if heights.shape != (len(ys), len(xs)) or len(xs) < 2 or len(ys) < 2:
            raise ValueError(f"terrain grid heights {heights.shape} do not match ({len(ys)}, {len(xs)}) y/x samples "
                             "(at least 2 each)")
        spacing = (xs[1] - xs[0], ys[1] - ys[0])
        if min(spacing) <= 0 or not (np.allclose(np.diff(xs), spacing[0]) and np.allclose(np.diff(ys), spacing[1])):
            raise ValueError("terrain grid must be regular and increasing along x and y")
        self.heights = np.ascontiguousarray(heights + self.clearance)
        self.origin = (float(xs[0]), float(ys[0]))
        self.spacing = (float(spacing[0]), float(spacing[1]))

        self.cell_error = _bilinear_error_bound(heights)

    @property
    def table(self) -> tuple:
        """(heights, origin_x, origin_y, spacing_x, spacing_y) for the kernels."""
        return self.heights, self.origin[0], self.origin[1], self.spacing[0], self.spacing[1]

    def table_floor(self, positions: np.ndarray) -> np.ndarray:
        return _table_heights(*self.table, np.ascontiguousarray(positions[:, :2]))

    def table_error(self, positions: np.ndarray) -> np.ndarray:
        """Bound on |table floor - exact floor| at the particles' (x, y)."""
        return _cell_values(self.cell_error, *self.origin, *self.spacing, np.ascontiguousarray(positions[:, :2]))

    def terrain_height(self, xy: np.ndarray) -> np.ndarray:
        """Table terrain height (without the clearance) at points xy (N, 2)."""
        points = np.column_stack([xy, np.zeros(len(xy))])
        return self.table_floor(points) - self.clearance

    def exact_floor(self, positions: np.ndarray) -> np.ndarray:
        if self.terrain is None or len(positions) == 0:
            return np.full(len(positions), -np.inf)
        return self.terrain.height(positions[:, 0], positions[:, 1]) + self.clearance

    def below(self, positions: np.ndarray, floors: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
        """Indices of the particles below the exact floor, and (``floors``) the exact floor there.

        The exact height is evaluated only where the table cannot decide: within the table's
        error bound of the table floor (on curved banks; on planar patches the table is exact),
        and, if ``floors`` are asked for, at the particles found below it.
        """
        if self.terrain is None or len(positions) == 0:
            return np.zeros(0, dtype=np.int64), (np.zeros(0) if floors else None)
        z = positions[:, 2]
        table = self.table_floor(positions)
        error = self.table_error(positions)
        # A method can put many particles deep into the terrain (method B on the bend-back
        # terrain: nine in ten of those below the table's reach): they need no exact height
        # to be known below it.
        certain = z < table - error
        undecided = np.flatnonzero(~certain & (z < table + error))
        floor = np.empty(len(positions))
        floor[undecided] = self.exact_floor(positions[undecided])
        below = certain.copy()
        below[undecided] = z[undecided] < floor[undecided]
        if not floors:
            return np.flatnonzero(below), None
        floor[certain] = self.exact_floor(positions[certain])
        indices = np.flatnonzero(below)
        return indices, floor[indices]


# ----------------------------------------------------------------------------- kernels
# Every kernel searches cells of one support radius directly (no neighbour lists): the
# iteration touches only the particles near compressed water, and a list build would cost
# as much as evaluating all of them. Fluid and boundary samples are both stored in the order
# of their grid's cells, one array per coordinate: a cell's points are a contiguous range
# that ``cell_start`` indexes, and the inner loops over them vectorise (a density sweep ran
# 1.3x faster than through an index array into (N, 3) positions).
@njit(cache=True, inline="always")
def _boundary_sums(xi, yi, zi, bx, by, bz, boundary_start, origin, cell_size, dims, boundary_volumes, support_radius):
    # Akinci boundary density and neighbour count of a point.
    support_squared = support_radius * support_radius
    density = 0.0
    count = 0
    x0, x1 = cell_span(xi, origin[0], cell_size, dims[0])
    y0, y1 = cell_span(yi, origin[1], cell_size, dims[1])
    z0, z1 = cell_span(zi, origin[2], cell_size, dims[2])
    for layer in range(z0, z1):
        for column in range(y0, y1):
            row = (layer * dims[1] + column) * dims[0]
            for b in range(boundary_start[row + x0], boundary_start[row + x1]):
                rx = xi - bx[b]
                ry = yi - by[b]
                rz = zi - bz[b]
                squared = rx * rx + ry * ry + rz * rz
                # Branch-free: beyond the support the kernel is exactly 0 (adding it changes
                # nothing), and whether a candidate is a neighbour is unpredictable (about 30 %).
                count += squared < support_squared
                density += boundary_volumes[b] * cubic_kernel(np.sqrt(squared), support_radius)
    return density, count


@njit(cache=True, parallel=True, fastmath=True)
def _evaluate(selected, px, py, pz, cell_start, origin, cell_size, dims, bx, by, bz, boundary_start, boundary_origin,
              boundary_cell, boundary_dims, boundary_volumes, fluid_volume, support_radius, epsilon, dead_band,
              boundary_stale, boundary_density, boundary_count, relative_density, neighbour_count, multipliers,
              boundary_gradient):
    # Density, neighbour count and multiplier of the ``selected`` particles; the boundary part
    # depends on the particle's own position only and is recomputed where ``boundary_stale``.
    support_squared = support_radius * support_radius
    for s in prange(selected.shape[0]):
        i = selected[s]
        xi = px[i]
        yi = py[i]
        zi = pz[i]
        if boundary_stale[i]:
            boundary_density[i], boundary_count[i] = _boundary_sums(
                xi, yi, zi, bx, by, bz, boundary_start, boundary_origin, boundary_cell, boundary_dims,
                boundary_volumes, support_radius)
        x0, x1 = cell_span(xi, origin[0], cell_size, dims[0])
        y0, y1 = cell_span(yi, origin[1], cell_size, dims[1])
        z0, z1 = cell_span(zi, origin[2], cell_size, dims[2])
        fluid = 0.0  # includes the particle's own W(0)
        count = 0  # and counts it
        for layer in range(z0, z1):
            for column in range(y0, y1):
                row = (layer * dims[1] + column) * dims[0]
                for j in range(cell_start[row + x0], cell_start[row + x1]):
                    rx = xi - px[j]
                    ry = yi - py[j]
                    rz = zi - pz[j]
                    squared = rx * rx + ry * ry + rz * rz
                    count += squared < support_squared  # branch-free, as in _boundary_sums
                    fluid += cubic_kernel(np.sqrt(squared), support_radius)
        density = fluid_volume * fluid + boundary_density[i]
        relative_density[i] = density
        neighbour_count[i] = count - 1 + boundary_count[i]
        violation = density - 1.0
        multipliers[i] = 0.0
        if violation <= dead_band:
            continue  # only compressed particles act; most are not, and need no gradients
        gix = 0.0
        giy = 0.0
        giz = 0.0
        others = 0.0  # sum over moving neighbours j of |grad_j C_i|^2 / V^2
        for layer in range(z0, z1):
            for column in range(y0, y1):
                row = (layer * dims[1] + column) * dims[0]
                for j in range(cell_start[row + x0], cell_start[row + x1]):
                    rx = xi - px[j]
                    ry = yi - py[j]
                    rz = zi - pz[j]
                    if rx * rx + ry * ry + rz * rz >= support_squared:
                        continue  # most candidates of the 27 cells lie beyond the support
                    gx, gy, gz = cubic_kernel_gradient(rx, ry, rz, support_radius)  # 0 for j = i
                    gix += fluid_volume * gx
                    giy += fluid_volume * gy
                    giz += fluid_volume * gz
                    others += gx * gx + gy * gy + gz * gz
        # The terrain's part of grad_i C_i; the update pushes particle i along it too (_project).
        bgx = 0.0
        bgy = 0.0
        bgz = 0.0
        bx0, bx1 = cell_span(xi, boundary_origin[0], boundary_cell, boundary_dims[0])
        by0, by1 = cell_span(yi, boundary_origin[1], boundary_cell, boundary_dims[1])
        bz0, bz1 = cell_span(zi, boundary_origin[2], boundary_cell, boundary_dims[2])
        for layer in range(bz0, bz1):
            for column in range(by0, by1):
                row = (layer * boundary_dims[1] + column) * boundary_dims[0]
                for b in range(boundary_start[row + bx0], boundary_start[row + bx1]):
                    rx = xi - bx[b]
                    ry = yi - by[b]
                    rz = zi - bz[b]
                    if rx * rx + ry * ry + rz * rz >= support_squared:
                        continue
                    gx, gy, gz = cubic_kernel_gradient(rx, ry, rz, support_radius)
                    bgx += boundary_volumes[b] * gx
                    bgy += boundary_volumes[b] * gy
                    bgz += boundary_volumes[b] * gz
        boundary_gradient[i, 0] = bgx
        boundary_gradient[i, 1] = bgy
        boundary_gradient[i, 2] = bgz
        gix += bgx
        giy += bgy
        giz += bgz
        stiffness = gix * gix + giy * giy + giz * giz + fluid_volume * fluid_volume * others + epsilon
        # No gradient (a particle on top of all its neighbours, coincident): no direction to move
        # it in, so it stays (reported as unconverged) rather than getting an infinite multiplier.
        if stiffness > 0.0:
            multipliers[i] = -violation / stiffness


@njit(cache=True, parallel=True)
def _mark_near(centres, px, py, pz, cell_start, origin, cell_size, dims, radius, flags):
    # flags[j] = True for every particle j within ``radius`` (at most the cell size) of a centre,
    # itself included. Every write stores the same value, so the result does not depend on the
    # threads' interleaving.
    radius_squared = radius * radius
    for c in prange(centres.shape[0]):
        i = centres[c]
        xi = px[i]
        yi = py[i]
        zi = pz[i]
        x0, x1 = cell_span(xi, origin[0], cell_size, dims[0])
        y0, y1 = cell_span(yi, origin[1], cell_size, dims[1])
        z0, z1 = cell_span(zi, origin[2], cell_size, dims[2])
        for layer in range(z0, z1):
            for column in range(y0, y1):
                row = (layer * dims[1] + column) * dims[0]
                for j in range(cell_start[row + x0], cell_start[row + x1]):
                    rx = xi - px[j]
                    ry = yi - py[j]
                    rz = zi - pz[j]
                    if rx * rx + ry * ry + rz * rz < radius_squared:
                        flags[j] = True


@njit(cache=True)
def _mark_cells(particles, cells, dims, flags):
    # flags[c] = True for the cell of each particle and its 26 neighbours: every particle within
    # one support radius of those particles lies in them.
    layer_size = dims[0] * dims[1]
    for p in range(particles.shape[0]):
        cell = cells[particles[p]]
        cz = cell // layer_size
        cy = (cell - cz * layer_size) // dims[0]
        cx = cell - cz * layer_size - cy * dims[0]
        for layer in range(max(cz - 1, 0), min(cz + 2, dims[2])):
            for column in range(max(cy - 1, 0), min(cy + 2, dims[1])):
                row = (layer * dims[1] + column) * dims[0]
                for x in range(max(cx - 1, 0), min(cx + 2, dims[0])):
                    flags[row + x] = True


@njit(cache=True, parallel=True, fastmath=True)
def _project(selected, px, py, pz, cell_start, origin, cell_size, dims, boundary_gradient, multipliers, fluid_volume,
             support_radius, relaxation, max_step, floor_heights, floor_x, floor_y, floor_dx, floor_dy, out_x, out_y,
             out_z):
    # Jacobi: reads px, py, pz, writes the ``selected`` particles of out_* (the rest is a copy).
    support_squared = support_radius * support_radius
    for s in prange(selected.shape[0]):
        i = selected[s]
        xi = px[i]
        yi = py[i]
        zi = pz[i]
        own = multipliers[i]
        dx = 0.0
        dy = 0.0
        dz = 0.0
        x0, x1 = cell_span(xi, origin[0], cell_size, dims[0])
        y0, y1 = cell_span(yi, origin[1], cell_size, dims[1])
        z0, z1 = cell_span(zi, origin[2], cell_size, dims[2])
        for layer in range(z0, z1):
            for column in range(y0, y1):
                row = (layer * dims[1] + column) * dims[0]
                for j in range(cell_start[row + x0], cell_start[row + x1]):
                    weight = own + multipliers[j]
                    if weight == 0.0:
                        continue
                    rx = xi - px[j]
                    ry = yi - py[j]
                    rz = zi - pz[j]
                    if rx * rx + ry * ry + rz * rz >= support_squared:
                        continue
                    gx, gy, gz = cubic_kernel_gradient(rx, ry, rz, support_radius)  # 0 for j = i
                    dx += weight * gx
                    dy += weight * gy
                    dz += weight * gz
        dx *= fluid_volume
        dy *= fluid_volume
        dz *= fluid_volume
        if own != 0.0:  # its terrain gradient, from the evaluation that gave it its multiplier
            dx += own * boundary_gradient[i, 0]
            dy += own * boundary_gradient[i, 1]
            dz += own * boundary_gradient[i, 2]
        dx *= relaxation
        dy *= relaxation
        dz *= relaxation
        length = np.sqrt(dx * dx + dy * dy + dz * dz)
        if length > max_step:
            scale = max_step / length
            dx *= scale
            dy *= scale
            dz *= scale
        x = xi + dx
        y = yi + dy
        z = zi + dz
        floor = _table_height(floor_heights, floor_x, floor_y, floor_dx, floor_dy, x, y)
        if z < floor:
            z = floor
        out_x[i] = x
        out_y[i] = y
        out_z[i] = z


@njit(cache=True)
def _moved_flags(px, py, pz, previous_x, previous_y, previous_z):
    n = px.shape[0]
    moved = np.empty(n, dtype=np.bool_)
    for i in range(n):
        moved[i] = px[i] != previous_x[i] or py[i] != previous_y[i] or pz[i] != previous_z[i]
    return moved


# ------------------------------------------------------------------------- helpers
@dataclass(frozen=True)
class BoundaryIndex:
    """Terrain samples and their Akinci volumes, sorted into cells once for every frame and iteration.

    The samples are stored in cell order, one array per coordinate (``columns``), so a search
    reads a cell's samples contiguously. Fluid outside the samples' grid is clamped into its
    border cells, which keeps the search exact (``sph.neighbors``).
    """

    samples: SortedPoints
    volumes: np.ndarray  # (M,) Akinci volumes Psi_b, in the order of ``positions``
    columns: tuple[np.ndarray, np.ndarray, np.ndarray]  # x, y, z of ``positions``, each contiguous

    @classmethod
    def build(cls, positions: np.ndarray, volumes: np.ndarray, search_radius: float) -> "BoundaryIndex":
        positions = np.ascontiguousarray(positions, dtype=np.float64).reshape(-1, 3)
        volumes = np.ascontiguousarray(volumes, dtype=np.float64).ravel()
        if len(positions) != len(volumes):
            raise ValueError(f"{len(positions)} boundary positions but {len(volumes)} volumes")
        grid = grid_for_points(positions, cell_size=search_radius)
        _, order = sort_into_cells(positions, grid)
        ordered = np.ascontiguousarray(positions[order])
        return cls(SortedPoints.sort(ordered, grid), np.ascontiguousarray(volumes[order]),
                   tuple(np.ascontiguousarray(ordered[:, axis]) for axis in range(3)))

    @property
    def positions(self) -> np.ndarray:
        return self.samples.positions

    @property
    def search_radius(self) -> float:
        return self.samples.grid.cell_size


@njit(cache=True)
def interior_compression(relative_density, neighbour_count, min_neighbours):
    """Mean and max of max(rho/rho0 - 1, 0) over particles with at least ``min_neighbours`` neighbours (0 if none)."""
    # One pass: run after every evaluation, where numpy's masks and reductions cost more than the sweep.
    total = 0.0
    largest = 0.0
    interior = 0
    for i in range(relative_density.shape[0]):
        if neighbour_count[i] >= min_neighbours:
            compression = max(relative_density[i] - 1.0, 0.0)
            total += compression
            largest = max(largest, compression)
            interior += 1
    return (total / interior if interior else 0.0), largest


# ----------------------------------------------------------------------------- API
def correct_positions(positions: np.ndarray, particle_radius: float, settings: CorrectionSettings,
                      boundary_positions: np.ndarray | None = None, boundary_volumes: np.ndarray | None = None,
                      floor: TerrainFloor | None = None, boundary: BoundaryIndex | None = None) -> CorrectionResult:
    """Move ``positions`` (N, 3) until no interior particle is denser than rest, keeping them above the floor.

    ``boundary_positions`` (M, 3) / ``boundary_volumes`` (M,) are Akinci samples of the terrain
    (``riverstudy.sph.boundary.terrain_boundary``) and ``floor`` its ``TerrainFloor``; omit
    them for fluid in free space. Callers correcting many frames on one terrain pass the
    samples once indexed instead (``boundary=BoundaryIndex.build(...)`` with the support
    radius). The input array is not modified; every returned per-particle array is in input
    order. Deterministic for any number of threads (every sum runs over neighbours in a
    fixed order).
    """
    positions = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    if not np.isfinite(positions).all():
        raise ValueError("positions contain NaN or inf")
    support = support_radius_of(particle_radius)
    if boundary is None:
        if boundary_positions is None:
            boundary_positions, boundary_volumes = np.zeros((0, 3)), np.zeros(0)
        boundary = BoundaryIndex.build(boundary_positions, boundary_volumes, support)
    elif abs(boundary.search_radius - support) > 1e-12 * support:
        raise ValueError(f"boundary index built for search radius {boundary.search_radius}, "
                         f"the correction needs the support radius {support}")
    floor = floor or TerrainFloor(None, 0.0)
    if len(positions) == 0:
        empty, none = np.zeros(0), np.zeros(0, dtype=np.int64)
        return CorrectionResult(np.zeros((0, 3)), empty, none, empty, none, 0, True, np.zeros(1),
                                np.zeros(0, dtype=bool), 0.0)
    grid = grid_for_points(positions, cell_size=support, outside_fraction=GRID_OUTSIDE_FRACTION)
    return _Iteration(positions, particle_radius, settings, boundary, floor, grid).run()


class _Iteration:
    """The state of one correction: positions, their cells, densities and multipliers.

    Every per-particle array is kept in the order of the particles' cells (slot k holds input
    particle ``index[k]``) and re-sorted when a move takes a particle into another cell. After
    any move only the particles whose density can have changed are evaluated again: those in
    the cells around a mover's cell before and after the move (cells are one support radius
    wide), and a particle's terrain part only if it moved itself.
    """

    # Per-particle state, permuted together whenever the cell order changes.
    SLOTTED = ("px", "py", "pz", "index", "relative", "counts", "multipliers", "boundary_density", "boundary_count",
               "boundary_gradient", "ever_moved")

    def __init__(self, positions, particle_radius, settings, boundary, floor, grid):
        n = len(positions)
        self.settings = settings
        self.floor = floor
        self.grid = grid
        self.spacing = spacing_of(particle_radius)
        self.support = support_radius_of(particle_radius)
        self.max_step = settings.max_step * self.spacing
        self.fluid_volume = fluid_volume_of(particle_radius)
        self.epsilon = settings.softness / self.spacing**2
        samples = boundary.samples
        self.boundary = (*boundary.columns, samples.cell_start, samples.grid.origin, samples.grid.cell_size,
                         samples.grid.dims, boundary.volumes)
        cells = cell_indices(positions, grid)
        self.cell_start, self.index = sort_cells(cells, grid)
        self.cells = cells[self.index]
        self.px, self.py, self.pz = (np.ascontiguousarray(positions[self.index, axis]) for axis in range(3))
        self.scratch = tuple(np.empty(n) for _ in range(3))
        self.relative = np.empty(n)
        self.counts = np.empty(n, dtype=np.int64)
        self.multipliers = np.zeros(n)
        self.boundary_density = np.empty(n)
        self.boundary_count = np.empty(n, dtype=np.int64)
        self.boundary_gradient = np.empty((n, 3))  # sum_b Psi_b grad W_ib, where the multiplier is not 0
        self.ever_moved = np.zeros(n, dtype=np.bool_)
        self.evaluated = 0  # particle evaluations
        self.largest = 0.0
        self.band = settings.dead_band  # compression up to which a particle does not act, now

    # --------------------------------------------------------------- pieces
    @property
    def positions(self) -> np.ndarray:
        """(N, 3) positions in slot order."""
        return np.column_stack([self.px, self.py, self.pz])

    def in_input_order(self, values: np.ndarray) -> np.ndarray:
        out = np.empty_like(values)
        out[self.index] = values
        return out

    @property
    def _cells(self) -> tuple:
        return self.cell_start, self.grid.origin, self.grid.cell_size, self.grid.dims

    def _resort(self) -> np.ndarray | None:
        """Bring the slots back into cell order after a move; the permutation applied (None: none needed)."""
        cells = cell_indices(self.positions, self.grid)
        if np.array_equal(cells, self.cells):
            return None
        self.cell_start, order = sort_cells(cells, self.grid)
        self.cells = cells[order]
        for name in self.SLOTTED:
            setattr(self, name, getattr(self, name)[order])
        return order

    def _evaluate(self, selected: np.ndarray, stale: np.ndarray) -> float:
        """Evaluate the ``selected`` slots (boundary part where ``stale``); the mean interior compression."""
        _evaluate(selected, self.px, self.py, self.pz, *self._cells, *self.boundary, self.fluid_volume, self.support,
                  self.epsilon, self.band, stale, self.boundary_density, self.boundary_count, self.relative, self.counts,
                  self.multipliers, self.boundary_gradient)
        self.evaluated += len(selected)
        mean, self.largest = interior_compression(self.relative, self.counts, self.settings.interior_min_neighbours)
        return mean

    def _evaluate_all(self) -> float:
        n = len(self.px)
        return self._evaluate(np.arange(n), np.ones(n, dtype=np.bool_))

    def _near(self, centres: np.ndarray) -> np.ndarray:
        """Flags of the slots within the support radius of the ``centres``."""
        flags = np.zeros(len(self.px), dtype=np.bool_)
        _mark_near(centres, self.px, self.py, self.pz, *self._cells, self.support, flags)
        return flags

    def _moved(self, previous: tuple) -> float:
        """Re-sort, then evaluate again every particle a move since ``previous`` (x, y, z in the
        current slot order) can have changed."""
        moved = _moved_flags(self.px, self.py, self.pz, *previous)
        self.ever_moved |= moved
        # Densities change where a mover was within the support before the move or is after it:
        # in the cells around its old and new cell (a superset, found without distances).
        dirty_cells = np.zeros(self.grid.n_cells, dtype=np.bool_)
        _mark_cells(np.flatnonzero(moved), self.cells, self.grid.dims, dirty_cells)
        order = self._resort()
        if order is not None:
            moved = moved[order]
            _mark_cells(np.flatnonzero(moved), self.cells, self.grid.dims, dirty_cells)
        return self._evaluate(np.flatnonzero(dirty_cells[self.cells]), moved)

    def _lift(self, candidates: np.ndarray) -> tuple[int, float]:
        """Lift the ``candidates`` (slots) below the exact floor onto it: how many, and the mean compression after."""
        below, height = self.floor.below(self.positions[candidates])
        if not len(below):
            return 0, float("nan")
        previous = (self.px, self.py, self.pz.copy())
        self.pz[candidates[below]] = height
        return len(below), self._moved(previous)

    def _set_band(self, band: float) -> None:
        """Let only particles compressed by more than ``band`` act from now on."""
        previous, self.band = self.band, band
        if band > previous:
            self.multipliers[self.relative - 1.0 <= band] = 0.0
        elif band < previous:  # those between the bands need their multipliers now
            between = np.flatnonzero((self.relative - 1.0 > band) & (self.relative - 1.0 <= previous))
            self._evaluate(between, np.zeros(len(self.px), dtype=np.bool_))

    def _step(self, also: np.ndarray) -> float:
        """One Jacobi update of the particles that have a compressed neighbour (or are compressed)
        and of ``also`` (slots); every one of them ends above the table floor."""
        compressed = np.flatnonzero(self.multipliers != 0.0)
        flags = self._near(compressed)
        flags[also] = True
        movers = np.flatnonzero(flags)
        out = self.scratch
        for target, source in zip(out, (self.px, self.py, self.pz)):
            target[:] = source
        _project(movers, self.px, self.py, self.pz, *self._cells, self.boundary_gradient, self.multipliers,
                 self.fluid_volume, self.support, self.settings.relaxation, self.max_step, *self.floor.table, *out)
        previous = (self.px, self.py, self.pz)
        (self.px, self.py, self.pz), self.scratch = out, previous
        return self._moved(previous)

    def _grid_stage(self) -> float:
        # scipy.sparse: only when asked for
        from riverstudy.deform.correction.grid_projection import grid_displacement

        settings, floor = self.settings, self.floor
        solid = floor.terrain_height if floor.terrain is not None else None
        positions = self.positions
        moved = positions + settings.grid_scale * grid_displacement(
            positions, np.maximum(self.relative - 1.0, 0.0), settings.grid_cell * self.spacing, solid)
        moved[:, 2] = np.maximum(moved[:, 2], floor.table_floor(moved))
        self.px, self.py, self.pz = (np.ascontiguousarray(moved[:, axis]) for axis in range(3))
        self.ever_moved[:] = True
        self._resort()
        return self._evaluate_all()

    # --------------------------------------------------------------- run
    def run(self) -> CorrectionResult:
        n = len(self.px)
        settings = self.settings
        history = [self._evaluate_all()]
        initial_relative, initial_counts = self.in_input_order(self.relative), self.in_input_order(self.counts)
        # Particles the method put into the terrain move in the first update with the density
        # push they feel there (from the terrain samples around them) and end on the floor: that
        # undoes a squeeze better than lifting them straight up first (measured on a squeezed
        # block: Chamfer distance to the unsqueezed water 0.79 against 0.90 of the squeezed one).
        below = np.zeros(n, dtype=np.bool_)
        below[self.floor.below(self.positions, floors=False)[0]] = True
        self.ever_moved |= below
        pushed_out = self.in_input_order(below)

        def satisfied() -> bool:
            return history[-1] <= settings.tolerance and self.largest <= settings.max_compression

        if settings.grid_cell > 0 and not satisfied() and settings.max_iterations > 0:
            history.append(self._grid_stage())
        iterations = 0
        while True:
            if satisfied() or iterations >= settings.max_iterations:
                # The table floor is exact to its bilinear error: settle the particles it could
                # not decide on the terrain itself (only moved particles can have gone below
                # it), and go on if that compressed anything.
                lifted, mean = self._lift(np.flatnonzero(self.ever_moved))
                if not lifted:
                    break
                history[-1] = mean
                if satisfied() or iterations >= settings.max_iterations:
                    break
            # Once the mean is met, only the particles above the largest compression allowed need
            # to move; moving everyone above the dead band as well cost 3-10 % more evaluations
            # (quick study's B, A and ground-truth frames) for no gain in the criteria.
            self._set_band(settings.dead_band if history[-1] > settings.tolerance
                           else max(settings.dead_band, settings.late_band * settings.max_compression))
            first = np.flatnonzero(pushed_out[self.index]) if iterations == 0 else np.zeros(0, dtype=np.int64)
            history.append(self._step(first))
            iterations += 1
        log.debug("correction: %d iterations, %.2f evaluations per particle, mean interior compression %.3g -> %.3g",
                  iterations, self.evaluated / n, history[0], history[-1])
        return CorrectionResult(self.in_input_order(self.positions), self.in_input_order(self.relative),
                                self.in_input_order(self.counts), initial_relative, initial_counts, iterations,
                                satisfied(), np.asarray(history), pushed_out, self.evaluated / n)
