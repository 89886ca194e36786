"""Particle ids across frames: a frame's ids sorted once, and the rows of the ids several frames share.

Ids are stable within a sequence (``riverstudy.io.particles``), so pairing the particles of two
frames is a search in sorted ids. Used by the metrics (acceleration over three frames) and by
method C (the previous frames' maps, paired by id).
"""

from __future__ import annotations

import numpy as np


class IdIndex:
    """A frame's particle ids sorted once, so pairing its particles by id with other frames costs
    binary searches instead of a sort of both frames' ids per pair (``numpy.intersect1d``)."""

    def __init__(self, ids: np.ndarray):
        ids = np.asarray(ids)
        self.order = np.argsort(ids, kind="stable")  # rows in ascending id order (ids are unique)
        self.sorted_ids = ids[self.order]

    def contains(self, ids: np.ndarray) -> np.ndarray:
        """Which of the sorted ``ids`` this frame holds."""
        if len(self.sorted_ids) == 0:
            return np.zeros(len(ids), dtype=bool)
        position = np.minimum(np.searchsorted(self.sorted_ids, ids), len(self.sorted_ids) - 1)
        return self.sorted_ids[position] == ids

    def rows(self, ids: np.ndarray) -> np.ndarray:
        """Rows of the ``ids`` (each held by this frame)."""
        return self.order[np.searchsorted(self.sorted_ids, ids)]


def common_rows(indexes: list[IdIndex]) -> list[np.ndarray]:
    """For each frame, the rows of the ids every frame holds, in ascending id order (the pairing
    ``numpy.intersect1d(..., return_indices=True)`` gives)."""
    common = indexes[0].sorted_ids
    for index in indexes[1:]:
        common = common[index.contains(common)]
    return [index.rows(common) for index in indexes]
