"""The Pareto front of cost against error: the results no other result beats in both.

NumPy only, so the charts and the report can use it without importing the metrics' kernels.
"""

from __future__ import annotations

import numpy as np


def pareto_front(cost: np.ndarray, error: np.ndarray) -> np.ndarray:
    """Indices of the points no other point beats in both cost and error, by cost.

    A point is dominated when another is at most as costly and at most as wrong, and
    strictly better in one of the two. NaN errors are never on the front.
    """
    cost = np.asarray(cost, dtype=float)
    error = np.asarray(error, dtype=float)
    candidates = np.flatnonzero(np.isfinite(cost) & np.isfinite(error))
    order = candidates[np.lexsort((error[candidates], cost[candidates]))]
    front = []
    best_error = np.inf
    for index in order:
        tied = front and error[index] == best_error and cost[index] == cost[front[-1]]
        if error[index] < best_error or tied:  # exact duplicates dominate neither
            front.append(index)
            best_error = error[index]
    return np.array(front, dtype=int)
