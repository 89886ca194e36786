"""Compressibility of a particle set: SPH density of interior particles against the rest density.

Free-surface particles lack neighbours and read low densities whatever the method, so only
interior particles (fluid + boundary neighbours >= ``metrics.interior_min_neighbours``) count.
The statistics themselves (``density_statistics``) are a property of SPH densities and live in
``riverstudy.sph.density``, where the correction uses them too; this module applies them to a
candidate on its terrain.
"""

from __future__ import annotations

import numpy as np

from riverstudy.sph.density import density_statistics, sph_density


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
        return sph_density(positions, self.particle_radius, self.rest_density, self.boundary_positions,
                           self.boundary_volumes)

    def __call__(self, positions: np.ndarray) -> dict[str, float]:
        density, neighbours = self.density(positions)
        return density_statistics(density, self.rest_density, neighbours >= self.min_neighbours, self.excess)
