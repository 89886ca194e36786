"""Method B (paper section 4): group particles along the flow, fit per-group PCA transforms, blend.

Plain-array science only; streaming over files lives in ``sequence.py``, the CLI in ``cli.py``.
``PcaSettings`` is the ``method_b`` config section; ``FitOptions`` what the fit needs of it, in
metres for the particle radius of the reference.

Steps (the paper's numbering, section 4)
----------------------------------------
1. **Grouping** (4.1). Every particle gets a scalar *grouping coordinate* q: the straight-line
   distance from the emitter (method B) or the arc length s along the channel centerline
   (variant B-flow). Reference and target are binned separately into the same number G of
   groups over each set's own q range, equal width in q (default) or equal count. The
   range is quantile-trimmed (``range_trim`` of the particles at each end left out, to the
   fine bin): the particles beyond it join the end groups, so a few stray particles far
   from the water do not move every equal-width border.
   Statistics are accumulated as per-group sums (count, sum q, sum p, sum p p^T), so frames
   can be streamed and superimposed (Figure 3(b)) without holding them. For streaming, the
   sums are first collected in fine bins of width ``quantum`` (a fraction of the particle
   radius) and the fine bins are then merged into groups: group borders fall on fine-bin
   borders, exact to ``quantum`` — no subsampling, no randomness.
2. **Mean trajectory** (4.2.1): the polyline through the group centroids in group order; the
   tangent at a centroid is the normalised sum of the unit directions of its two segments.
   B-flow takes the tangent from the channel centerline at the group's mean s instead.
   The perpendicular plane gets the 2D frame (lateral, up'): lateral = normalise(z x t),
   up' = t x lateral.
3. **PCA** (4.2.2-3) of the group covariance projected onto that plane. Axis 1 is the principal
   direction closer to the lateral direction, with a non-negative lateral component; axis 2 =
   t x axis 1. The rule depends only on the group's own tangent, so reference, target and
   neighbouring groups never disagree in order or sign (a river cross-section is "wide
   along lateral, shallow along up", and a 90 degree roll would put the free surface on the
   side). Axis 1 is therefore not necessarily the larger-variance axis.
4. **Transform** (equation 2) M_i = T_t S_i R_i T_r: with F = [t, a1, a2] as columns,
   M_i p = c_t + F_t diag(s_t, s_1, s_2) F_r^T (p - c_r), s_k = sigma_t,k / sigma_r,k and
   s_t = 1 (``unit``) or the ratio of group spacings (``spacing_ratio``: |c_{i+1} - c_{i-1}| / 2,
   one-sided at the ends). det(S_i) = s_t s_1 s_2 is the group's volume ratio.
5. **Blending** (4.2.5): a particle uses the matrices of its own group and of the adjacent group
   on its side, weighted linearly by its distance *in q* to the two groups' mean q. The map is
   therefore piecewise linear in q between consecutive group nodes and continuous everywhere
   (Euclidean 3D distances to the centroids would make it jump where the choice of neighbour
   flips). Beyond the first/last node the end matrix is used unchanged. Velocities are mapped
   by the blended linear part (the gradient of the weights is neglected).

Degenerate cases (flags in ``GroupFit.flags`` and in the stage's diagnostics; never NaN)
------------------------------------------------------------------------------------------
====================  =============================================  =========================================
case                  detected when                                  behaviour
====================  =============================================  =========================================
``empty``             a group holds no particle (reference or        no node for this group: its transform is
                      target)                                        interpolated in q from the neighbouring
                                                                     valid groups (end groups: copied)
``too_few``           0 < count < ``min_group_particles``            same as ``empty``
``zero_variance``     a principal std dev <= ``min_std`` (reference  scale 1 along that axis
                      or target)
``scale_clamped``     a scale outside [1/limit, limit]               clamped to the limit
``isotropic``         the two principal std devs differ by less      axes = the plane frame (lateral, up'),
                      than ``isotropy_tolerance`` (relative)         std devs measured along them
``diagonal_axes``     axis 1 is more than 40 degrees from lateral    reported only (order may be ambiguous)
``fold_back``         the two segments at a centroid point in        reported; tangent replaced by the chord
                      opposite directions (negative dot product)     over a widening window of centroids
``vertical_tangent``  the tangent is (nearly) vertical               lateral taken from the previous group
``no_spacing``        ``spacing_ratio`` with a single valid group    tangent scale 1
``non_monotone``      a group's mean q is not above the previous     not a node (as ``too_few``); only possible
                      valid group's (pooled per-frame statistics)    when frames are pooled for smoothing
range mismatch        reference and target q ranges differ by more   each set binned over its own range
                      than ``range_tolerance`` of the reference      (reported by ``range_report``)
                      range
zero-width range      every particle of a set at one q (within one   all in the first group, the others empty
                      fine bin)
no valid group        every group is empty or too small              ``ValueError`` (nothing is written)
====================  =============================================  =========================================

A single group (G = 1) has no polyline: its tangent is the dominant principal axis of the
3D covariance, oriented away from the statistics' origin (the emitter), which makes G = 1
the global PCA alignment of the two clouds.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numba import njit, prange

from riverstudy.config import default_config

UP = np.array([0.0, 0.0, 1.0])
# Relative length below which a direction is treated as undefined (normalisation guard).
DIRECTION_EPS = 1e-9
# Axis 1 further than this from the lateral direction makes the axis order ambiguous.
DIAGONAL_AXES_DEGREES = 40.0

# What the fit did about each flag (the module docstring's table, for diagnostics files).
FLAG_ACTIONS = {
    "empty": "group has no particle in one set: transform interpolated in q from the neighbouring valid groups",
    "too_few": "group has fewer than min_group_particles in one set: transform interpolated from neighbouring "
               "valid groups",
    "zero_variance": "a principal std dev is <= min_std: scale 1 along that axis",
    "scale_clamped": "a scale was outside [1/scale_limit, scale_limit]: clamped",
    "isotropic": "cross-section nearly round: axes taken from the plane frame (lateral, up')",
    "diagonal_axes": "axis 1 more than 40 degrees from lateral: reported only",
    "fold_back": "mean trajectory folds back at this centroid: tangent replaced by a wider chord",
    "vertical_tangent": "tangent nearly vertical: lateral direction taken from the previous group",
    "no_spacing": "spacing_ratio undefined (single valid group): tangent scale 1",
    "non_monotone": "pooled mean q not increasing: group dropped as a node, transform interpolated",
}


@dataclass(frozen=True)
class FitOptions:
    """The ``method_b`` knobs the fit needs, in metres where they are lengths.

    The defaults are the schema's (a unit test holds them equal); ``min_std`` has none, since
    the schema gives it in particle radii (``min_std_dev``).
    """

    min_std: float  # std devs at or below this (m) count as zero
    tangent_scale: str = "unit"  # "unit" | "spacing_ratio"
    min_group_particles: int = 10
    scale_limit: float = 10.0
    isotropy_tolerance: float = 0.05

    @classmethod
    def from_config(cls, method_b: dict, particle_radius: float) -> "FitOptions":
        return PcaSettings.from_config(method_b).fit_options(particle_radius)


@dataclass(frozen=True)
class PcaSettings:
    """The ``method_b`` config section; lengths in particle radii of the set they apply to."""

    groups: int  # G, the same for reference and target
    binning: str  # "equal_width" | "equal_count"
    grouping: str  # "all_frames" (superimposed, one fit) | "per_frame"
    smoothing_window: int  # per_frame: statistics pooled over this many frames
    tangent_scale: str
    min_group_particles: int
    bin_quantum: float  # fine-bin width of the streamed grouping
    min_std_dev: float  # zero-variance threshold, reference particle radii
    scale_limit: float
    isotropy_tolerance: float
    range_tolerance: float  # reference/target grouping ranges differing by more are a mismatch
    range_trim: float  # fraction of each set left out at each end of its q range for the borders

    @classmethod
    def from_config(cls, method_b: dict) -> "PcaSettings":
        m = method_b
        return cls(
            groups=int(m["groups"]), binning=m["binning"], grouping=m["grouping"],
            smoothing_window=int(m["smoothing_window"]), tangent_scale=m["tangent_scale"],
            min_group_particles=int(m["min_group_particles"]), bin_quantum=float(m["bin_quantum"]),
            min_std_dev=float(m["min_std_dev"]), scale_limit=float(m["scale_limit"]),
            isotropy_tolerance=float(m["isotropy_tolerance"]), range_tolerance=float(m["range_tolerance"]),
            range_trim=float(m["range_trim"]),
        )

    @classmethod
    def defaults(cls, **keys) -> "PcaSettings":
        """The config's ``method_b`` (schema defaults), with ``keys`` overridden and validated."""
        return cls.from_config(default_config({"method_b": keys})["method_b"])

    def fit_options(self, particle_radius: float) -> FitOptions:
        """The fit's options for a reference of ``particle_radius`` (lengths to metres)."""
        return FitOptions(
            min_std=self.min_std_dev * float(particle_radius),
            tangent_scale=self.tangent_scale,
            min_group_particles=self.min_group_particles,
            scale_limit=self.scale_limit,
            isotropy_tolerance=self.isotropy_tolerance,
        )

    def bin_width(self, particle_radius: float) -> float:
        """The fine-bin width (m) of the streamed grouping of a set of ``particle_radius``."""
        return self.bin_quantum * particle_radius


# ---------------------------------------------------------------------------- grouping
def group_indices(coordinate: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Group index of each value for ascending ``edges`` (G+1,); values outside go to the end groups.

    Group g holds edges[g] <= q < edges[g+1]; the last group also holds q == edges[G].
    """
    n_groups = len(edges) - 1
    if n_groups < 1:
        raise ValueError(f"group edges need at least 2 entries, got {len(edges)}")
    return np.clip(np.searchsorted(edges, coordinate, side="right") - 1, 0, n_groups - 1)


def equal_width_edges(q_min: float, q_max: float, n_groups: int) -> np.ndarray:
    return np.linspace(q_min, q_max, n_groups + 1)


@dataclass
class GroupSums:
    """Sufficient statistics of G groups; positions are relative to ``origin`` (precision)."""

    origin: np.ndarray  # (3,)
    count: np.ndarray  # (G,)
    sum_coordinate: np.ndarray  # (G,)
    sum_position: np.ndarray  # (G, 3)
    sum_outer: np.ndarray  # (G, 3, 3)

    @classmethod
    def zeros(cls, n_groups: int, origin: np.ndarray) -> "GroupSums":
        return cls(
            np.asarray(origin, dtype=np.float64).copy(),
            np.zeros(n_groups),
            np.zeros(n_groups),
            np.zeros((n_groups, 3)),
            np.zeros((n_groups, 3, 3)),
        )

    def __len__(self) -> int:
        return len(self.count)

    def add_into(self, target: "GroupSums", index: np.ndarray) -> None:
        """Add these sums onto rows ``index`` of ``target`` (same origin)."""
        np.add.at(target.count, index, self.count)
        np.add.at(target.sum_coordinate, index, self.sum_coordinate)
        np.add.at(target.sum_position, index, self.sum_position)
        np.add.at(target.sum_outer, index, self.sum_outer)

    def merged(self, labels: np.ndarray, n_groups: int) -> "GroupSums":
        """Rows summed by label (fine bins -> groups)."""
        out = GroupSums.zeros(n_groups, self.origin)
        self.add_into(out, labels)
        return out

    def __add__(self, other: "GroupSums") -> "GroupSums":
        if not np.array_equal(self.origin, other.origin) or len(self) != len(other):
            raise ValueError("pooled group sums need the same origin and number of groups")
        return GroupSums(
            self.origin,
            self.count + other.count,
            self.sum_coordinate + other.sum_coordinate,
            self.sum_position + other.sum_position,
            self.sum_outer + other.sum_outer,
        )

    # Statistics; rows with no particle are zero (undefined), check ``count``.
    def mean_coordinate(self) -> np.ndarray:
        return self.sum_coordinate / np.maximum(self.count, 1.0)

    def centroids(self) -> np.ndarray:
        return self.origin + self.sum_position / np.maximum(self.count, 1.0)[:, None]

    def covariances(self) -> np.ndarray:
        count = np.maximum(self.count, 1.0)[:, None, None]
        mean = self.sum_position / count[:, :, 0]
        cov = self.sum_outer / count - mean[:, :, None] * mean[:, None, :]
        cov = 0.5 * (cov + np.swapaxes(cov, 1, 2))
        cov[self.count == 0] = 0.0
        return cov


def group_sums(points: np.ndarray, coordinate: np.ndarray, labels: np.ndarray, n_groups: int,
               origin: np.ndarray) -> GroupSums:
    """Per-label sums of count, coordinate, position and outer product."""
    rel = np.asarray(points, dtype=np.float64) - origin
    labels = np.asarray(labels, dtype=np.int64)
    count = np.bincount(labels, minlength=n_groups).astype(np.float64)
    sum_coordinate = np.bincount(labels, weights=coordinate, minlength=n_groups)
    sum_position = np.column_stack([np.bincount(labels, weights=rel[:, k], minlength=n_groups) for k in range(3)])
    sum_outer = np.empty((n_groups, 3, 3))
    for a in range(3):
        for b in range(a, 3):
            column = np.bincount(labels, weights=rel[:, a] * rel[:, b], minlength=n_groups)
            sum_outer[:, a, b] = column
            sum_outer[:, b, a] = column
    return GroupSums(np.asarray(origin, dtype=np.float64).copy(), count, sum_coordinate, sum_position, sum_outer)


def group_statistics(points: np.ndarray, groups: np.ndarray, n_groups: int):
    """(centroids (G,3), covariances (G,3,3), counts (G,)) of labelled points; zeros for empty groups."""
    points = np.asarray(points, dtype=np.float64)
    origin = points.mean(axis=0) if len(points) else np.zeros(3)
    sums = group_sums(points, np.zeros(len(points)), groups, n_groups, origin)
    centroids = np.where(sums.count[:, None] > 0, sums.centroids(), 0.0)
    return centroids, sums.covariances(), sums.count.astype(np.int64)


@dataclass
class GroupStatistics:
    """One set's groups: bin edges in q, the sums, and the q range the bins cover."""

    edges: np.ndarray  # (G+1,)
    sums: GroupSums
    coordinate_range: tuple[float, float]

    @property
    def n_groups(self) -> int:
        return len(self.sums)

    @property
    def counts(self) -> np.ndarray:
        return self.sums.count.astype(np.int64)

    @property
    def centroids(self) -> np.ndarray:
        return self.sums.centroids()

    @property
    def covariances(self) -> np.ndarray:
        return self.sums.covariances()

    @property
    def mean_coordinate(self) -> np.ndarray:
        """Mean q of each group; the bin centre where a group is empty."""
        centre = 0.5 * (self.edges[:-1] + self.edges[1:])
        return np.where(self.sums.count > 0, self.sums.mean_coordinate(), centre)


def pool_statistics(stats: list[GroupStatistics], centre: int) -> GroupStatistics:
    """Pooled sums of several frames' groups (per-frame smoothing); edges of frame ``centre``."""
    total = stats[0].sums
    for item in stats[1:]:
        total = total + item.sums
    low = min(item.coordinate_range[0] for item in stats)
    high = max(item.coordinate_range[1] for item in stats)
    return GroupStatistics(stats[centre].edges, total, (low, high))


class BinnedSums:
    """Streamed accumulation of a point set in fine q bins of width ``quantum``.

    ``add`` may be called once per frame; ``groups`` merges the fine bins into G groups. The
    fine bins are sparse (only occupied bins are stored), so stray particles far away cost
    nothing.
    """

    def __init__(self, quantum: float, origin: np.ndarray):
        if not quantum > 0:
            raise ValueError(f"fine-bin width must be > 0, got {quantum}")
        self.quantum = float(quantum)
        self.origin = np.asarray(origin, dtype=np.float64).copy()
        self.keys = np.zeros(0, dtype=np.int64)
        self.sums = GroupSums.zeros(0, self.origin)
        self.q_min = np.inf
        self.q_max = -np.inf

    @property
    def total(self) -> int:
        return int(self.sums.count.sum())

    def add(self, points: np.ndarray, coordinate: np.ndarray) -> None:
        coordinate = np.asarray(coordinate, dtype=np.float64)
        if len(coordinate) == 0:
            return
        scaled = np.floor(coordinate / self.quantum)
        if not np.all(np.abs(scaled) < 2.0**62):
            raise ValueError(
                f"grouping coordinates up to {np.abs(coordinate).max():.3g} m are not finite or too large for "
                f"fine bins of {self.quantum:.3g} m (method_b.bin_quantum)"
            )
        keys, labels = np.unique(scaled.astype(np.int64), return_inverse=True)
        new = group_sums(points, coordinate, labels.ravel(), len(keys), self.origin)
        all_keys = np.union1d(self.keys, keys)
        merged = GroupSums.zeros(len(all_keys), self.origin)
        self.sums.add_into(merged, np.searchsorted(all_keys, self.keys))
        new.add_into(merged, np.searchsorted(all_keys, keys))
        self.keys, self.sums = all_keys, merged
        self.q_min = min(self.q_min, float(coordinate.min()))
        self.q_max = max(self.q_max, float(coordinate.max()))

    def trimmed_range(self, trim: float) -> tuple[float, float]:
        """The q range without the ``trim`` fraction of the particles at each end, to the fine bin.

        The lower end is the lower border of the fine bin holding rank ``trim * total``, the
        upper end the upper border of the bin holding rank ``(1 - trim) * total``, both within
        [q_min, q_max]; ``trim`` 0 gives exactly [q_min, q_max].
        """
        if not 0.0 <= trim < 0.5:
            raise ValueError(f"method_b.range_trim {trim} is not allowed; allowed: 0 <= range_trim < 0.5")
        if trim == 0.0:
            return self.q_min, self.q_max
        cumulative = np.cumsum(self.sums.count)
        total = cumulative[-1]
        first = int(np.searchsorted(cumulative, trim * total, side="right"))
        last = int(np.searchsorted(cumulative, (1.0 - trim) * total, side="left"))
        first, last = min(first, len(self.keys) - 1), min(max(last, first), len(self.keys) - 1)
        low = max(self.q_min, float(self.keys[first]) * self.quantum)
        high = min(self.q_max, float(self.keys[last] + 1) * self.quantum)
        return low, max(high, low)

    def groups(self, n_groups: int, binning: str, trim: float = 0.0) -> GroupStatistics:
        """Merge the fine bins into ``n_groups`` groups, ``equal_width`` or ``equal_count``.

        ``trim``: the fraction of particles at each end of the q range left out when placing the
        borders (``trimmed_range``); fine bins beyond the trimmed range join the end groups.
        """
        if self.total == 0:
            raise ValueError("cannot group an empty particle set")
        q_low, q_high = self.trimmed_range(trim)
        if binning == "equal_width":
            if q_high - q_low < self.quantum:
                # Zero-width range (every particle at one q): all in the first group, the rest
                # empty, the same way for reference and target.
                labels = np.zeros(len(self.keys), dtype=np.int64)
            else:
                centres = np.clip((self.keys + 0.5) * self.quantum, q_low, q_high)
                labels = group_indices(centres, equal_width_edges(q_low, q_high, n_groups))
        elif binning == "equal_count":
            # A fine bin goes to the group its middle rank falls in, so counts are equal up to
            # one fine bin's population and groups stay contiguous in q.
            counts = self.sums.count
            middle = np.cumsum(counts) - 0.5 * counts
            labels = np.minimum((middle * n_groups / counts.sum()).astype(np.int64), n_groups - 1)
        else:
            raise ValueError(f"binning {binning!r} is not allowed; allowed: equal_width, equal_count")
        return GroupStatistics(self._edges(labels, n_groups, q_low, q_high), self.sums.merged(labels, n_groups),
                               (q_low, q_high))

    def _edges(self, labels: np.ndarray, n_groups: int, q_low: float, q_high: float) -> np.ndarray:
        # Lower border of each group = lower border of its first fine bin; an empty group
        # gets zero width at the next group's border. The outer borders are the (trimmed)
        # range's ends: particles beyond them belong to the end groups.
        first = np.searchsorted(labels, np.arange(n_groups), side="left")
        starts = np.append(self.keys, self.keys[-1] + 1)[first] * self.quantum
        edges = np.append(starts, q_high)
        edges[0] = q_low
        return np.clip(np.maximum.accumulate(edges), q_low, q_high)


def set_statistics(points: np.ndarray, coordinate: np.ndarray, n_groups: int, binning: str = "equal_width",
                   origin: np.ndarray | None = None, quantum: float | None = None,
                   trim: float = 0.0) -> GroupStatistics:
    """Groups of one in-memory point set: a ``BinnedSums`` with a single ``add``.

    ``quantum`` defaults to 1e-4 of a group's width, i.e. effectively exact borders; ``trim``
    is ``BinnedSums.groups``'s (0: borders over the full range).
    """
    coordinate = np.asarray(coordinate, dtype=np.float64)
    if quantum is None:
        span = float(np.ptp(coordinate)) if len(coordinate) else 0.0
        magnitude = float(np.abs(coordinate).max()) if len(coordinate) else 0.0
        quantum = max(span / (n_groups * 1e4), 1e-9 * magnitude, 1e-12)
    sums = BinnedSums(quantum, np.zeros(3) if origin is None else origin)
    sums.add(points, coordinate)
    return sums.groups(n_groups, binning, trim)


def valid_groups(ref_counts: np.ndarray, tgt_counts: np.ndarray, min_particles: int) -> np.ndarray:
    return (np.asarray(ref_counts) >= min_particles) & (np.asarray(tgt_counts) >= min_particles)


def range_report(ref_range: tuple[float, float], tgt_range: tuple[float, float], tolerance: float) -> dict:
    """How far the two q ranges differ, relative to the reference range."""
    span = max(ref_range[1] - ref_range[0], 1e-300)
    difference = max(abs(ref_range[0] - tgt_range[0]), abs(ref_range[1] - tgt_range[1])) / span
    return {
        "reference": [float(ref_range[0]), float(ref_range[1])],
        "target": [float(tgt_range[0]), float(tgt_range[1])],
        "relative_difference": float(difference),
        "mismatch": bool(difference > tolerance),
        "action": "each set binned over its own range",
    }


# ------------------------------------------------------------------------------ frames
def _normalise(vectors: np.ndarray, scale: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Unit vectors and a mask of rows that had a usable length (others are zero)."""
    length = np.linalg.norm(vectors, axis=-1)
    ok = length > DIRECTION_EPS * max(scale, 1e-300)
    unit = np.where(ok[..., None], vectors / np.where(ok, length, 1.0)[..., None], 0.0)
    return unit, ok


def _dominant_axis(covariance: np.ndarray) -> np.ndarray:
    _, vectors = np.linalg.eigh(covariance)
    return vectors[:, -1]


def trajectory_tangents(centroids: np.ndarray, covariances: np.ndarray | None = None,
                        origin: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Unit tangents (K,3) of the polyline through ``centroids`` (in order) and fold-back flags (K,).

    A centroid folds back when its two segments point in opposite directions; its tangent is
    then the chord c_{k+w} - c_{k-w} for the smallest window w that gives a direction agreeing
    with the overall course (first to last centroid). Zero-length segments borrow the nearest
    usable one. A single centroid uses the dominant axis of its covariance, pointing away
    from ``origin``.
    """
    centroids = np.asarray(centroids, dtype=np.float64)
    count = len(centroids)
    if count == 0:
        raise ValueError("the mean trajectory needs at least one centroid")
    scale = float(np.ptp(centroids, axis=0).max()) if count > 1 else 1.0
    fold = np.zeros(count, dtype=bool)
    origin = np.zeros(3) if origin is None else np.asarray(origin, dtype=np.float64)
    if count == 1 or scale <= 0.0:
        axis = _dominant_axis(covariances[0]) if covariances is not None else np.array([1.0, 0.0, 0.0])
        away = centroids[0] - origin
        if axis @ away < 0 or (abs(axis @ away) == 0 and axis[np.argmax(np.abs(axis))] < 0):
            axis = -axis
        return np.repeat(axis[None, :], count, axis=0), fold
    segments, usable = _normalise(np.diff(centroids, axis=0), scale)
    if not usable.all():
        # Borrow the nearest usable segment direction (there is one: scale > 0).
        good = np.flatnonzero(usable)
        nearest = good[np.abs(np.arange(len(segments))[:, None] - good[None, :]).argmin(axis=1)]
        segments = segments[nearest]
    before = np.vstack([segments[:1], segments])
    after = np.vstack([segments, segments[-1:]])
    fold[1:-1] = np.einsum("ij,ij->i", before[1:-1], after[1:-1]) < 0.0
    tangents, ok = _normalise(before + after)
    course, course_ok = _normalise(centroids[-1] - centroids[0], scale)
    for k in np.flatnonzero(fold | ~ok):
        tangents[k] = _chord_tangent(centroids, k, course if course_ok else None, scale)
    return tangents, fold


def _chord_tangent(centroids: np.ndarray, k: int, course: np.ndarray | None, scale: float) -> np.ndarray:
    last = len(centroids) - 1
    for window in range(1, last + 1):
        chord, ok = _normalise(centroids[min(k + window, last)] - centroids[max(k - window, 0)], scale)
        if ok and (course is None or chord @ course > 0.0):
            return chord
    return course if course is not None else np.array([1.0, 0.0, 0.0])


def plane_frames(tangents: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """2D frames (K,2,3) = (lateral, up') of the planes perpendicular to ``tangents``; vertical flags.

    lateral = normalise(z x t) (left of the flow for a horizontal tangent), up' = t x lateral.
    For a (nearly) vertical tangent the previous group's lateral, made perpendicular, is used.
    """
    tangents = np.asarray(tangents, dtype=np.float64)
    lateral, ok = _normalise(np.cross(UP, tangents))
    vertical = ~ok
    fallback = np.array([0.0, 1.0, 0.0])
    for k in np.flatnonzero(vertical):
        guess = lateral[k - 1] if k > 0 else fallback
        guess = guess - (guess @ tangents[k]) * tangents[k]
        unit, good = _normalise(guess)
        if not good:
            unit, _ = _normalise(np.cross(tangents[k], np.array([1.0, 0.0, 0.0])))
        lateral[k] = unit
    up = np.cross(tangents, lateral)
    return np.stack([lateral, up], axis=1), vertical


def channel_tangents(terrain, s: np.ndarray) -> np.ndarray:
    """Unit horizontal centerline tangents (K,3) of a terrain at arc lengths s (B-flow)."""
    _, tangent, _ = terrain.centerline_frame(np.asarray(s, dtype=np.float64))
    return np.column_stack([tangent, np.zeros(len(tangent))])


def principal_axes(covariances: np.ndarray, tangents: np.ndarray, planes: np.ndarray,
                   isotropy_tolerance: float):
    """PCA of each covariance projected onto its plane.

    Returns axes (K,2,3) = (axis 1, axis 2) in 3D, std devs (K,2) along them, isotropic (K,)
    and diagonal (K,) flags. Axis 1 is the principal direction closer to the plane's lateral
    direction, sign chosen so its lateral component is non-negative; axis 2 = t x axis 1.
    """
    count = len(covariances)
    axes = np.empty((count, 2, 3))
    std = np.empty((count, 2))
    isotropic = np.zeros(count, dtype=bool)
    diagonal = np.zeros(count, dtype=bool)
    cos_limit = np.cos(np.radians(DIAGONAL_AXES_DEGREES))
    for k in range(count):
        basis = planes[k]  # rows: lateral, up'
        projected = basis @ covariances[k] @ basis.T
        values, vectors = np.linalg.eigh(0.5 * (projected + projected.T))
        values = np.maximum(values, 0.0)
        spread = np.sqrt(values)
        if spread[1] - spread[0] <= isotropy_tolerance * spread[1] or spread[1] == 0.0:
            isotropic[k] = True
            direction = np.array([1.0, 0.0])
            std[k] = np.sqrt(np.maximum(np.diag(projected), 0.0))
        else:
            # Larger |lateral component| wins; at an exact tie the larger variance does.
            first = 1 if abs(vectors[0, 1]) >= abs(vectors[0, 0]) else 0
            direction = vectors[:, first] * (1.0 if vectors[0, first] >= 0.0 else -1.0)
            std[k] = [spread[first], spread[1 - first]]
            diagonal[k] = direction[0] < cos_limit
        axis1 = direction[0] * basis[0] + direction[1] * basis[1]
        axis1 /= np.linalg.norm(axis1)
        axes[k, 0] = axis1
        axes[k, 1] = np.cross(tangents[k], axis1)
    return axes, std, isotropic, diagonal


def group_spacings(centroids: np.ndarray) -> np.ndarray:
    """|c_{k+1} - c_{k-1}| / 2 along the polyline, one-sided at the ends (K,); zeros if K == 1."""
    count = len(centroids)
    if count < 2:
        return np.zeros(count)
    step = np.linalg.norm(np.diff(centroids, axis=0), axis=1)
    spacing = np.empty(count)
    spacing[0], spacing[-1] = step[0], step[-1]
    spacing[1:-1] = 0.5 * (step[:-1] + step[1:])
    return spacing


# --------------------------------------------------------------------------- transforms
def frame_matrices(tangents: np.ndarray, axes: np.ndarray) -> np.ndarray:
    """(K,3,3) frames with rows (tangent, axis 1, axis 2)."""
    return np.concatenate([tangents[:, None, :], axes], axis=1)


def group_transforms(ref_centroids, ref_frames, tgt_centroids, tgt_frames, scales) -> np.ndarray:
    """Equation 2 for K groups: M = T_t S R T_r as (K,4,4) homogeneous matrices.

    Frames are (K,3,3) with rows (tangent, axis 1, axis 2); ``scales`` (K,3) along them in the
    target frame. The linear part is F_t^T diag(scales) F_r (row frames), the offset
    c_t - L c_r.
    """
    linear = np.einsum("kji,kj,kjl->kil", tgt_frames, scales, ref_frames)
    matrices = np.zeros((len(scales), 4, 4))
    matrices[:, :3, :3] = linear
    matrices[:, :3, 3] = tgt_centroids - np.einsum("kij,kj->ki", linear, ref_centroids)
    matrices[:, 3, 3] = 1.0
    return matrices


def axis_scales(ref_std: np.ndarray, tgt_std: np.ndarray, options: FitOptions):
    """Per-axis std-dev ratios (K,2) and (zero_variance, clamped) flags (K,)."""
    zero = (ref_std <= options.min_std) | (tgt_std <= options.min_std)
    ratio = np.where(zero, 1.0, tgt_std / np.where(zero, 1.0, ref_std))
    limit = options.scale_limit
    clamped = (ratio > limit) | (ratio < 1.0 / limit)
    return np.clip(ratio, 1.0 / limit, limit), zero.any(axis=1), clamped.any(axis=1)


# ------------------------------------------------------------------------------ blending
def blend_weights(coordinate: np.ndarray, node_coordinate: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lower node index (N,) and weight of the upper node (N,) for piecewise-linear blending in q.

    Between consecutive nodes the weight is the distance to the lower node over the node
    spacing; below the first node / above the last one the end node alone is used.
    With a single node, index 0 and weight 0 (the caller pads the matrices).
    """
    nodes = np.asarray(node_coordinate, dtype=np.float64)
    q = np.asarray(coordinate, dtype=np.float64)
    if len(nodes) < 2:
        return np.zeros(len(q), dtype=np.int64), np.zeros(len(q))
    lower = np.clip(np.searchsorted(nodes, q, side="right") - 1, 0, len(nodes) - 2)
    gap = nodes[lower + 1] - nodes[lower]
    weight = np.where(gap > 0, (q - nodes[lower]) / np.where(gap > 0, gap, 1.0), 0.0)
    return lower, np.clip(weight, 0.0, 1.0)


def interpolate_nodes(coordinate: np.ndarray, node_coordinate: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Node values (K, ...) interpolated at ``coordinate`` the way particles are blended."""
    values = np.asarray(values, dtype=np.float64)
    if len(values) == 1:
        return np.repeat(values, len(coordinate), axis=0)
    lower, weight = blend_weights(coordinate, node_coordinate)
    shape = (-1,) + (1,) * (values.ndim - 1)
    return (1.0 - weight).reshape(shape) * values[lower] + weight.reshape(shape) * values[lower + 1]


@njit(cache=True, parallel=True, fastmath=True)
def _apply_blended(points, velocities, lower, weight, matrices, out_points, out_velocities):
    for i in prange(points.shape[0]):
        k = lower[i]
        w = weight[i]
        for r in range(3):
            position = (1.0 - w) * matrices[k, r, 3] + w * matrices[k + 1, r, 3]
            velocity = 0.0
            for c in range(3):
                linear = (1.0 - w) * matrices[k, r, c] + w * matrices[k + 1, r, c]
                position += linear * points[i, c]
                velocity += linear * velocities[i, c]
            out_points[i, r] = position
            out_velocities[i, r] = velocity


def blend_transform(points: np.ndarray, coordinate: np.ndarray, node_coordinate: np.ndarray,
                    matrices: np.ndarray, velocities: np.ndarray | None = None):
    """Transform points (N,3) by the matrices (K,4,4) of the two bracketing nodes, blended in q.

    Returns (new points, new velocities); velocities are mapped by the blended linear part.
    """
    points = np.ascontiguousarray(points, dtype=np.float64)
    velocities = np.zeros_like(points) if velocities is None else np.ascontiguousarray(velocities, dtype=np.float64)
    matrices = np.ascontiguousarray(matrices, dtype=np.float64)
    if len(matrices) == 0:
        raise ValueError("blending needs at least one group transform")
    lower, weight = blend_weights(coordinate, node_coordinate)
    if len(matrices) == 1:
        matrices = np.concatenate([matrices, matrices])
    out_points = np.empty_like(points)
    out_velocities = np.empty_like(velocities)
    _apply_blended(points, velocities, lower, weight, matrices, out_points, out_velocities)
    return out_points, out_velocities


# ------------------------------------------------------------------------- the whole fit
@dataclass
class GroupFit:
    """Per-group result of one fit (all G groups; invalid ones interpolated from valid nodes)."""

    valid: np.ndarray  # (G,) bool: group is a blending node
    node_coordinate: np.ndarray  # (K,) reference mean q of the valid groups
    node_matrices: np.ndarray  # (K,4,4)
    matrices: np.ndarray  # (G,4,4)
    ref_coordinate: np.ndarray  # (G,) reference mean q (bin centre if empty)
    tgt_coordinate: np.ndarray  # (G,)
    ref_counts: np.ndarray
    tgt_counts: np.ndarray
    ref_centroids: np.ndarray  # (G,3)
    tgt_centroids: np.ndarray
    ref_frames: np.ndarray  # (G,3,3) rows tangent, axis 1, axis 2
    tgt_frames: np.ndarray
    ref_std: np.ndarray  # (G,2) along axis 1, axis 2
    tgt_std: np.ndarray
    scales: np.ndarray  # (G,3) tangent, axis 1, axis 2
    det_s: np.ndarray  # (G,)
    flags: list[set[str]] = field(default_factory=list)
    ref_edges: np.ndarray | None = None
    tgt_edges: np.ndarray | None = None

    def flag_groups(self) -> dict[str, list[int]]:
        """Group indices per flag (only flags that occur)."""
        out: dict[str, list[int]] = {}
        for index, flags in enumerate(self.flags):
            for name in sorted(flags):
                out.setdefault(name, []).append(index)
        return out

    def apply(self, points: np.ndarray, coordinate: np.ndarray, velocities: np.ndarray | None = None):
        return blend_transform(points, coordinate, self.node_coordinate, self.node_matrices, velocities)


def _frames(stats: GroupStatistics, valid: np.ndarray, terrain, options: FitOptions):
    """Tangents, PCA axes, std devs and flags of one set's valid groups."""
    centroids = stats.centroids[valid]
    covariances = stats.covariances[valid]
    if terrain is None:
        tangents, fold = trajectory_tangents(centroids, covariances, stats.sums.origin)
    else:
        tangents = channel_tangents(terrain, stats.mean_coordinate[valid])
        fold = np.zeros(len(tangents), dtype=bool)
    planes, vertical = plane_frames(tangents)
    axes, std, isotropic, diagonal = principal_axes(covariances, tangents, planes, options.isotropy_tolerance)
    flags = {"fold_back": fold, "vertical_tangent": vertical, "isotropic": isotropic, "diagonal_axes": diagonal}
    return centroids, frame_matrices(tangents, axes), std, flags


def fit_transforms(ref: GroupStatistics, tgt: GroupStatistics, options: FitOptions,
                   ref_terrain=None, tgt_terrain=None) -> GroupFit:
    """Fit method B's per-group transforms between reference and target groups.

    With terrains (B-flow, q = arc length s of each terrain) the tangents come from the
    channel centerlines; without, from the mean trajectories.
    """
    if ref.n_groups != tgt.n_groups:
        raise ValueError(f"reference has {ref.n_groups} groups but target has {tgt.n_groups}")
    n_groups = ref.n_groups
    valid = valid_groups(ref.counts, tgt.counts, options.min_group_particles)
    non_monotone = _drop_non_monotone(valid, ref.mean_coordinate)
    if not valid.any():
        raise ValueError(
            f"no group holds at least method_b.min_group_particles = {options.min_group_particles} particles "
            f"in both sets (reference counts {ref.counts.tolist()}, target counts {tgt.counts.tolist()}); "
            "use fewer groups or a smaller minimum"
        )
    ref_c, ref_f, ref_std, ref_flags = _frames(ref, valid, ref_terrain, options)
    tgt_c, tgt_f, tgt_std, tgt_flags = _frames(tgt, valid, tgt_terrain, options)
    cross, zero, clamped = axis_scales(ref_std, tgt_std, options)
    tangent_scale = np.ones(len(ref_c))
    no_spacing = np.zeros(len(ref_c), dtype=bool)
    if options.tangent_scale == "spacing_ratio":
        ref_spacing, tgt_spacing = group_spacings(ref_c), group_spacings(tgt_c)
        usable = (ref_spacing > 0) & (tgt_spacing > 0)
        no_spacing = ~usable
        tangent_scale = np.where(usable, tgt_spacing / np.where(usable, ref_spacing, 1.0), 1.0)
        over = (tangent_scale > options.scale_limit) | (tangent_scale < 1.0 / options.scale_limit)
        clamped |= over
        tangent_scale = np.clip(tangent_scale, 1.0 / options.scale_limit, options.scale_limit)
    elif options.tangent_scale != "unit":
        raise ValueError(f"tangent_scale {options.tangent_scale!r} is not allowed; allowed: unit, spacing_ratio")
    node_scales = np.column_stack([tangent_scale, cross])
    node_matrices = group_transforms(ref_c, ref_f, tgt_c, tgt_f, node_scales)
    node_q = ref.mean_coordinate[valid]

    # Every group, valid or not, reported at its own q; invalid ones take the blend of nodes.
    ref_q = ref.mean_coordinate
    fill = lambda values: _fill_invalid(values, valid, ref_q, node_q)  # noqa: E731
    ref_frames = _orthonormal(fill(ref_f))
    tgt_frames = _orthonormal(fill(tgt_f))
    scales = fill(node_scales)
    flags: list[set[str]] = [set() for _ in range(n_groups)]
    for index in range(n_groups):
        if ref.counts[index] == 0 or tgt.counts[index] == 0:
            flags[index].add("empty")
        elif not valid[index]:
            flags[index].add("too_few")
    node_index = np.flatnonzero(valid)
    for index in np.flatnonzero(non_monotone):
        flags[index] = {"non_monotone"}
    per_node = {"zero_variance": zero, "scale_clamped": clamped, "no_spacing": no_spacing}
    for set_flags in (ref_flags, tgt_flags):
        for name, mask in set_flags.items():
            per_node[name] = per_node.get(name, np.zeros(len(mask), dtype=bool)) | mask
    for name, mask in per_node.items():
        for k in np.flatnonzero(mask):
            flags[node_index[k]].add(name)
    ref_centroids = np.where(ref.counts[:, None] > 0, ref.centroids, fill(ref_c))
    tgt_centroids = np.where(tgt.counts[:, None] > 0, tgt.centroids, fill(tgt_c))
    return GroupFit(
        valid=valid,
        node_coordinate=node_q,
        node_matrices=node_matrices,
        matrices=fill(node_matrices),
        ref_coordinate=ref_q,
        tgt_coordinate=tgt.mean_coordinate,
        ref_counts=ref.counts,
        tgt_counts=tgt.counts,
        ref_centroids=ref_centroids,
        tgt_centroids=tgt_centroids,
        ref_frames=ref_frames,
        tgt_frames=tgt_frames,
        ref_std=fill(ref_std),
        tgt_std=fill(tgt_std),
        scales=scales,
        det_s=np.prod(scales, axis=1),
        flags=flags,
        ref_edges=ref.edges,
        tgt_edges=tgt.edges,
    )


def _drop_non_monotone(valid: np.ndarray, coordinate: np.ndarray) -> np.ndarray:
    """Unmark (in place) valid groups whose mean q does not exceed the previous node's; return them.

    Blending needs strictly increasing node coordinates. Groups of one set are disjoint q
    intervals, so this only bites for statistics pooled over frames with different bins.
    """
    dropped = np.zeros(len(valid), dtype=bool)
    previous = -np.inf
    for index in np.flatnonzero(valid):
        if coordinate[index] <= previous:
            valid[index] = False
            dropped[index] = True
        else:
            previous = coordinate[index]
    return dropped


def _fill_invalid(node_values: np.ndarray, valid: np.ndarray, coordinate: np.ndarray,
                  node_coordinate: np.ndarray) -> np.ndarray:
    """Per-group array: node values where valid, interpolated in q between nodes elsewhere."""
    out = np.empty((len(valid),) + node_values.shape[1:])
    out[valid] = node_values
    if (~valid).any():
        out[~valid] = interpolate_nodes(coordinate[~valid], node_coordinate, node_values)
    return out


def _orthonormal(frames: np.ndarray) -> np.ndarray:
    """Nearest rotation to each (interpolated) row frame, so reported frames stay orthonormal."""
    u, _, vt = np.linalg.svd(frames)
    return u @ vt
