"""Shape distances between two particle sets: Chamfer, percentile Hausdorff, occupancy IoU.

The point-set distances work on particle centres (they do not depend on particle counts as long
as both sets fill their water). Occupancy compares water *volumes*: each particle deposits its
SPH volume V = (2r)^3 (``riverstudy.sph.kernels.fluid_volume_of``: the volume a particle
fills at rest density; ``docs/conventions.md``) onto a voxel grid with a compact kernel
normalised per particle, so the grid holds a volume-fraction field (1 in water at rest density,
falling to 0 across the free surface, 0.5 at the surface of the union of particle cells)
whatever the particle radius. Thresholding that field at 0.5 gives the same shape for a low-
and a high-resolution sampling of the same water.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit
from scipy.spatial import cKDTree

from riverstudy.sph.kernels import SUPPORT_PER_RADIUS, fluid_volume_of


def particle_volume(particle_radius: float) -> float:
    """Volume of water one particle stands for at rest density (the SPH fluid volume)."""
    return fluid_volume_of(particle_radius)


def rest_spacing(particle_radius: float) -> float:
    """Mean distance between particles of water at rest density: the side of a particle's cell."""
    return particle_volume(particle_radius) ** (1.0 / 3.0)


# ------------------------------------------------------------------ point-set distances
@dataclass(frozen=True)
class ShapeDistances:
    chamfer: float  # mean of the two directed means
    candidate_to_truth: float  # mean distance of candidate particles to the nearest truth particle
    truth_to_candidate: float
    hausdorff: float  # max of the two directed distance percentiles


def nearest_distances(points: np.ndarray, other: np.ndarray, workers: int = 1) -> np.ndarray:
    """Distance from each of ``points`` to its nearest neighbour in ``other``."""
    if len(points) == 0 or len(other) == 0:
        raise ValueError(f"nearest_distances: empty point set ({len(points)} and {len(other)} points)")
    distances, _ = cKDTree(other).query(points, k=1, workers=workers)
    return distances


def shape_distances(candidate: np.ndarray, truth: np.ndarray, percentile: float, workers: int = 1) -> ShapeDistances:
    """Symmetric Chamfer distance and percentile Hausdorff distance between two (N, 3) sets.

    The percentile Hausdorff distance is the larger of the two directed ``percentile``-th
    percentiles of nearest-neighbour distances (HD95 for percentile 95; the classic Hausdorff
    distance for 100), so a few splash particles do not dominate it.
    """
    forward = nearest_distances(candidate, truth, workers)
    backward = nearest_distances(truth, candidate, workers)
    forward_mean = float(forward.mean())
    backward_mean = float(backward.mean())
    hausdorff = max(float(np.percentile(forward, percentile)), float(np.percentile(backward, percentile)))
    return ShapeDistances(0.5 * (forward_mean + backward_mean), forward_mean, backward_mean, hausdorff)


# ------------------------------------------------------------------------ voxel occupancy
@dataclass(frozen=True)
class VoxelGrid:
    """Axis-aligned grid of cubic voxels; voxel (i, j, k) is centred at origin + (ijk + 0.5) * voxel_size."""

    origin: np.ndarray  # (3,)
    voxel_size: float
    shape: tuple[int, int, int]

    @classmethod
    def spanning(cls, lower: np.ndarray, upper: np.ndarray, voxel_size: float, padding: float) -> "VoxelGrid":
        """The grid covering the box [lower, upper] grown by ``padding`` on every side."""
        if voxel_size <= 0:
            raise ValueError(f"voxel_size must be positive, got {voxel_size}")
        lower = np.asarray(lower, dtype=np.float64) - padding
        upper = np.asarray(upper, dtype=np.float64) + padding
        if not np.all(upper > lower):
            raise ValueError(f"VoxelGrid.spanning: empty box {lower} .. {upper}")
        shape = tuple(int(c) for c in np.maximum(np.ceil((upper - lower) / voxel_size), 1).astype(np.int64))
        return cls(lower, float(voxel_size), shape)

    @classmethod
    def for_points(cls, point_sets, voxel_size: float, padding: float) -> "VoxelGrid":
        """The grid covering every non-empty (N, 3) array in ``point_sets``, grown by ``padding``."""
        filled = [np.asarray(points) for points in point_sets if len(points)]
        if not filled:
            raise ValueError("VoxelGrid.for_points: every point set is empty")
        lower = np.min([points.min(axis=0) for points in filled], axis=0)
        upper = np.max([points.max(axis=0) for points in filled], axis=0)
        return cls.spanning(lower, upper, voxel_size, padding)

    @property
    def cell_volume(self) -> float:
        return self.voxel_size**3

    @property
    def size(self) -> int:
        return int(np.prod(self.shape))


def occupancy_support_radius(particle_radii, voxel_size: float, support_voxels: float) -> float:
    """Deposit kernel reach shared by the sets compared: the coarsest set's SPH support 4r, but at
    least ``support_voxels`` voxels.

    Both sets of a comparison are smoothed alike, so a coarse set is not penalised for its wider
    kernel (which rounds edges and corners) and a fine set is not rewarded for a sharper one. At
    least one voxel keeps every particle's deposit on some voxel centre; a couple of voxels keep
    the field smooth when particles are smaller than voxels.
    """
    if support_voxels < 1.0:
        raise ValueError(f"support_voxels must be >= 1 (every particle must reach a voxel centre), got {support_voxels}")
    radii = np.atleast_1d(np.asarray(particle_radii, dtype=np.float64))
    if radii.size == 0 or not np.all(radii > 0):
        raise ValueError(f"particle radii must be positive, got {radii}")
    return max(SUPPORT_PER_RADIUS * float(radii.max()), support_voxels * voxel_size)


@njit(cache=True)
def _deposit_volume(positions, values, volume_per_cell, support_radius, origin, voxel_size, field):
    # Serial on purpose: a parallel scatter into one grid would race; one frame is ~10^7 cheap
    # stencil evaluations. Weights are normalised over the particle's whole stencil, including
    # voxels outside the grid, so what leaves the grid is lost rather than piled onto the edge.
    # field[c] receives each particle's volume fraction times values[p, c] (a column of ones:
    # the volume fraction itself; velocities: the volume-weighted momentum), one stencil for all.
    # Channel first: the volume fraction is one contiguous grid, so the whole-grid passes over it
    # (sums, thresholds, time averages) read it alone, not the momentum beside every voxel.
    # Each particle's stencil weights are evaluated once, from per-axis squared offsets, into a
    # buffer that the normalisation and the scatter both read (the same sums in the same order as
    # evaluating the kernel twice: the field is bit for bit that of the plain stencil sum).
    channels, nx, ny, nz = field.shape
    reach = support_radius / voxel_size
    inv_support_sq = 1.0 / (support_radius * support_radius)
    width = int(np.floor(2.0 * reach)) + 2  # the most voxel centres a stencil spans along an axis
    offset_x = np.empty(width)
    offset_y = np.empty(width)
    offset_z = np.empty(width)
    weights = np.empty(width * width * width)
    for p in range(positions.shape[0]):
        cx = (positions[p, 0] - origin[0]) / voxel_size - 0.5
        cy = (positions[p, 1] - origin[1]) / voxel_size - 0.5
        cz = (positions[p, 2] - origin[2]) / voxel_size - 0.5
        i0 = int(np.ceil(cx - reach))
        i1 = int(np.floor(cx + reach))
        j0 = int(np.ceil(cy - reach))
        j1 = int(np.floor(cy + reach))
        k0 = int(np.ceil(cz - reach))
        k1 = int(np.floor(cz + reach))
        ni, nj, nk = i1 - i0 + 1, j1 - j0 + 1, k1 - k0 + 1
        for a in range(ni):
            d = (i0 + a - cx) * voxel_size
            offset_x[a] = d * d
        for a in range(nj):
            d = (j0 + a - cy) * voxel_size
            offset_y[a] = d * d
        for a in range(nk):
            d = (k0 + a - cz) * voxel_size
            offset_z[a] = d * d
        total = 0.0
        n = 0
        for a in range(ni):
            for b in range(nj):
                for c in range(nk):
                    q2 = (offset_x[a] + offset_y[b] + offset_z[c]) * inv_support_sq
                    w = 0.0
                    if q2 < 1.0:
                        t = 1.0 - q2
                        w = t * t * t
                    weights[n] = w
                    total += w
                    n += 1
        if total <= 0.0:
            continue
        scale = volume_per_cell / total
        for i in range(max(i0, 0), min(i1, nx - 1) + 1):
            for j in range(max(j0, 0), min(j1, ny - 1) + 1):
                row = ((i - i0) * nj + (j - j0)) * nk - k0
                for k in range(max(k0, 0), min(k1, nz - 1) + 1):
                    w = weights[row + k]
                    if w > 0.0:
                        for c in range(channels):
                            field[c, i, j, k] += scale * w * values[p, c]


def _check_deposit(grid: VoxelGrid, positions: np.ndarray, support_radius: float) -> np.ndarray:
    positions = np.ascontiguousarray(positions, dtype=np.float64)
    if positions.ndim != 2 or positions.shape[1] != 3:
        raise ValueError(f"positions must be (N, 3), got {positions.shape}")
    if support_radius < 0.5 * np.sqrt(3.0) * grid.voxel_size:
        raise ValueError(
            f"support_radius {support_radius} cannot reach a voxel centre from every point of voxels of "
            f"size {grid.voxel_size}; use at least one voxel (see occupancy_support_radius)"
        )
    return positions


def _deposit(grid: VoxelGrid, positions: np.ndarray, values: np.ndarray, particle_radius: float,
             support_radius: float) -> np.ndarray:
    field = np.zeros((values.shape[1],) + grid.shape, dtype=np.float64)  # (channels, nx, ny, nz)
    _deposit_volume(positions, np.ascontiguousarray(values, dtype=np.float64),
                    particle_volume(particle_radius) / grid.cell_volume, float(support_radius),
                    np.asarray(grid.origin, dtype=np.float64), float(grid.voxel_size), field)
    return field


def volume_fraction(grid: VoxelGrid, positions: np.ndarray, particle_radius: float, support_radius: float) -> np.ndarray:
    """Water volume fraction per voxel: each particle's volume (2r)^3 spread over its kernel stencil.

    Volume is conserved exactly (up to what falls outside the grid): ``field.sum() * cell_volume``
    equals ``len(positions) * (2r)^3``.
    """
    positions = _check_deposit(grid, positions, support_radius)
    return _deposit(grid, positions, np.ones((len(positions), 1)), particle_radius, support_radius)[0]


def volume_and_momentum(grid: VoxelGrid, positions: np.ndarray, velocities: np.ndarray, particle_radius: float,
                        support_radius: float) -> tuple[np.ndarray, np.ndarray]:
    """``volume_fraction`` and, with the same stencil, the volume-weighted velocity sum per voxel
    (nx, ny, nz, 3; a view of a channel-first array): their quotient is the voxel's mean particle velocity
    (``velocity.cell_velocity``)."""
    positions = _check_deposit(grid, positions, support_radius)
    velocities = np.asarray(velocities, dtype=np.float64)
    if velocities.shape != positions.shape:
        raise ValueError(f"velocities must match positions {positions.shape}, got {velocities.shape}")
    field = _deposit(grid, positions, np.column_stack([np.ones(len(positions)), velocities]), particle_radius,
                     support_radius)
    return field[0], np.moveaxis(field[1:], 0, -1)


def volume_outside(grid: VoxelGrid, field: np.ndarray, particle_count: int, particle_radius: float) -> float:
    """Fraction of the particles' volume that fell outside the grid (0 when the grid covers the water)."""
    total = particle_count * particle_volume(particle_radius)
    if total == 0:
        return 0.0
    return float(max(0.0, 1.0 - field.sum() * grid.cell_volume / total))


def occupancy(field: np.ndarray, threshold: float) -> np.ndarray:
    """Voxels inside the water: volume fraction at or above ``threshold`` (0.5 = the water surface)."""
    return field >= threshold


def iou(occupied: np.ndarray, other: np.ndarray) -> float:
    """Intersection over union of two boolean grids; NaN when both are empty."""
    if occupied.shape != other.shape:
        raise ValueError(f"iou: grids differ in shape {occupied.shape} vs {other.shape}")
    union = np.count_nonzero(occupied | other)
    if union == 0:
        return float("nan")
    return np.count_nonzero(occupied & other) / union


class RunningMean:
    """Running mean of equally shaped arrays, one frame at a time; a frame without data still counts."""

    def __init__(self, shape):
        self._sum = np.zeros(shape, dtype=np.float64)
        self.frames = 0

    def add(self, values: np.ndarray | None) -> None:
        """Add one frame's values; ``None`` is a frame without water (it still counts)."""
        if values is not None:
            self._sum += values
        self.frames += 1

    def mean(self) -> np.ndarray:
        if self.frames == 0:
            raise ValueError(f"{type(self).__name__}.mean: no frames added")
        return self._sum / self.frames

    @property
    def sum(self) -> np.ndarray:
        """The sum of the values added (``restore`` takes it back with the frame count)."""
        return self._sum

    def restore(self, total: np.ndarray, frames: int) -> None:
        """Continue from a stored ``sum`` over ``frames`` frames (e.g. a truth digest's)."""
        if total.shape != self._sum.shape:
            raise ValueError(f"{type(self).__name__}.restore: a sum of shape {total.shape}, expected {self._sum.shape}")
        self._sum = np.array(total, dtype=np.float64)
        self.frames = int(frames)


class TimeAveragedField(RunningMean):
    """Running mean of per-frame volume-fraction fields (the mean flow shape), one frame at a time."""

    def __init__(self, grid: VoxelGrid):
        super().__init__(grid.shape)
        self.grid = grid
