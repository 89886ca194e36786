"""How many particle layers deep the water is: the measure of whether a "high-resolution" run resolves
its flow vertically (a stream 3 layers deep has no interior to speak of).

The water above each occupied column of a plan-view grid is the particles' volume over the column's
area; in particle layers it is that height over the lattice spacing at rest density. Counting
particles, not reading heights, makes the measure indifferent to splashes and a ragged surface.
"""

from __future__ import annotations

import numpy as np

from riverstudy.sph.kernels import fluid_volume_of


def column_layers(positions: np.ndarray, particle_radius: float, column: float) -> np.ndarray:
    """The water depth in particle layers of every occupied ``column`` × ``column`` [m] plan-view cell."""
    positions = np.asarray(positions, dtype=float)
    if column <= 0:
        raise ValueError(f"column size {column!r} m: must be positive")
    if len(positions) == 0:
        return np.empty(0)
    cells = np.floor(positions[:, :2] / column).astype(np.int64)
    _, counts = np.unique(cells, axis=0, return_counts=True)
    volume = fluid_volume_of(particle_radius)
    # the lattice at rest density holds one particle volume per cell: its spacing is volume^(1/3)
    return counts * volume / column ** 2 / volume ** (1.0 / 3.0)
