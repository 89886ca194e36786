"""Compressibility of a particle set: SPH density of interior particles against the rest density.

Free-surface particles lack neighbours and read low densities whatever the method, so only
interior particles (fluid + boundary neighbours >= ``metrics.interior_min_neighbours``) count.
Compression is max(rho/rho0 - 1, 0), expansion max(1 - rho/rho0, 0).
"""

from __future__ import annotations

import numpy as np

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


class CandidateDensity:
    """SPH density statistics of particle sets on one terrain: the callable ``compare_sequences`` takes.

    The terrain's boundary samples (and their Akinci volumes) are built once for the candidate's
    particle radius, with the same sampling the solver uses, so the density is the solver's.
    """

    def __init__(self, boundary_positions: np.ndarray, boundary_volumes: np.ndarray, particle_radius: float,
                 rest_density: float, min_neighbours: int, excess: float):
        self.boundary_positions = boundary_positions
        self.boundary_volumes = boundary_volumes
        self.particle_radius = float(particle_radius)
        self.rest_density = float(rest_density)
        self.min_neighbours = int(min_neighbours)
        self.excess = float(excess)

    @classmethod
    def from_config(cls, terrain, particle_radius: float, config: dict) -> "CandidateDensity":
        from riverstudy.sph.boundary import terrain_boundary

        simulation = config["simulation"]
        positions, volumes = terrain_boundary(terrain, particle_radius, simulation["boundary_margin"],
                                              simulation.get("boundary_spacing"))
        metrics = config["metrics"]
        return cls(positions, volumes, particle_radius, simulation["rest_density"],
                   metrics["interior_min_neighbours"], metrics["density_excess"])

    @classmethod
    def free(cls, particle_radius: float, rest_density: float, min_neighbours: int, excess: float) -> "CandidateDensity":
        """Without any boundary (fluid in free space)."""
        return cls(np.zeros((0, 3)), np.zeros(0), particle_radius, rest_density, min_neighbours, excess)

    def density(self, positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """SPH density (N,) and fluid + boundary neighbour count (N,)."""
        from riverstudy.sph.density import sph_density

        return sph_density(positions, self.particle_radius, self.rest_density, self.boundary_positions,
                           self.boundary_volumes)

    def __call__(self, positions: np.ndarray) -> dict[str, float]:
        density, neighbours = self.density(positions)
        return density_statistics(density, self.rest_density, neighbours >= self.min_neighbours, self.excess)
