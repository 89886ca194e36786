"""Incompressibility correction of deformed particle positions (variants A+ and B+).

A unilateral (compression-only) position-based density projection on the particles, as in
Position Based Fluids (Macklin & Mueller 2013) without the tensile term:

- constraint per particle C_i = rho_i / rho_0 - 1, with exactly the SPH density of
  ``riverstudy.sph.density`` (cubic kernel, fluid volume V, Akinci terrain samples Psi_b);
- multiplier lambda_i = -max(C_i, 0) / (sum_k |grad_k C_i|^2 + epsilon): only compressed
  particles act, so free-surface particles (which read low densities) are never pulled
  inward and gaps are never closed;
- Jacobi update dx_i = omega (V sum_j (lambda_i + lambda_j) grad W_ij + lambda_i sum_b Psi_b grad W_ib):
  boundary samples add density but never move, so compressed water is pushed off the terrain;
- every move is capped at ``max_step`` particle spacings, then the terrain is a hard
  constraint z >= H(x, y) + clearance (bilinear lookup in the terrain's height-field grid
  inside the loop; exact ``terrain.height`` for the particles the grid cannot decide, at the end).

Neighbour lists are Verlet lists (support radius plus a skin), rebuilt only once a pair may
have closed the skin since the last build, so every kernel sum is exact. The loop stops when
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

from riverstudy.deform.grid_projection import grid_displacement
from riverstudy.sph.kernels import cubic_kernel, cubic_kernel_gradient, fluid_volume_of, support_radius_of
from riverstudy.sph.neighbors import NeighbourSearch, SortedPoints, grid_for_points, sort_into_cells

log = logging.getLogger(__name__)

SPACING_PER_RADIUS = 2.0


@dataclass(frozen=True)
class CorrectionSettings:
    """The ``correction`` config section (lengths in particle spacings or radii, as named)."""

    max_iterations: int
    tolerance: float  # mean interior compression to reach
    max_compression: float  # largest interior compression to reach
    max_step: float  # largest move per iteration, particle spacings
    relaxation: float  # Jacobi factor omega
    softness: float  # epsilon, in 1 / spacing^2
    neighbour_skin: float  # Verlet skin, particle spacings
    terrain_clearance: float  # z >= H + clearance, particle radii
    grid_cell: float  # cell of the global grid stage in particle spacings; 0 = no grid stage
    grid_scale: float  # fraction of the grid stage's displacement applied
    interior_min_neighbours: int  # metrics.interior_min_neighbours

    @classmethod
    def from_config(cls, config: dict) -> "CorrectionSettings":
        section = config["correction"]
        return cls(
            max_iterations=int(section["max_iterations"]),
            tolerance=float(section["tolerance"] if section["tolerance"] is not None
                            else config["simulation"]["density_tolerance"]),
            max_compression=float(section["max_compression"]),
            max_step=float(section["max_step"]),
            relaxation=float(section["relaxation"]),
            softness=float(section["softness"]),
            neighbour_skin=float(section["neighbour_skin"]),
            terrain_clearance=float(section["terrain_clearance"]),
            grid_cell=float(section["grid_cell"]),
            grid_scale=float(section["grid_scale"]),
            interior_min_neighbours=int(config["metrics"]["interior_min_neighbours"]),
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
    neighbour_builds: int  # fluid-fluid plus fluid-boundary list builds (2 for the first)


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


@njit(cache=True, parallel=True)
def _table_heights(heights, origin_x, origin_y, spacing_x, spacing_y, xy):
    out = np.empty(xy.shape[0])
    for k in prange(xy.shape[0]):
        out[k] = _table_height(heights, origin_x, origin_y, spacing_x, spacing_y, xy[k, 0], xy[k, 1])
    return out


@njit(cache=True, parallel=True)
def _cell_values(values, origin_x, origin_y, spacing_x, spacing_y, xy):
    # Value of the table cell holding each point (border cells continue outwards).
    out = np.empty(xy.shape[0])
    rows, columns = values.shape
    for k in prange(xy.shape[0]):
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
    bilinear lookups in it drive the iteration, and ``enforce_exact`` settles the particles
    near the table floor on the exact ``terrain.height``. ``terrain=None`` means no floor.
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
        if self.terrain is None:
            return np.full(len(positions), -np.inf)
        return self.terrain.height(positions[:, 0], positions[:, 1]) + self.clearance

    def below(self, positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Indices of the particles below the exact floor, and the exact floor there.

        The exact height is evaluated only where the table cannot decide: within the table's
        error bound of the table floor (on curved banks; on planar patches the table is exact).
        """
        if self.terrain is None or len(positions) == 0:
            return np.zeros(0, dtype=np.int64), np.zeros(0)
        z = positions[:, 2]
        table = self.table_floor(positions)
        error = self.table_error(positions)
        candidates = np.flatnonzero(z < table + error)
        floor = self.exact_floor(positions[candidates])
        below = z[candidates] < floor
        return candidates[below], floor[below]

    def enforce_exact(self, positions: np.ndarray) -> np.ndarray:
        """Lift particles below the exact floor onto it (in place); returns the indices lifted."""
        lifted, floor = self.below(positions)
        positions[lifted, 2] = floor
        return lifted


# ----------------------------------------------------------------------------- kernels
@njit(cache=True, parallel=True, fastmath=True)
def _density_and_multipliers(positions, fluid_offsets, fluid_indices, boundary_positions, boundary_offsets,
                             boundary_indices, boundary_volumes, fluid_volume, support_radius, epsilon,
                             relative_density, neighbour_count, multipliers):
    # Verlet lists reach support + skin; the support radius cuts here, strictly as in the search.
    n = positions.shape[0]
    self_term = fluid_volume * cubic_kernel(0.0, support_radius)
    for i in prange(n):
        xi = positions[i, 0]
        yi = positions[i, 1]
        zi = positions[i, 2]
        fluid = 0.0
        boundary = 0.0
        gix = 0.0
        giy = 0.0
        giz = 0.0
        others = 0.0  # sum over moving neighbours j of |grad_j C_i|^2 / V^2
        count = 0
        for k in range(fluid_offsets[i], fluid_offsets[i + 1]):
            j = fluid_indices[k]
            rx = xi - positions[j, 0]
            ry = yi - positions[j, 1]
            rz = zi - positions[j, 2]
            distance = np.sqrt(rx * rx + ry * ry + rz * rz)
            if distance >= support_radius:
                continue
            count += 1
            fluid += cubic_kernel(distance, support_radius)
            gx, gy, gz = cubic_kernel_gradient(rx, ry, rz, support_radius)
            gix += fluid_volume * gx
            giy += fluid_volume * gy
            giz += fluid_volume * gz
            others += gx * gx + gy * gy + gz * gz
        for k in range(boundary_offsets[i], boundary_offsets[i + 1]):
            b = boundary_indices[k]
            rx = xi - boundary_positions[b, 0]
            ry = yi - boundary_positions[b, 1]
            rz = zi - boundary_positions[b, 2]
            distance = np.sqrt(rx * rx + ry * ry + rz * rz)
            if distance >= support_radius:
                continue
            count += 1
            boundary += boundary_volumes[b] * cubic_kernel(distance, support_radius)
            gx, gy, gz = cubic_kernel_gradient(rx, ry, rz, support_radius)
            gix += boundary_volumes[b] * gx
            giy += boundary_volumes[b] * gy
            giz += boundary_volumes[b] * gz
        # Same summation order as sph.density.relative_density, so both agree to rounding.
        density = self_term + fluid_volume * fluid + boundary
        relative_density[i] = density
        neighbour_count[i] = count
        violation = density - 1.0
        stiffness = gix * gix + giy * giy + giz * giz + fluid_volume * fluid_volume * others + epsilon
        # No gradient (a particle on top of all its neighbours, coincident): no direction to move
        # it in, so it stays (reported as unconverged) rather than getting an infinite multiplier.
        if violation > 0.0 and stiffness > 0.0:
            multipliers[i] = -violation / stiffness
        else:
            multipliers[i] = 0.0


@njit(cache=True, parallel=True, fastmath=True)
def _projected_positions(positions, fluid_offsets, fluid_indices, boundary_positions, boundary_offsets,
                         boundary_indices, boundary_volumes, multipliers, fluid_volume, support_radius,
                         relaxation, max_step, floor_heights, floor_x, floor_y, floor_dx, floor_dy, out):
    # Jacobi: reads `positions`, writes `out`.
    n = positions.shape[0]
    for i in prange(n):
        xi = positions[i, 0]
        yi = positions[i, 1]
        zi = positions[i, 2]
        own = multipliers[i]
        dx = 0.0
        dy = 0.0
        dz = 0.0
        for k in range(fluid_offsets[i], fluid_offsets[i + 1]):
            j = fluid_indices[k]
            weight = own + multipliers[j]
            if weight == 0.0:
                continue
            gx, gy, gz = cubic_kernel_gradient(xi - positions[j, 0], yi - positions[j, 1], zi - positions[j, 2],
                                               support_radius)
            dx += weight * gx
            dy += weight * gy
            dz += weight * gz
        dx *= fluid_volume
        dy *= fluid_volume
        dz *= fluid_volume
        if own != 0.0:
            for k in range(boundary_offsets[i], boundary_offsets[i + 1]):
                b = boundary_indices[k]
                gx, gy, gz = cubic_kernel_gradient(xi - boundary_positions[b, 0], yi - boundary_positions[b, 1],
                                                   zi - boundary_positions[b, 2], support_radius)
                weight = own * boundary_volumes[b]
                dx += weight * gx
                dy += weight * gy
                dz += weight * gz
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
        out[i, 0] = x
        out[i, 1] = y
        out[i, 2] = z


@njit(cache=True, parallel=True)
def _two_largest_moves(positions, anchor):
    n = positions.shape[0]
    squared = np.empty(n)
    for i in prange(n):
        dx = positions[i, 0] - anchor[i, 0]
        dy = positions[i, 1] - anchor[i, 1]
        dz = positions[i, 2] - anchor[i, 2]
        squared[i] = dx * dx + dy * dy + dz * dz
    first = 0.0
    second = 0.0
    for i in range(n):
        if squared[i] > first:
            second = first
            first = squared[i]
        elif squared[i] > second:
            second = squared[i]
    return np.sqrt(first), np.sqrt(second)


# ------------------------------------------------------------------------- helpers
@dataclass(frozen=True)
class BoundaryIndex:
    """Terrain samples and their Akinci volumes, sorted into cells once for every frame and iteration.

    Fluid outside the samples' grid is clamped into its border cells, which keeps the search
    exact (``sph.neighbors``).
    """

    samples: SortedPoints
    volumes: np.ndarray  # (M,) Akinci volumes Psi_b

    @classmethod
    def build(cls, positions: np.ndarray, volumes: np.ndarray, search_radius: float) -> "BoundaryIndex":
        positions = np.ascontiguousarray(positions, dtype=np.float64).reshape(-1, 3)
        volumes = np.ascontiguousarray(volumes, dtype=np.float64).ravel()
        if len(positions) != len(volumes):
            raise ValueError(f"{len(positions)} boundary positions but {len(volumes)} volumes")
        return cls(SortedPoints.sort(positions, grid_for_points(positions, cell_size=search_radius)), volumes)

    @property
    def positions(self) -> np.ndarray:
        return self.samples.positions

    @property
    def search_radius(self) -> float:
        return self.samples.grid.cell_size


def search_radius_of(particle_radius: float, settings: CorrectionSettings) -> float:
    """Verlet list reach: the support radius plus the skin."""
    return support_radius_of(particle_radius) + settings.neighbour_skin * SPACING_PER_RADIUS * float(particle_radius)


class _VerletLists:
    """Fluid-fluid and fluid-boundary CSR lists within support + skin, each rebuilt only when needed.

    A pair can only have closed the skin once the two particles together moved more than it:
    the fluid lists are rebuilt when the two largest moves since their build add up to more than
    the skin, the boundary lists (the boundary does not move) when the largest move does.
    """

    def __init__(self, positions: np.ndarray, boundary: BoundaryIndex, skin: float):
        self.boundary_index = boundary
        self.search_radius = boundary.search_radius
        self.skin = skin
        self.builds = 0
        # Kept across builds: their table capacity adapts once, not at every build.
        self._fluid_search = NeighbourSearch(capacity=96)
        self._boundary_search = NeighbourSearch(capacity=96)
        self._build(positions, fluid=True, boundary=True)

    def _build(self, positions: np.ndarray, fluid: bool, boundary: bool) -> None:
        if fluid:
            grid = grid_for_points(positions, cell_size=self.search_radius)
            cell_start, order = sort_into_cells(positions, grid)
            self.fluid = self._fluid_search(positions, positions, grid, cell_start, order, self.search_radius, True)
            self.fluid_anchor = positions.copy()
            self.builds += 1
        if boundary:
            self.boundary = self.boundary_index.samples.neighbours(positions, self.search_radius,
                                                                   self._boundary_search)
            self.boundary_anchor = positions.copy()
            self.builds += 1

    def refresh(self, positions: np.ndarray) -> None:
        first, second = _two_largest_moves(positions, self.fluid_anchor)
        fluid = first + second > self.skin
        boundary = _two_largest_moves(positions, self.boundary_anchor)[0] > self.skin
        if fluid or boundary:
            self._build(positions, fluid, boundary)


def interior_compression(relative_density: np.ndarray, neighbour_count: np.ndarray,
                         min_neighbours: int) -> tuple[float, float]:
    """Mean and max of max(rho/rho0 - 1, 0) over particles with at least ``min_neighbours`` neighbours (0 if none)."""
    interior = neighbour_count >= min_neighbours
    if not interior.any():
        return 0.0, 0.0
    compression = np.maximum(relative_density[interior] - 1.0, 0.0)
    return float(compression.mean()), float(compression.max())


# ----------------------------------------------------------------------------- API
def correct_positions(positions: np.ndarray, particle_radius: float, settings: CorrectionSettings,
                      boundary_positions: np.ndarray | None = None, boundary_volumes: np.ndarray | None = None,
                      floor: TerrainFloor | None = None, boundary: BoundaryIndex | None = None) -> CorrectionResult:
    """Move ``positions`` (N, 3) until no interior particle is denser than rest, keeping them above the floor.

    ``boundary_positions`` (M, 3) / ``boundary_volumes`` (M,) are Akinci samples of the terrain
    (``riverstudy.sph.boundary.terrain_boundary``) and ``floor`` its ``TerrainFloor``; omit
    them for fluid in free space. Callers correcting many frames on one terrain pass the
    samples once indexed instead (``boundary=BoundaryIndex.build(...)`` with
    ``search_radius_of``). The input array is not modified; every returned per-particle
    array is in input order. Deterministic for any number of threads (every sum runs over
    neighbours in a fixed order).
    """
    positions = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    if not np.isfinite(positions).all():
        raise ValueError("positions contain NaN or inf")
    search_radius = search_radius_of(particle_radius, settings)
    if boundary is None:
        if boundary_positions is None:
            boundary_positions, boundary_volumes = np.zeros((0, 3)), np.zeros(0)
        boundary = BoundaryIndex.build(boundary_positions, boundary_volumes, search_radius)
    elif abs(boundary.search_radius - search_radius) > 1e-12 * search_radius:
        raise ValueError(f"boundary index built for search radius {boundary.search_radius}, "
                         f"the correction needs {search_radius}")
    floor = floor or TerrainFloor(None, 0.0)
    if len(positions) == 0:
        empty, none = np.zeros(0), np.zeros(0, dtype=np.int64)
        return CorrectionResult(np.zeros((0, 3)), empty, none, empty, none, 0, True, np.zeros(1),
                                np.zeros(0, dtype=bool), 0)
    # Work in cell order: neighbours then sit close in memory, which halves the kernel time
    # for inputs in arbitrary (e.g. emission) order.
    support = support_radius_of(particle_radius)
    _, order = sort_into_cells(positions, grid_for_points(positions, cell_size=support))
    result = _correct_sorted(np.ascontiguousarray(positions[order]), particle_radius, settings, boundary, floor)
    inverse = np.empty_like(order)
    inverse[order] = np.arange(len(order))
    return CorrectionResult(
        result.positions[inverse], result.relative_density[inverse], result.neighbour_count[inverse],
        result.initial_relative_density[inverse], result.initial_neighbour_count[inverse], result.iterations,
        result.converged, result.compression_history, result.pushed_out[inverse], result.neighbour_builds)


def _correct_sorted(positions, particle_radius, settings, boundary, floor):
    n = len(positions)
    spacing = SPACING_PER_RADIUS * float(particle_radius)
    support = support_radius_of(particle_radius)
    skin = settings.neighbour_skin * spacing
    max_step = settings.max_step * spacing
    fluid_volume = fluid_volume_of(particle_radius)
    epsilon = settings.softness / spacing**2
    boundary_positions, boundary_volumes = boundary.positions, boundary.volumes
    pushed_out = np.zeros(n, dtype=np.bool_)
    pushed_out[floor.below(positions)[0]] = True

    relative = np.empty(n)
    counts = np.empty(n, dtype=np.int64)
    multipliers = np.empty(n)
    scratch = np.empty_like(positions)
    lists = _VerletLists(positions, boundary, skin)

    largest = [0.0]

    def evaluate() -> float:
        _density_and_multipliers(positions, *lists.fluid, boundary_positions, *lists.boundary, boundary_volumes,
                                 fluid_volume, support, epsilon, relative, counts, multipliers)
        mean, largest[0] = interior_compression(relative, counts, settings.interior_min_neighbours)
        return mean

    def satisfied() -> bool:
        return history[-1] <= settings.tolerance and largest[0] <= settings.max_compression

    history = [evaluate()]
    initial_relative, initial_counts = relative.copy(), counts.copy()
    if settings.grid_cell > 0 and not satisfied() and settings.max_iterations > 0:
        solid = floor.terrain_height if floor.terrain is not None else None
        moved = positions + settings.grid_scale * grid_displacement(
            positions, np.maximum(relative - 1.0, 0.0), settings.grid_cell * spacing, solid)
        moved[:, 2] = np.maximum(moved[:, 2], floor.table_floor(moved))
        positions[:] = moved
        earlier_builds = lists.builds
        lists = _VerletLists(positions, boundary, skin)
        lists.builds += earlier_builds
        history.append(evaluate())
    iterations = 0
    while True:
        if satisfied() or iterations >= settings.max_iterations:
            # The table floor is exact to its bilinear error: settle the particles it could not
            # decide on the terrain itself, and go on if that compressed anything.
            if not len(floor.enforce_exact(positions)):
                break
            lists.refresh(positions)
            history[-1] = evaluate()
            if satisfied() or iterations >= settings.max_iterations:
                break
        _projected_positions(positions, *lists.fluid, boundary_positions, *lists.boundary, boundary_volumes,
                             multipliers, fluid_volume, support, settings.relaxation, max_step, *floor.table,
                             scratch)
        positions, scratch = scratch, positions
        iterations += 1
        lists.refresh(positions)
        history.append(evaluate())
    converged = satisfied()
    log.debug("correction: %d iterations, %d neighbour list builds, mean interior compression %.3g -> %.3g",
              iterations, lists.builds, history[0], history[-1])
    return CorrectionResult(positions, relative, counts, initial_relative, initial_counts, iterations, converged,
                            np.asarray(history), pushed_out, lists.builds)
