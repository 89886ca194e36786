"""Particle layers per plan-view column, on lattices whose depth is known."""

from __future__ import annotations

import numpy as np
import pytest

from riverstudy.metrics.layers import column_layers
from riverstudy.sph.kernels import fluid_volume_of


def _block(layers: int, radius: float, side: float, offset=(0.0, 0.0)) -> np.ndarray:
    spacing = fluid_volume_of(radius) ** (1 / 3)
    ticks = np.arange(int(round(side / spacing))) * spacing + spacing / 2
    z = np.arange(layers) * spacing
    x, y, z = np.meshgrid(ticks + offset[0], ticks + offset[1], z, indexing="ij")
    return np.column_stack([x.ravel(), y.ravel(), z.ravel()])


def test_a_rest_lattice_n_layers_deep_reads_n_in_every_column():
    radius = 0.005
    for layers in (1, 3, 8):
        depth = column_layers(_block(layers, radius, 0.3), radius, column=0.03)
        assert len(depth) == 100 and depth == pytest.approx(layers)


def test_the_count_not_the_height_decides():
    """A splash above the water (the same particles lifted) leaves the depth in layers unchanged;
    two separate ponds are measured each on its own, not averaged with the dry land between."""
    radius = 0.005
    water = _block(4, radius, 0.3)
    lifted = water.copy()
    lifted[::7, 2] += 0.5
    assert np.sort(column_layers(lifted, radius, 0.03)) == pytest.approx(np.sort(column_layers(water, radius, 0.03)))
    ponds = np.vstack([_block(2, radius, 0.3), _block(6, radius, 0.3, offset=(30 * 0.03, 0.0))])
    depth = column_layers(ponds, radius, 0.03)
    assert len(depth) == 200 and np.median(depth) == pytest.approx(4.0) and set(np.round(depth)) == {2.0, 6.0}


def test_no_water_and_a_bad_column():
    assert column_layers(np.empty((0, 3)), 0.005, 0.03).size == 0
    with pytest.raises(ValueError, match="column size"):
        column_layers(np.zeros((1, 3)), 0.005, 0.0)
