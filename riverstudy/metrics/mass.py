"""Mass along the river: water volume per channel-length bin s against the truth's.

A method can leave a reach short of water (B's gap at a new bend) while the Chamfer distance
averages it away over the whole river. Each particle stands for its rest volume (2r)^3
(``shape.particle_volume``), so sets of different resolution holding the same water have the same
volume per bin. Bins are the metrics' s-bins (``width.s_bin_edges``) in the terrain's channel
coordinate s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from riverstudy.metrics.shape import particle_volume


def volume_profile(s: np.ndarray, particle_radius: float, s_edges: np.ndarray) -> np.ndarray:
    """Water volume [m^3] per s-bin: particles in the bin times their rest volume."""
    bins = len(s_edges) - 1
    index = np.searchsorted(s_edges, np.asarray(s, dtype=np.float64), side="right") - 1
    inside = (index >= 0) & (index < bins)
    return np.bincount(index[inside], minlength=bins).astype(np.float64) * particle_volume(particle_radius)


@dataclass(frozen=True)
class VolumeComparison:
    profile_error: float  # sum_b |V_c - V_t| / sum_b V_t: the share of the truth's water misplaced along s
    deficit_max: float  # largest (V_t - V_c) / V_t over the bins the truth fills, at least 0
    deficit_s: float  # centre s of that bin [m]; NaN without a deficit
    total_ratio: float  # sum_b V_c / sum_b V_t
    excess_max: float  # largest (V_c - V_t) / V_c over the bins the candidate fills: the truth's deficit against it


def compare_volumes(candidate: np.ndarray, truth: np.ndarray, s_edges: np.ndarray,
                    min_truth_volume: float) -> VolumeComparison:
    """Volume profiles of candidate and truth compared bin by bin.

    The deficit is relative to each bin's own truth volume (1: the reach is dry), over the bins
    holding at least ``min_truth_volume`` of truth water, so a few splash particles in a bin do
    not make a deficit of it. The excess is the same measure with the roles swapped: a deficit is
    one-sided, so two runs that differ only by seed have a deficit of 0 whenever one holds more water
    everywhere; the noise floor takes the larger of the two directions (``summary.ONE_SIDED_FLOORS``).
    """
    candidate = np.asarray(candidate, dtype=np.float64)
    truth = np.asarray(truth, dtype=np.float64)
    if candidate.shape != truth.shape or len(s_edges) != len(truth) + 1:
        raise ValueError(f"volume profiles of {candidate.shape} and {truth.shape} bins for {len(s_edges)} edges")
    total = float(truth.sum())
    if total <= 0:
        nan = float("nan")
        return VolumeComparison(nan, nan, nan, nan)
    deficit = _bin_deficits(candidate, truth, min_truth_volume)
    worst = int(np.argmax(deficit))
    deficit_max = float(deficit[worst])
    centre = 0.5 * (s_edges[worst] + s_edges[worst + 1])
    return VolumeComparison(
        profile_error=float(np.abs(candidate - truth).sum() / total),
        deficit_max=deficit_max,
        deficit_s=float(centre) if deficit_max > 0 else float("nan"),
        total_ratio=float(candidate.sum() / total),
        excess_max=float(_bin_deficits(truth, candidate, min_truth_volume).max()),
    )


def _bin_deficits(candidate: np.ndarray, truth: np.ndarray, min_truth_volume: float) -> np.ndarray:
    """(truth - candidate) / truth per bin the truth fills (at least ``min_truth_volume``), at least 0."""
    filled = truth >= max(min_truth_volume, np.finfo(float).tiny)
    deficit = np.zeros_like(truth)
    deficit[filled] = np.maximum(truth[filled] - candidate[filled], 0.0) / truth[filled]
    return deficit
