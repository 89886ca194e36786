"""Distribution distance: sliced Wasserstein distance between two particle sets.

Chamfer and Hausdorff match each particle to its nearest neighbour, so a set that piles its water
in one place and leaves another reach thin can still be close; an optimal-transport distance
moves the whole mass of one set onto the other (LagrangeBench and DMCF compare particle fluids
this way). The sliced 2-Wasserstein distance averages exact 1-D transport costs over random
unit directions; in phase space the velocities enter scaled by a time
(``metrics.wasserstein_velocity_time``, seconds) so that they are lengths too.

The 1-D costs are computed here, exactly (the integral of the squared difference of the two
quantile functions, piecewise constant between the merged steps i/n and j/m), rather than with
POT's ``ot.sliced_wasserstein_distance``, which gives the same value (the tests check it) but
took 4-7 times longer on sets of 4 000-60 000 particles (``benchmarks/sliced_wasserstein.py``);
POT is a test dependency only.

Cost is bounded: the distances are computed on every ``metrics.wasserstein_frame_stride``-th
frame, and each set is subsampled to at most ``metrics.wasserstein_max_particles`` particles with
a fixed seed. The subsample barely moves a large distance (under 1 % at 4 000 of 32 000
particles) but it adds sampling noise of order extent / sqrt(m) that dominates small distances
such as two ground-truth seeds' (4-20 times the full sets' value at 4 000-20 000 of 32 000: the
benchmark and ``tests/unit/test_metrics_motion.py``), so the default bound lies above the study
sets' sizes. The directions are drawn once from the seed, so every frame and every label is
measured along the same directions.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def random_directions(dimension: int, count: int, seed: int) -> np.ndarray:
    """(dimension, count) unit vectors, uniform on the sphere, from ``seed``."""
    if dimension < 1 or count < 1:
        raise ValueError(f"need at least one dimension and one direction, got {dimension} and {count}")
    directions = np.random.default_rng(seed).normal(size=(dimension, count))
    return directions / np.linalg.norm(directions, axis=0, keepdims=True)


def quantile_cost(sorted_a: np.ndarray, sorted_b: np.ndarray) -> np.ndarray:
    """Squared 2-Wasserstein distance of the uniform distributions on each row of two row-sorted
    arrays (P, n) and (P, m): the integral over t in (0, 1) of (F_a^-1(t) - F_b^-1(t))^2."""
    n, m = sorted_a.shape[1], sorted_b.shape[1]
    steps = np.unique(np.concatenate([np.arange(1, n + 1) / n, np.arange(1, m + 1) / m]))
    widths = np.diff(np.concatenate([[0.0], steps]))
    middle = steps - 0.5 * widths
    rank_a = np.minimum((middle * n).astype(np.int64), n - 1)  # the step of F_a^-1 holding t
    rank_b = np.minimum((middle * m).astype(np.int64), m - 1)
    difference = sorted_a[:, rank_a] - sorted_b[:, rank_b]
    return (difference * difference) @ widths


@dataclass(frozen=True)
class SlicedWasserstein:
    """Sliced 2-Wasserstein distance with a fixed subsample size, direction count and seed."""

    projections: int
    max_particles: int
    seed: int

    def subsample(self, points: np.ndarray) -> np.ndarray:
        """At most ``max_particles`` rows of ``points``, drawn without replacement with the fixed seed."""
        if len(points) <= self.max_particles:
            return points
        rng = np.random.default_rng(self.seed)
        return points[np.sort(rng.choice(len(points), self.max_particles, replace=False))]

    def directions(self, dimension: int) -> np.ndarray:
        """(dimension, projections) unit directions, the same for every call with this seed."""
        return random_directions(dimension, self.projections, self.seed)

    def distance(self, points: np.ndarray, other: np.ndarray) -> float:
        """SW_2 between the uniform distributions on the rows of ``points`` and ``other`` (N, d):
        sqrt of the mean over the directions of the squared 1-D distances of the projections."""
        points, other = (np.asarray(p, dtype=np.float64) for p in (points, other))
        if len(points) == 0 or len(other) == 0:
            raise ValueError(f"sliced Wasserstein distance of an empty set ({len(points)} and {len(other)} points)")
        if points.shape[1] != other.shape[1]:
            raise ValueError(f"sets differ in dimension: {points.shape[1]} vs {other.shape[1]}")
        directions = self.directions(points.shape[1])
        projected = [np.sort((self.subsample(p) @ directions).T, axis=1) for p in (points, other)]
        return float(np.sqrt(max(quantile_cost(*projected).mean(), 0.0)))


def phase_space(positions: np.ndarray, velocities: np.ndarray, velocity_time: float) -> np.ndarray:
    """(N, 6) positions beside velocities times ``velocity_time`` (a length: how far the particle moves)."""
    return np.hstack([np.asarray(positions, dtype=np.float64), velocity_time * np.asarray(velocities, dtype=np.float64)])
