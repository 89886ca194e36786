"""Water surface from particles: an iso-surface of the metrics' volume-fraction field.

The field is ``riverstudy.metrics.shape.volume_fraction`` (each particle's rest volume spread
over a compact kernel; 1 inside water at rest density, 0.5 on the surface of the union of
particle cells), so the surface does not depend on the particle radius: a low- and a
high-resolution sampling of the same water give the same surface, up to the rounding of edges
by the kernel. The iso-surface is extracted by VTK's flying edges on an image grid whose
points are the voxel centres; the grid is padded so the field is zero on its border and the
surface is closed.
"""

from __future__ import annotations

import logging

import numpy as np

from riverstudy.metrics.shape import VoxelGrid, occupancy_support_radius, volume_fraction

log = logging.getLogger(__name__)

PADDING_CELLS = 2  # empty voxels beyond the kernel's reach, so the iso-surface closes inside the grid


def surface_grid(positions: np.ndarray, cell_size: float, support_radius: float,
                 max_voxels: int | None = None) -> VoxelGrid:
    """Voxel grid covering ``positions`` plus the kernel reach; coarsened to at most ``max_voxels``."""
    lower, upper = positions.min(axis=0), positions.max(axis=0)
    grid = VoxelGrid.spanning(lower, upper, cell_size, support_radius + PADDING_CELLS * cell_size)
    if max_voxels is not None and grid.size > max_voxels:
        coarser = cell_size * (grid.size / max_voxels) ** (1.0 / 3.0) * 1.01
        log.warning("surface grid of %d voxels exceeds %d: cell %.4g m coarsened to %.4g m",
                    grid.size, max_voxels, cell_size, coarser)
        grid = VoxelGrid.spanning(lower, upper, coarser, support_radius + PADDING_CELLS * coarser)
    return grid


def field_image(grid: VoxelGrid, field: np.ndarray):
    """A ``pyvista.ImageData`` whose points are the voxel centres, holding ``field`` as 'fraction'."""
    import pyvista as pv

    image = pv.ImageData(dimensions=grid.shape, spacing=(grid.voxel_size,) * 3,
                         origin=tuple(np.asarray(grid.origin) + 0.5 * grid.voxel_size))
    # single precision halves the copy; the iso-level needs nothing finer
    image.point_data["fraction"] = field.astype(np.float32).ravel(order="F")
    return image


def particle_surface(positions: np.ndarray, particle_radius: float, cell_size: float, level: float = 0.5,
                     support_radius: float | None = None, smoothing_iterations: int = 0,
                     max_voxels: int | None = None, support_voxels: float = 2.0):
    """Closed water surface (``pyvista.PolyData``, triangles with normals) of a particle set.

    ``support_radius`` defaults to the SPH support 4r, at least ``support_voxels`` cells (the
    metrics' rule, ``occupancy_support_radius``). ``smoothing_iterations`` > 0 applies Taubin
    smoothing, which removes the voxel staircase without shrinking the volume. An empty set
    gives an empty surface.
    """
    import pyvista as pv

    positions = np.ascontiguousarray(positions, dtype=np.float64)
    if positions.ndim != 2 or positions.shape[1] != 3:
        raise ValueError(f"positions must be (N, 3), got {positions.shape}")
    if not 0.0 < level < 1.0:
        raise ValueError(f"surface level must lie in (0, 1) (a volume fraction), got {level}")
    if not cell_size > 0:
        raise ValueError(f"surface cell size must be positive, got {cell_size}")
    if len(positions) == 0:
        return pv.PolyData()
    if support_radius is None:
        support_radius = occupancy_support_radius(particle_radius, cell_size, support_voxels)
    grid = surface_grid(positions, cell_size, support_radius, max_voxels)
    # the coarsening may have grown the cells past the kernel: keep every deposit on a voxel centre
    support_radius = max(support_radius, 0.5 * np.sqrt(3.0) * grid.voxel_size * 1.0001)
    field = volume_fraction(grid, positions, particle_radius, support_radius)
    surface = field_image(grid, field).contour([level], scalars="fraction", method="flying_edges")
    if surface.n_points == 0:
        return surface
    surface = surface.triangulate()
    if smoothing_iterations > 0:
        surface = surface.smooth_taubin(n_iter=int(smoothing_iterations))
    return surface.compute_normals(auto_orient_normals=True, consistent_normals=True)


def surface_settings(render: dict, particle_radius: float) -> dict:
    """Keyword arguments of ``particle_surface`` from the ``render`` config section."""
    return {
        "cell_size": render["surface_resolution"] * particle_radius,
        "level": render["surface_level"],
        "smoothing_iterations": render["surface_smoothing"],
        "max_voxels": render["surface_max_voxels"],
        "support_voxels": render["surface_support_voxels"],
    }
