"""Particle sets of known shape for metric tests and benchmarks: boxes and channel slabs."""

from __future__ import annotations

import numpy as np

from riverstudy.terrain.generate import RiverTerrain


def box_lattice(lower, upper, particle_radius: float) -> np.ndarray:
    """Cubic lattice at rest spacing 2r whose particle cells tile the box [lower, upper]."""
    spacing = 2.0 * particle_radius
    axes = []
    for low, high in zip(np.asarray(lower, dtype=np.float64), np.asarray(upper, dtype=np.float64)):
        count = int(round((high - low) / spacing))
        if count < 1:
            raise ValueError(f"box side {high - low} is shorter than the particle spacing {spacing}")
        axes.append(low + spacing * (np.arange(count) + 0.5))
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)


def channel_slab(terrain: RiverTerrain, particle_radius: float, width: float, depth: float,
                 s_range: tuple[float, float], n_centre: float = 0.0, lattice: str = "xy") -> np.ndarray:
    """Water slab following the channel: |n - n_centre| <= width/2, from the centreline bed up to ``depth``.

    ``lattice="xy"``: particles on a Cartesian lattice in (x, y) (uniform in area, as simulated
    water would be), kept where their channel coordinates fall in the slab; its edges are as
    jagged as the lattice. ``lattice="channel"``: rows at spacing 2r in s and n, tiling the slab
    exactly, so samplings at different radii hold the same water (denser on the inside of bends).
    Vertically ``depth / 2r`` layers (rounded) start at the centreline bed height of each particle's s.
    """
    spacing = 2.0 * particle_radius
    if lattice == "xy":
        xs = np.arange(terrain.x_range[0], terrain.x_range[1], spacing) + particle_radius
        ys = np.arange(terrain.y_range[0], terrain.y_range[1], spacing) + particle_radius
        x, y = (grid.ravel() for grid in np.meshgrid(xs, ys))
        s, n = terrain.to_channel(x, y)
        keep = (np.abs(n - n_centre) <= 0.5 * width) & (s >= s_range[0]) & (s <= s_range[1])
        x, y, s = x[keep], y[keep], s[keep]
    elif lattice == "channel":
        rows = max(int(round(width / spacing)), 1)
        n = n_centre - 0.5 * rows * spacing + spacing * (np.arange(rows) + 0.5)
        s = np.arange(s_range[0], s_range[1], spacing) + particle_radius
        s, n = (grid.ravel() for grid in np.meshgrid(s, n))
        x, y = terrain.from_channel(s, n)
    else:
        raise ValueError(f"lattice must be 'xy' or 'channel', got {lattice!r}")
    bed = terrain.bed_height(s)
    layers = max(int(round(depth / spacing)), 1)
    heights = spacing * (np.arange(layers) + 0.5)
    return np.concatenate([np.column_stack([x, y, bed + h]) for h in heights])
