"""SPH density with Akinci boundary contributions: the one density every stage uses.

rho_i = rho_0 * ( sum_j V W(x_i - x_j) + sum_b Psi_b W(x_i - x_b) ), j over fluid
particles including i itself, b over boundary particles with Akinci volumes Psi_b, and
V = (2 r)^3 the fluid particle volume (``kernels.fluid_volume_of``). The solver calls
``relative_density`` on its own neighbour lists, so metrics computed with ``sph_density``
see exactly the solver's density.

``density_statistics`` summarises such densities (compression and expansion of the interior
particles against the rest density): the metrics and the incompressibility correction both
report it. Compression is max(rho/rho0 - 1, 0), expansion max(1 - rho/rho0, 0).
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from riverstudy.sph.kernels import cubic_kernel, fluid_volume_of, support_radius_of
from riverstudy.sph.neighbors import find_neighbours, grid_for_points


@njit(cache=True, parallel=True, fastmath=True)
def relative_density(positions, fluid_offsets, fluid_indices, boundary_positions, boundary_offsets,
                     boundary_indices, boundary_volumes, fluid_volume, support_radius):
    """rho_i / rho_0 from CSR neighbour lists (fluid lists exclude i itself)."""
    n = positions.shape[0]
    density = np.empty(n)
    self_term = fluid_volume * cubic_kernel(0.0, support_radius)
    for i in prange(n):
        total = 0.0
        for k in range(fluid_offsets[i], fluid_offsets[i + 1]):
            j = fluid_indices[k]
            dx = positions[i, 0] - positions[j, 0]
            dy = positions[i, 1] - positions[j, 1]
            dz = positions[i, 2] - positions[j, 2]
            total += cubic_kernel(np.sqrt(dx * dx + dy * dy + dz * dz), support_radius)
        boundary = 0.0
        for k in range(boundary_offsets[i], boundary_offsets[i + 1]):
            b = boundary_indices[k]
            dx = positions[i, 0] - boundary_positions[b, 0]
            dy = positions[i, 1] - boundary_positions[b, 1]
            dz = positions[i, 2] - boundary_positions[b, 2]
            boundary += boundary_volumes[b] * cubic_kernel(np.sqrt(dx * dx + dy * dy + dz * dz), support_radius)
        density[i] = self_term + fluid_volume * total + boundary
    return density


def sph_density(fluid_positions: np.ndarray, particle_radius: float, rest_density: float,
                boundary_positions: np.ndarray | None = None,
                boundary_volumes: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Density (N,) in kg/m^3 and neighbour count (N,): fluid (without the particle itself)
    plus boundary particles strictly within the support radius 4 r.

    ``boundary_positions`` (M, 3) and ``boundary_volumes`` (M,) are Akinci boundary samples,
    e.g. from ``riverstudy.sph.boundary.terrain_boundary``; omit both for free fluid.
    """
    positions = np.ascontiguousarray(fluid_positions, dtype=np.float64).reshape(-1, 3)
    if boundary_positions is None:
        boundary_positions = np.zeros((0, 3))
        boundary_volumes = np.zeros(0)
    boundary_positions = np.ascontiguousarray(boundary_positions, dtype=np.float64).reshape(-1, 3)
    boundary_volumes = np.ascontiguousarray(boundary_volumes, dtype=np.float64).ravel()
    if len(boundary_volumes) != len(boundary_positions):
        raise ValueError(
            f"boundary_volumes has {len(boundary_volumes)} entries but boundary_positions has "
            f"{len(boundary_positions)} points"
        )
    if not np.isfinite(positions).all():
        raise ValueError("fluid_positions contain NaN or inf")
    support = support_radius_of(particle_radius)
    # Boundary points far from any fluid only enlarge the grid: keep those near the fluid.
    if len(positions) and len(boundary_positions):
        lo = positions.min(axis=0) - support
        hi = positions.max(axis=0) + support
        near = np.all((boundary_positions >= lo) & (boundary_positions <= hi), axis=1)
        boundary_positions = np.ascontiguousarray(boundary_positions[near])
        boundary_volumes = np.ascontiguousarray(boundary_volumes[near])
    grid = grid_for_points(positions, boundary_positions, cell_size=support)
    fluid_offsets, fluid_indices = find_neighbours(positions, positions, support, same_set=True, grid=grid)
    boundary_offsets, boundary_indices = find_neighbours(positions, boundary_positions, support, grid=grid)
    density = relative_density(positions, fluid_offsets, fluid_indices, boundary_positions, boundary_offsets,
                               boundary_indices, boundary_volumes, fluid_volume_of(particle_radius), support)
    counts = np.diff(fluid_offsets) + np.diff(boundary_offsets)
    return rest_density * density, counts.astype(np.int64)


DENSITY_METRICS = (
    "compression_mean",
    "compression_max",
    "compression_fraction",
    "expansion_mean",
    "expansion_max",
    "expansion_fraction",
    "interior_fraction",
)


def density_statistics(density: np.ndarray, rest_density: float, interior: np.ndarray, excess: float) -> dict[str, float]:
    """Compression and expansion statistics of the interior particles (all dimensionless).

    ``*_fraction`` is the share of interior particles whose relative error exceeds ``excess``;
    ``interior_fraction`` the share of all particles that are interior. NaN without interior particles.
    """
    density = np.asarray(density, dtype=np.float64)
    interior = np.asarray(interior, dtype=bool)
    if density.shape != interior.shape:
        raise ValueError(f"density {density.shape} and interior mask {interior.shape} differ in shape")
    if rest_density <= 0:
        raise ValueError(f"rest_density must be positive, got {rest_density}")
    stats = dict.fromkeys(DENSITY_METRICS, float("nan"))
    if len(density) == 0:
        return stats
    stats["interior_fraction"] = float(interior.mean())
    relative = density[interior] / rest_density - 1.0
    if len(relative) == 0:
        return stats
    compression = np.maximum(relative, 0.0)
    expansion = np.maximum(-relative, 0.0)
    stats.update(
        compression_mean=float(compression.mean()),
        compression_max=float(compression.max()),
        compression_fraction=float((compression > excess).mean()),
        expansion_mean=float(expansion.mean()),
        expansion_max=float(expansion.max()),
        expansion_fraction=float((expansion > excess).mean()),
    )
    return stats
