"""Flow width and depth along the channel, per s-bin, in the terrain's channel coordinates.

Each particle stands for a cube of water of side a = V^(1/3) (its SPH volume at rest density,
``shape.rest_spacing``), so across the channel it covers [n - a/2, n + a/2] and vertically
[z - a/2, z + a/2]. Percentiles are taken of that *mixture of intervals* rather than of the
particle centres: centres of a lattice filling a slab of width W span only W - a, which would
make a coarse set look narrower than a fine one of the same water.

The width of a bin is the extent of the uniform distribution with the same lower and upper
percentiles (``width_percentiles``, default 5th and 95th): exact for a slab of constant
thickness, robust to a few stray particles. The depth is the top of the same uniform-equivalent
extent of the heights above the centreline bed ``terrain.bed_height(s)``.

Particles in a bend are not weighted by the area Jacobian (1 - curvature * n); for a slab this
shifts the percentile range by well under 1 % at the curvatures of the study terrains.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from riverstudy.metrics.shape import rest_spacing
from riverstudy.terrain.generate import RiverTerrain

BED_SAMPLES_PER_GRID_CELL = 4


@njit(cache=True)
def _mixture_percentiles(values, bounds, wanted, half_width, fractions, out):
    """``out[b]``: the ``fractions`` quantiles of the mixture of uniform distributions on
    [v - half_width, v + half_width] over v in values[bounds[b]:bounds[b + 1]], for every ``wanted`` bin.

    The mixture's CDF is piecewise linear between the sorted interval ends, with slope equal to
    the number of intervals open there; it is integrated exactly, then inverted. The sorted ends are
    the merge of the sorted lower and upper ends (which of two equal ends comes first does not matter:
    the step between them adds exactly 0), the same sequence and running sum as the stable sort of all
    ends in the NumPy formulation this replaced, so the results are the same to the last bit
    (tests/unit/test_metrics_width.py).
    """
    for b in range(bounds.shape[0] - 1):
        if not wanted[b]:
            continue
        start, count = bounds[b], bounds[b + 1] - bounds[b]
        centres = np.sort(values[start:start + count])
        lows = centres - half_width  # both sorted: rounding keeps the order (non-strictly)
        highs = centres + half_width
        ends = np.empty(2 * count)
        mass = np.empty(2 * count)
        opened = closed = 0
        open_count = 0.0
        for i in range(2 * count):
            if closed == count or (opened < count and lows[opened] <= highs[closed]):
                ends[i] = lows[opened]
                step = 1.0
                opened += 1
            else:
                ends[i] = highs[closed]
                step = -1.0
                closed += 1
            mass[i] = 0.0 if i == 0 else mass[i - 1] + open_count * (ends[i] - ends[i - 1])
            open_count += step
        mass /= mass[2 * count - 1]
        out[b] = np.interp(fractions, mass, ends)


def binned_interval_percentiles(values: np.ndarray, bounds: np.ndarray, half_width: float, percentiles,
                                wanted: np.ndarray | None = None) -> np.ndarray:
    """(B, P) percentiles of the mixture of uniform distributions on [v - half_width, v + half_width]
    of each bin's ``values[bounds[b]:bounds[b + 1]]`` (values grouped by bin); NaN for an empty bin
    or one not ``wanted``. ``half_width <= 0``: the percentiles of the values themselves."""
    values = np.ascontiguousarray(values, dtype=np.float64)
    bounds = np.asarray(bounds, dtype=np.int64)
    fractions = np.atleast_1d(np.asarray(percentiles, dtype=np.float64)) / 100.0
    bins = len(bounds) - 1
    wanted = np.ones(bins, dtype=bool) if wanted is None else np.asarray(wanted, dtype=bool)
    wanted = wanted & (np.diff(bounds) > 0)
    out = np.full((bins, len(fractions)), np.nan)
    if half_width <= 0:
        for b in np.flatnonzero(wanted):
            out[b] = np.percentile(values[bounds[b]:bounds[b + 1]], 100.0 * fractions)
        return out
    _mixture_percentiles(values, bounds, wanted, float(half_width), fractions, out)
    return out


def interval_percentiles(centres: np.ndarray, half_width: float, percentiles) -> np.ndarray:
    """Percentiles of the mixture of uniform distributions on [c - half_width, c + half_width]."""
    centres = np.asarray(centres, dtype=np.float64)
    return binned_interval_percentiles(centres, [0, len(centres)], half_width, percentiles)[0]


def _check_percentiles(lower: float, upper: float) -> None:
    if not 0.0 <= lower < upper <= 100.0:
        raise ValueError(f"percentiles must satisfy 0 <= lower < upper <= 100, got {lower}, {upper}")


def _uniform_extent(low, high, lower: float, upper: float):
    """[a, b] of the uniform distribution whose ``lower`` and ``upper`` percentiles are ``low`` and ``high``
    (scalars or arrays)."""
    span = (high - low) / (upper - lower)  # extent per percentile point
    return low - lower * span, high + (100.0 - upper) * span


def equivalent_extent(centres: np.ndarray, half_width: float, lower: float, upper: float) -> tuple[float, float]:
    """[a, b] of the uniform distribution whose ``lower`` and ``upper`` percentiles match the data's."""
    _check_percentiles(lower, upper)
    low, high = interval_percentiles(centres, half_width, [lower, upper])
    start, stop = _uniform_extent(low, high, lower, upper)
    return float(start), float(stop)


def s_bin_edges(terrain: RiverTerrain, bins: int) -> np.ndarray:
    """``bins`` equal s-bins from the emitter to the outlet: where water flows."""
    if bins < 1:
        raise ValueError(f"bins must be >= 1, got {bins}")
    start, stop = terrain.emitter.s, terrain.outlet_s
    if stop <= start:
        raise ValueError(f"outlet s {stop} is not downstream of the emitter s {start}: no channel reach to bin")
    return np.linspace(start, stop, bins + 1)


class ChannelCoordinates:
    """Channel coordinates (s, n) and height above the centreline bed of particle positions."""

    def __init__(self, terrain: RiverTerrain):
        self.terrain = terrain
        # The bed height along s is tabulated once: evaluating the terrain per particle would
        # redo a channel projection for every particle of every frame.
        spacing = terrain.params["grid_spacing"] / BED_SAMPLES_PER_GRID_CELL
        count = max(int(np.ceil(terrain.length / spacing)) + 1, 2)
        self._s_table = np.linspace(0.0, terrain.length, count)
        self._bed_table = terrain.bed_height(self._s_table)

    def bed_height(self, s: np.ndarray) -> np.ndarray:
        return np.interp(s, self._s_table, self._bed_table)

    def __call__(self, positions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        positions = np.asarray(positions, dtype=np.float64)
        s, n = self.terrain.to_channel(positions[:, 0], positions[:, 1])
        return s, n, positions[:, 2] - self.bed_height(s)


@dataclass(frozen=True)
class WidthProfile:
    s_edges: np.ndarray  # (B + 1,)
    width: np.ndarray  # (B,) metres, NaN where too few particles
    depth: np.ndarray  # (B,) metres above the centreline bed
    count: np.ndarray  # (B,) particles per bin

    @property
    def s_centres(self) -> np.ndarray:
        return 0.5 * (self.s_edges[1:] + self.s_edges[:-1])

    @classmethod
    def empty(cls, s_edges: np.ndarray) -> "WidthProfile":
        bins = len(s_edges) - 1
        return cls(s_edges, np.full(bins, np.nan), np.full(bins, np.nan), np.zeros(bins, dtype=np.int64))


def width_profile(s: np.ndarray, n: np.ndarray, height: np.ndarray, particle_radius: float, s_edges: np.ndarray,
                  percentiles, min_particles: int) -> WidthProfile:
    """Wetted width and depth per s-bin from channel coordinates of one particle set."""
    lower, upper = percentiles
    half_cell = 0.5 * rest_spacing(particle_radius)
    bins = len(s_edges) - 1
    index = np.searchsorted(s_edges, s, side="right") - 1
    inside = (index >= 0) & (index < bins)
    index, n, height = index[inside], np.asarray(n)[inside], np.asarray(height)[inside]
    order = np.argsort(index, kind="stable")
    index, n, height = index[order], n[order], height[order]
    bounds = np.searchsorted(index, np.arange(bins + 1))
    count = np.diff(bounds)
    # every bin at once (a loop over the bins in Python cost about as much as the rest of a frame's metrics)
    _check_percentiles(lower, upper)
    wanted = count >= min_particles
    lateral = binned_interval_percentiles(n, bounds, half_cell, [lower, upper], wanted)
    vertical = binned_interval_percentiles(height, bounds, half_cell, [lower, upper], wanted)
    left, right = _uniform_extent(lateral[:, 0], lateral[:, 1], lower, upper)
    width = right - left
    depth = _uniform_extent(vertical[:, 0], vertical[:, 1], lower, upper)[1]
    return WidthProfile(np.asarray(s_edges, dtype=np.float64), width, depth, count)


def ratio_profile(candidate: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Candidate / truth per bin; NaN where either is missing or the truth is zero."""
    candidate = np.asarray(candidate, dtype=np.float64)
    truth = np.asarray(truth, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = candidate / truth
    return np.where(np.isfinite(ratio), ratio, np.nan)


def mean_abs_deviation_from_one(ratio: np.ndarray) -> float:
    """mean |ratio - 1| over the bins where the ratio exists; NaN if none does."""
    ratio = np.asarray(ratio, dtype=np.float64)
    valid = np.isfinite(ratio)
    if not valid.any():
        return float("nan")
    return float(np.abs(ratio[valid] - 1.0).mean())


class ProfileAverage:
    """Mean width and depth per bin over the frames where a bin has water (NaN-aware)."""

    def __init__(self, s_edges: np.ndarray):
        bins = len(s_edges) - 1
        self.s_edges = np.asarray(s_edges, dtype=np.float64)
        self._width = np.zeros(bins)
        self._depth = np.zeros(bins)
        self._frames = np.zeros(bins, dtype=np.int64)

    def add(self, profile: WidthProfile) -> None:
        valid = np.isfinite(profile.width) & np.isfinite(profile.depth)
        self._width[valid] += profile.width[valid]
        self._depth[valid] += profile.depth[valid]
        self._frames[valid] += 1

    def mean(self) -> WidthProfile:
        with np.errstate(divide="ignore", invalid="ignore"):
            width = np.where(self._frames > 0, self._width / self._frames, np.nan)
            depth = np.where(self._frames > 0, self._depth / self._frames, np.nan)
        return WidthProfile(self.s_edges, width, depth, self._frames.copy())
