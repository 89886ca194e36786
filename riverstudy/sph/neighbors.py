"""Neighbour search: a uniform cell grid filled by a counting sort, and compact (CSR) lists.

``sort_into_cells`` is a counting sort (cell histogram, prefix sum, stable scatter):
``cell_start[c]:cell_start[c + 1]`` indexes ``order``, which lists the points of cell c in
input order. ``neighbour_lists`` builds CSR lists from one parallel scan into a
fixed-capacity table (rescanning with a larger one if a point overflows it), then a parallel
compaction. The scan visits the cells within the radius along each axis (any radius: a cell
of the support radius gives the usual 3 x 3 x 3); within a list, neighbours appear in cell
order, which keeps every sum over them bit-for-bit reproducible for any thread count. For
sources stored in cell order (the solver's fluid after its re-sort, ``SortedPoints`` with
``cell_ordered``) the scan reads them directly, without ``order``, and each list comes out
in increasing index order. Points outside the grid are clamped into its border cells, which
keeps the search exact (clamping never separates two points by more than one cell).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import get_num_threads, njit, prange  # get_num_threads: called from Python (a kernel calling it cannot be cached)


@dataclass(frozen=True)
class CellGrid:
    origin: np.ndarray  # (3,) lower corner
    cell_size: float
    dims: np.ndarray  # (3,) int64 cells per axis

    @property
    def n_cells(self) -> int:
        return int(np.prod(self.dims))


def make_grid(lower, upper, cell_size: float) -> CellGrid:
    """Grid covering the box [lower, upper] (padded by one cell) with cells of ``cell_size``."""
    lower = np.asarray(lower, dtype=np.float64) - cell_size
    upper = np.asarray(upper, dtype=np.float64) + cell_size
    dims = np.maximum(np.ceil((upper - lower) / cell_size).astype(np.int64), 1)
    if np.prod(dims) > 2**31 - 2:
        raise ValueError(f"neighbour grid of {dims.tolist()} cells is too large; domain or cell size wrong?")
    return CellGrid(lower, float(cell_size), dims)


def grid_for_points(*point_sets: np.ndarray, cell_size: float, outside_fraction: float = 0.0) -> CellGrid:
    """Grid over the bounding box of all given (N, 3) point sets.

    ``outside_fraction`` > 0 lets up to that fraction of the points on each side of each axis
    lie outside the grid (the box spans the quantiles instead of the extremes): they are
    clamped into its border cells, which keeps every search exact, and a few stray points
    far from the rest no longer inflate the grid (and every sort into it) by orders of magnitude.
    """
    stacked = [p for p in point_sets if len(p)]
    if not stacked:
        return make_grid(np.zeros(3), np.zeros(3), cell_size)
    if outside_fraction > 0.0:
        points = np.concatenate(stacked) if len(stacked) > 1 else stacked[0]
        lower, upper = np.quantile(points, [outside_fraction, 1.0 - outside_fraction], axis=0)
        return make_grid(lower, upper, cell_size)
    lower = np.min([p.min(axis=0) for p in stacked], axis=0)
    upper = np.max([p.max(axis=0) for p in stacked], axis=0)
    return make_grid(lower, upper, cell_size)


@njit(cache=True, inline="always")
def cell_coordinate(value, origin, cell_size, count):
    # The cell along one axis, points outside the grid clamped into its border cells.
    c = int(np.floor((value - origin) / cell_size))
    if c < 0:
        return 0
    if c >= count:
        return count - 1
    return c


@njit(cache=True, inline="always")
def cell_span(value, origin, cell_size, count):
    # The cells [first, last) along one axis that hold every point within one cell size of
    # ``value``: its own (clamped) cell and the two beside it, clipped to the grid.
    c = cell_coordinate(value, origin, cell_size, count)
    return max(c - 1, 0), min(c + 2, count)


@njit(cache=True, inline="always")
def cell_range(value, reach, origin, cell_size, count):
    # The cells [first, last) along one axis that hold every point within ``reach`` of ``value``
    # (clamping is monotone, so a clamped point lies between the clamped ends). Any reach works,
    # and with reach = cell size it is ``cell_span`` less the side cell that cannot hold a neighbour.
    return (cell_coordinate(value - reach, origin, cell_size, count),
            cell_coordinate(value + reach, origin, cell_size, count) + 1)


# Serial: at the sizes searched here (10^3 - 10^5 points) starting the threads costs more
# than the loop (5,900 points: 53 us on one thread, 133 us on two).
@njit(cache=True)
def _cell_indices(positions, origin, cell_size, dims):
    n = positions.shape[0]
    cells = np.empty(n, dtype=np.int64)
    for i in range(n):
        cx = cell_coordinate(positions[i, 0], origin[0], cell_size, dims[0])
        cy = cell_coordinate(positions[i, 1], origin[1], cell_size, dims[1])
        cz = cell_coordinate(positions[i, 2], origin[2], cell_size, dims[2])
        cells[i] = (cz * dims[1] + cy) * dims[0] + cx
    return cells


@njit(cache=True)
def _counting_sort(cells, n_cells):
    # Counts, their running sum (the end of each cell), then a backward scatter that moves
    # each end down to its cell's start: stable, and no cursor copy of the (often mostly
    # empty) cell array.
    n = cells.shape[0]
    cell_start = np.zeros(n_cells + 1, dtype=np.int32)  # half the bytes: the grid is often mostly empty
    for i in range(n):
        cell_start[cells[i]] += 1
    for c in range(1, n_cells):
        cell_start[c] += cell_start[c - 1]
    cell_start[n_cells] = n
    order = np.empty(n, dtype=np.int64)
    for i in range(n - 1, -1, -1):
        c = cells[i]
        cell_start[c] -= 1
        order[cell_start[c]] = i
    return cell_start, order


def cell_indices(positions: np.ndarray, grid: CellGrid) -> np.ndarray:
    """Linear index (z * ny + y) * nx + x of each point's cell (N,), outside points clamped in."""
    return _cell_indices(positions, grid.origin, grid.cell_size, grid.dims)


def sort_into_cells(positions: np.ndarray, grid: CellGrid) -> tuple[np.ndarray, np.ndarray]:
    """Counting sort of points into the grid's cells -> (cell_start (n_cells + 1,), order (N,))."""
    return sort_cells(cell_indices(positions, grid), grid)


def sort_cells(cells: np.ndarray, grid: CellGrid) -> tuple[np.ndarray, np.ndarray]:
    """``sort_into_cells`` of points whose ``cell_indices`` are at hand."""
    return _counting_sort(cells, grid.n_cells)


@dataclass(frozen=True)
class SortedPoints:
    """Points that stay put (boundary samples), counting-sorted into ``grid`` once and then
    searched against as often as needed: the sort is not repeated at every list build.

    With ``cell_ordered`` the points are stored in cell order (``positions`` is the input
    permuted by ``order``: per-point data goes along as ``data[order]``) and searches read
    them directly; the lists index the stored order."""

    positions: np.ndarray  # (M, 3)
    grid: CellGrid
    cell_start: np.ndarray
    order: np.ndarray
    cell_ordered: bool = False

    @classmethod
    def sort(cls, positions: np.ndarray, grid: CellGrid, cell_ordered: bool = False) -> "SortedPoints":
        positions = np.ascontiguousarray(positions, dtype=np.float64).reshape(-1, 3)
        cell_start, order = sort_into_cells(positions, grid)
        if cell_ordered:
            return cls(np.ascontiguousarray(positions[order]), grid, cell_start, order, True)
        return cls(positions, grid, cell_start, order)

    def neighbours(self, query: np.ndarray, radius: float, search: "NeighbourSearch") -> tuple[np.ndarray, np.ndarray]:
        """CSR lists of these points strictly within ``radius`` of each query point (``search`` keeps its table)."""
        return search(query, self.positions, self.grid, self.cell_start, None if self.cell_ordered else self.order,
                      radius, False)


def neighbour_lists(query: np.ndarray, source: np.ndarray, grid: CellGrid, cell_start: np.ndarray,
                    order: np.ndarray, radius: float, same_set: bool) -> tuple[np.ndarray, np.ndarray]:
    """CSR lists of the ``source`` points strictly closer than ``radius`` to each ``query`` point.

    ``cell_start``/``order`` come from ``sort_into_cells(source, grid)``; ``order`` None means
    ``source`` is stored in cell order (``source[order]`` of its sort). With ``same_set``
    (query is source) a point is not its own neighbour. Returns ``offsets`` (Nq + 1,) int64
    and ``indices`` (offsets[-1],) int32.
    Repeated searches (the solver) should keep a ``NeighbourSearch`` to reuse its table.
    """
    return NeighbourSearch()(query, source, grid, cell_start, order, radius, same_set)


@njit(cache=True, parallel=True)
def _compact(table, counts, offsets):
    indices = np.empty(offsets[-1], dtype=np.int32)
    for i in prange(counts.shape[0]):
        start = offsets[i]
        for k in range(counts[i]):
            indices[start + k] = table[i, k]
    return indices


class NeighbourSearch:
    """Reusable CSR neighbour search: one scan per call while a capacity guess holds.

    The scan writes each point's neighbours into a fixed-capacity table (no counting pass)
    and compacts it to CSR; a point with more neighbours than the capacity triggers a
    rescan with a larger table, so results are always complete.
    """

    def __init__(self, capacity: int = 48):
        self.capacity = int(capacity)
        # int32 indices: every solver iteration streams them, half the bytes of int64.
        self._table = np.empty((0, self.capacity + 1), dtype=np.int32)

    def __call__(self, query, source, grid: CellGrid, cell_start, order, radius: float,
                 same_set: bool) -> tuple[np.ndarray, np.ndarray]:
        """``order`` None: ``source`` is in cell order (see ``neighbour_lists``)."""
        n = len(query)
        offsets = np.zeros(n + 1, dtype=np.int64)
        if n == 0:
            return offsets, np.empty(0, dtype=np.int32)
        # Points in cell order searched against themselves: the scan finds each pair once (the
        # neighbours of higher index) and the mirror adds the lower ones, the same lists (in
        # increasing index order) for half the distance tests.
        mirrored = same_set and order is None and query is source
        counts = np.empty(n, dtype=np.int64)
        while True:
            if self._table.shape[0] < n or self._table.shape[1] != self.capacity + 1:
                # one column more than the capacity: the scan's overflow slot
                self._table = np.empty((int(n * 1.25) + 16, self.capacity + 1), dtype=np.int32)
            _scan_capped(query, source, cell_start, _NO_ORDER if order is None else order, order is None, mirrored,
                         grid.origin, grid.cell_size, grid.dims, radius, same_set, self._table, counts)
            largest = int(counts.max())
            if largest <= self.capacity:
                break
            self.capacity = int(largest * 1.25) + 8
        if mirrored:
            return _mirror(self._table, counts, get_num_threads())
        np.cumsum(counts, out=offsets[1:])
        return offsets, _compact(self._table, counts, offsets)


@njit(cache=True, parallel=True)
def _mirror(table, upper_counts, threads):
    # Full CSR lists from each point's neighbours of higher index (table rows, increasing):
    # point i's list is its lower neighbours j < i, then its upper ones. The rows are split into
    # one block per thread; each block counts, then writes, the lower entries it gives every point
    # into that point's own slice of its lower part, the blocks' slices in block order, so every
    # lower part comes out in increasing order: the lists of a serial mirror, for any thread count.
    n = upper_counts.shape[0]
    blocks = max(min(threads, n), 1)
    first = np.empty(blocks + 1, dtype=np.int64)
    for b in range(blocks + 1):
        first[b] = (n * b) // blocks
    cursor = np.zeros((blocks, n), dtype=np.int64)  # per block: lower entries it gives each point
    for b in prange(blocks):
        for i in range(first[b], first[b + 1]):
            for t in range(upper_counts[i]):
                cursor[b, table[i, t]] += 1
    lower_counts = np.zeros(n, dtype=np.int64)
    offsets = np.empty(n + 1, dtype=np.int64)
    offsets[0] = 0
    for j in range(n):
        for b in range(blocks):  # each block's count becomes where its slice starts
            count = cursor[b, j]
            cursor[b, j] = lower_counts[j]
            lower_counts[j] += count
        offsets[j + 1] = offsets[j] + lower_counts[j] + upper_counts[j]
    indices = np.empty(offsets[n], dtype=np.int32)
    for b in prange(blocks):
        for i in range(first[b], first[b + 1]):
            upper = offsets[i] + lower_counts[i]
            for t in range(upper_counts[i]):
                j = table[i, t]
                indices[upper + t] = j
                indices[offsets[j] + cursor[b, j]] = i
                cursor[b, j] += 1
    return offsets, indices


_NO_ORDER = np.empty(0, dtype=np.int64)


@njit(cache=True, parallel=True)
def _scan_capped(query, source, cell_start, order, cell_ordered, upper_only, origin, cell_size, dims, radius, same_set,
                 table, counts):
    # Neighbours of query point i go to table[i, :count]; count may exceed the capacity
    # (table.shape[1] - 1), then the caller rescans with a larger table. cell_ordered: the
    # k-th point of the sort is source[k] (``order`` unused). Branch-free: every candidate is
    # written at slot ``count`` (the last column takes the overflow) and count grows by the
    # test's outcome; about one candidate in six is a neighbour, so a branch on the test
    # mispredicts often (this loop took 1.6x as long with the branch and the indirection).
    # upper_only (query is the cell-ordered source): only neighbours of higher index, which lie
    # in the point's own cell row after it and in the rows after that row.
    radius2 = radius * radius
    capacity = table.shape[1] - 1
    for i in prange(query.shape[0]):
        xi = query[i, 0]
        yi = query[i, 1]
        zi = query[i, 2]
        x0, x1 = cell_range(xi, radius, origin[0], cell_size, dims[0])
        y0, y1 = cell_range(yi, radius, origin[1], cell_size, dims[1])
        z0, z1 = cell_range(zi, radius, origin[2], cell_size, dims[2])
        own_y = cell_coordinate(yi, origin[1], cell_size, dims[1])
        own_z = cell_coordinate(zi, origin[2], cell_size, dims[2])
        count = 0
        for z in range(z0, z1):
            for y in range(y0, y1):
                row = (z * dims[1] + y) * dims[0]
                start = cell_start[row + x0]
                if upper_only:
                    if z < own_z or (z == own_z and y < own_y):
                        continue  # a row before the point's own: lower indices only
                    if z == own_z and y == own_y:
                        start = i + 1
                for k in range(start, cell_start[row + x1]):
                    j = k if cell_ordered else order[k]
                    dx = xi - source[j, 0]
                    dy = yi - source[j, 1]
                    dz = zi - source[j, 2]
                    table[i, min(count, capacity)] = j
                    count += (dx * dx + dy * dy + dz * dz < radius2) and not (same_set and j == i)
        counts[i] = count


def find_neighbours(query: np.ndarray, source: np.ndarray, radius: float, same_set: bool = False,
                    grid: CellGrid | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Convenience: grid, counting sort and CSR lists in one call (for one-off queries)."""
    query = np.ascontiguousarray(query, dtype=np.float64)
    source = np.ascontiguousarray(source, dtype=np.float64)
    if grid is None:
        grid = grid_for_points(query, source, cell_size=radius)
    cell_start, order = sort_into_cells(source, grid)
    return neighbour_lists(query, source, grid, cell_start, order, radius, same_set)
