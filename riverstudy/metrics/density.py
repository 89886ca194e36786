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
