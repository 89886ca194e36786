"""Frame-by-frame comparison of a candidate particle sequence with the ground truth.

Both sequences are streamed (one frame of each in memory, plus two voxel grids for the
time-averaged occupancy). The result is two tidy tables:

* the comparison: columns ``label, terrain, frame, time, metric, value, unit``; one row per frame
  and metric, plus sequence-level rows with ``frame = -1`` and ``time = NaN``;
* the width profile: columns ``label, terrain, s_bin, s, s_lo, s_hi, metric, value, unit``; the
  frame-averaged width and depth of both sets per s-bin and their ratios.

Lengths appear twice, in metres (unit ``m``) and in high-resolution particle spacings (unit
``spacing``: 2 r of the ground truth, whose file records its particle radius r; a candidate
may be coarser, never finer). ``METRICS`` lists every metric name with its units and meaning.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable

import numpy as np
import pandas as pd
from tqdm import tqdm

from riverstudy.budget import check_memory
from riverstudy.io.particles import ParticleSequenceReader, check_paired
from riverstudy.metrics import motion, shape, width
from riverstudy.metrics.columns import COMPARISON_COLUMNS, PROFILE_COLUMNS  # noqa: F401 (re-exported)
from riverstudy.sph.density import DENSITY_METRICS
from riverstudy.sph.kernels import spacing_of
from riverstudy.terrain.generate import RiverTerrain

if TYPE_CHECKING:
    from riverstudy.metrics.truth_digest import TruthDigest

log = logging.getLogger(__name__)

LENGTH = ("m", "spacing")
RATIO = ("1",)
COUNT = ("count",)
# per voxel of the occupancy grid (measured: 80 before the motion metrics): deposits of volume and momentum
# (32 bytes per set), the previous frame's volume fractions, time averages, IoU and velocity temporaries
VOXEL_BYTES = 256

# name -> (units, level, meaning); level "frame" rows have frame >= 0, "sequence" rows frame = -1.
METRICS: dict[str, tuple[tuple[str, ...], str, str]] = {
    "chamfer": (LENGTH, "frame", "symmetric Chamfer distance: mean of the two directed mean nearest-neighbour distances"),
    "chamfer_candidate_to_truth": (LENGTH, "frame", "mean distance of candidate particles to the nearest truth particle (stray water)"),
    "chamfer_truth_to_candidate": (LENGTH, "frame", "mean distance of truth particles to the nearest candidate particle (missing water)"),
    "hausdorff": (LENGTH, "frame", "percentile Hausdorff distance (metrics.hausdorff_percentile, default 95th)"),
    "iou": (RATIO, "frame", "intersection over union of the occupied voxels"),
    "volume_ratio": (RATIO, "frame", "occupied volume of the candidate / of the truth"),
    "occupancy_outside": (RATIO, "frame", "largest fraction of either set's particle volume outside the voxel grid"),
    "width_ratio_mean": (RATIO, "frame", "mean over s-bins of candidate width / truth width"),
    "width_ratio_mad": (RATIO, "both", "mean over s-bins of |width ratio - 1| (sequence: of the frame-averaged profile)"),
    "depth_ratio_mad": (RATIO, "both", "mean over s-bins of |depth ratio - 1| (sequence: of the frame-averaged profile)"),
    "width_bins_missing": (COUNT, "frame", "s-bins where the truth has water and the candidate has none"),
    "particles_candidate": (COUNT, "frame", "candidate particles in the frame"),
    "particles_truth": (COUNT, "frame", "truth particles in the frame"),
    "empty_frame": (("flag",), "frame", "1 if either set is empty in this frame (its other metrics are NaN)"),
    "compression_mean": (RATIO, "frame", "mean over interior candidate particles of max(rho/rho0 - 1, 0)"),
    "compression_max": (RATIO, "frame", "largest compression of an interior candidate particle"),
    "compression_fraction": (RATIO, "frame", "share of interior candidate particles compressed by more than metrics.density_excess"),
    "expansion_mean": (RATIO, "frame", "mean over interior candidate particles of max(1 - rho/rho0, 0)"),
    "expansion_max": (RATIO, "frame", "largest expansion of an interior candidate particle"),
    "expansion_fraction": (RATIO, "frame", "share of interior candidate particles expanded by more than metrics.density_excess"),
    "interior_fraction": (RATIO, "frame", "share of candidate particles with at least metrics.interior_min_neighbours neighbours"),
    "iou_time_averaged": (RATIO, "sequence", "IoU of the occupancies of the frame-averaged volume-fraction fields"),
    "volume_ratio_time_averaged": (RATIO, "sequence", "occupied volume ratio of the frame-averaged fields"),
    "empty_frames": (COUNT, "sequence", "frames where either set is empty"),
    "occupancy_support_radius": (LENGTH, "sequence", "reach of the volume-deposit kernel used for both sets"),
    **motion.METRICS,
    "volume_change_*": (RATIO, "sequence", "the method's own volume-change statistics, from its diagnostics JSON "
                        "(volume_change_inverted_fraction: share of particle-frames method A maps through det <= 0)"),
}

PROFILE_METRICS: dict[str, tuple[tuple[str, ...], str]] = {
    "width_candidate": (LENGTH, "frame-averaged wetted width of the candidate"),
    "width_truth": (LENGTH, "frame-averaged wetted width of the truth"),
    "width_ratio": (RATIO, "width_candidate / width_truth"),
    "depth_candidate": (LENGTH, "frame-averaged depth above the centreline bed, candidate"),
    "depth_truth": (LENGTH, "frame-averaged depth above the centreline bed, truth"),
    "depth_ratio": (RATIO, "depth_candidate / depth_truth"),
    "frames": (COUNT, "frames in which both sets have water in the bin (averaged over)"),
    **motion.PROFILE_METRICS,
}


DensityFunction = Callable[[np.ndarray], dict[str, float]]


@dataclass(frozen=True)
class MetricSettings:
    """The ``metrics`` config section."""

    voxel_size: float
    occupancy_threshold: float
    occupancy_support_voxels: float
    s_bins: int
    width_percentiles: tuple[float, float]
    width_min_particles: int
    hausdorff_percentile: float
    motion: motion.MotionSettings
    workers: int = 1  # KD-tree query threads
    memory_budget_mb: float | None = None  # study.memory_budget_mb (None: unchecked)

    @classmethod
    def from_config(cls, config: dict, workers: int = 1) -> "MetricSettings":
        metrics = config["metrics"]
        return cls(
            voxel_size=float(metrics["voxel_size"]),
            occupancy_threshold=float(metrics["occupancy_threshold"]),
            occupancy_support_voxels=float(metrics["occupancy_support_voxels"]),
            s_bins=int(metrics["s_bins"]),
            width_percentiles=tuple(float(p) for p in metrics["width_percentiles"]),
            width_min_particles=int(metrics["width_min_particles"]),
            hausdorff_percentile=float(metrics["hausdorff_percentile"]),
            motion=motion.MotionSettings.from_config(config),
            workers=int(workers),
            memory_budget_mb=config["study"].get("memory_budget_mb"),
        )


@dataclass(frozen=True)
class Comparison:
    table: pd.DataFrame  # COMPARISON_COLUMNS
    profile: pd.DataFrame  # PROFILE_COLUMNS
    spacing: float  # the unit of "spacing" rows [m]: metric_spacing(truth)


class _Rows:
    """Collects tidy rows; a length value becomes one row in metres and one in spacings."""

    def __init__(self, label: str, terrain: str, spacing: float):
        self.label, self.terrain, self.spacing = label, terrain, spacing
        self.rows: list[tuple] = []

    def add(self, frame: int, time: float, metric: str, value: float, units: tuple[str, ...]) -> None:
        value = float(value)
        for unit in units:
            scaled = value / self.spacing if unit == "spacing" else value
            self.rows.append((self.label, self.terrain, frame, time, metric, scaled, unit))

    def frame(self, columns=COMPARISON_COLUMNS) -> pd.DataFrame:
        return pd.DataFrame(self.rows, columns=columns)


def occupancy_grid(terrain: RiverTerrain, settings: MetricSettings, support_radius: float) -> shape.VoxelGrid:
    # Fixed for the whole sequence (the time average needs one grid) and independent of the
    # particles: the terrain's box, grown by a kernel reach so the surface of water at the domain
    # edges and over the highest bank is still resolved.
    bounds = terrain.bounds()
    return shape.VoxelGrid.spanning(bounds[0], bounds[1], settings.voxel_size, support_radius + settings.voxel_size)


def metric_spacing(candidate: ParticleSequenceReader, truth: ParticleSequenceReader) -> float:
    """The unit of "spacing" rows: the ground truth's particle spacing 2 r, r from its file.

    Each set is otherwise measured with its own radius (deposit, width profile; the deposit reach
    is the coarser set's), so the radii may differ, but the truth must be the finer set: a
    candidate finer than the truth means the two files were swapped or the wrong truth was given.
    """
    if candidate.particle_radius < truth.particle_radius:
        raise ValueError(
            f"candidate {candidate.path} (particle radius {candidate.particle_radius:g} m) is finer than the "
            f"ground truth {truth.path} (particle radius {truth.particle_radius:g} m): the truth must be the "
            f"high-resolution set (its spacing is the unit of the metrics); are --candidate and --truth swapped?"
        )
    return spacing_of(truth.particle_radius)


def comparison_support(candidate_radius: float, truth_radius: float, settings: MetricSettings) -> float:
    """The deposit reach of a comparison (``shape.occupancy_support_radius`` of both sets)."""
    return shape.occupancy_support_radius([candidate_radius, truth_radius], settings.voxel_size,
                                          settings.occupancy_support_voxels)


@dataclass
class SetMeasures:
    """What the comparison measures of one set in one frame, before it compares the two."""

    fraction: np.ndarray | None  # volume fraction on the grid (None: empty frame)
    momentum: np.ndarray | None  # volume-weighted velocity sum (only with_momentum)
    outside: float  # share of the set's volume outside the grid
    s: np.ndarray | None  # channel coordinate per particle
    profile: width.WidthProfile
    occupied: np.ndarray | None = None  # fraction >= threshold, where a digest stored it instead of the fraction


def measure_set(points: np.ndarray, velocities: np.ndarray, radius: float, grid: shape.VoxelGrid, support: float,
                channel: width.ChannelCoordinates, s_edges: np.ndarray, settings: MetricSettings,
                with_momentum: bool) -> SetMeasures:
    """One set's volume fraction (and momentum), share outside the grid, channel coordinates and width profile."""
    if not len(points):
        return SetMeasures(None, None, 0.0, None, width.WidthProfile.empty(s_edges))
    momentum = None
    if with_momentum:
        fraction, momentum = shape.volume_and_momentum(grid, points, velocities, radius, support)
    else:
        fraction = shape.volume_fraction(grid, points, radius, support)
    outside = shape.volume_outside(grid, fraction, len(points), radius)
    s, n, height = channel(points)
    profile = width.width_profile(s, n, height, radius, s_edges, settings.width_percentiles,
                                  settings.width_min_particles)
    return SetMeasures(fraction, momentum, outside, s, profile)


def _check_not_empty(reader: ParticleSequenceReader) -> None:
    if all(reader.frame_size(index) == 0 for index in range(len(reader))):
        raise ValueError(f"{reader.path}: every frame of the sequence is empty (no particles): nothing to compare")


def _masked(profile: width.WidthProfile, valid: np.ndarray) -> width.WidthProfile:
    return width.WidthProfile(profile.s_edges, np.where(valid, profile.width, np.nan),
                              np.where(valid, profile.depth, np.nan), profile.count)


def compare_sequences(candidate: ParticleSequenceReader, truth: ParticleSequenceReader, terrain: RiverTerrain,
                      settings: MetricSettings, label: str, terrain_name: str = "",
                      density: DensityFunction | None = None,
                      volume_change: dict[str, float] | None = None, motion_metrics: bool = True,
                      truth_digest: "TruthDigest | None" = None) -> Comparison:
    """All metrics of ``candidate`` against ``truth`` on ``terrain``, frame by frame.

    ``density(positions) -> {name: value}`` gives the candidate's compressibility statistics
    (names of ``DENSITY_METRICS``); ``volume_change`` the method's own volume-change statistics.
    ``motion_metrics=False`` leaves out the rows and profile columns of ``motion.METRICS`` (and the
    momentum deposit they need): the shape, occupancy and width rows are the same either way.
    ``truth_digest`` (``riverstudy.metrics.truth_digest``, motion metrics off) holds the truth's own
    per-frame measures, computed once for every comparison with it: the same rows, value for value.
    """
    check_paired(candidate, truth)
    spacing = metric_spacing(candidate, truth)
    _check_not_empty(candidate)
    _check_not_empty(truth)
    rows = _Rows(label, terrain_name, spacing)
    support = comparison_support(candidate.particle_radius, truth.particle_radius, settings)
    grid = occupancy_grid(terrain, settings, support)
    digest = None
    if truth_digest is not None:
        if motion_metrics:
            raise ValueError("a truth digest holds no momentum or channel coordinates per particle: "
                             "it serves comparisons without the motion metrics only")
        digest = truth_digest.for_comparison(truth, grid, support, settings)
    check_memory(f"the metrics' occupancy grid of {grid.shape} voxels", np.prod(grid.shape, dtype=float) * VOXEL_BYTES,
                 settings.memory_budget_mb, "raise metrics.voxel_size")
    log.info("%s: %d frames, occupancy grid %s voxels of %.4g m, deposit reach %.4g m",
             label, len(truth), grid.shape, grid.voxel_size, support)
    channel = width.ChannelCoordinates(terrain)
    s_edges = width.s_bin_edges(terrain, settings.s_bins)
    averaged = {"candidate": shape.TimeAveragedField(grid),
                "truth": shape.TimeAveragedField(grid) if digest is None else digest.averaged}
    profiles = {"candidate": width.ProfileAverage(s_edges), "truth": width.ProfileAverage(s_edges)}
    readers = {"candidate": candidate, "truth": truth}
    motions = (motion.MotionComparison(terrain, s_edges, settings.motion, truth.frame_rate, truth.particle_radius)
               if motion_metrics else None)
    time_tolerance = 0.5 / truth.frame_rate
    empty_frames = 0

    for index in tqdm(range(len(truth)), desc=f"metrics {label}", unit="frame", disable=None):
        frames = {role: reader.frame(index) for role, reader in readers.items()}
        time = frames["truth"].time
        if abs(frames["candidate"].time - time) > time_tolerance:
            raise ValueError(
                f"frame {index}: {candidate.path} is at t = {frames['candidate'].time:.6g} s but {truth.path} "
                f"at t = {time:.6g} s (more than half a frame apart): the sequences are not paired"
            )
        positions = {role: frame.positions for role, frame in frames.items()}
        empty = any(len(p) == 0 for p in positions.values())
        empty_frames += empty
        rows.add(index, time, "particles_candidate", len(positions["candidate"]), COUNT)
        rows.add(index, time, "particles_truth", len(positions["truth"]), COUNT)
        rows.add(index, time, "empty_frame", float(empty), ("flag",))

        frame_profiles, outside = {}, 0.0
        moving = {role: motion.RoleFrame(frame.positions, frame.velocities, frame.ids, readers[role].particle_radius)
                  for role, frame in frames.items()}
        for role, points in positions.items():
            if role == "truth" and digest is not None:
                measured = digest.frame(index)
                moving[role].occupied = measured.occupied
            else:
                measured = measure_set(points, frames[role].velocities, readers[role].particle_radius, grid, support,
                                       channel, s_edges, settings, with_momentum=motions is not None)
                moving[role].fraction, moving[role].momentum = measured.fraction, measured.momentum
                averaged[role].add(measured.fraction)
            moving[role].s = measured.s
            outside = max(outside, measured.outside)
            frame_profiles[role] = measured.profile
        if outside > 1e-6:
            log.warning("%s frame %d: %.2g of the particle volume lies outside the occupancy grid", label, index, outside)

        nan = float("nan")
        if empty:
            distances = shape.ShapeDistances(nan, nan, nan, nan)
            frame_iou = volume_ratio = nan
        else:
            distances = shape.shape_distances(positions["candidate"], positions["truth"],
                                              settings.hausdorff_percentile, settings.workers)
            occupied = {role: moving[role].occupied_cells(settings.occupancy_threshold) for role in moving}
            frame_iou = shape.iou(occupied["candidate"], occupied["truth"])
            truth_volume = np.count_nonzero(occupied["truth"])
            volume_ratio = np.count_nonzero(occupied["candidate"]) / truth_volume if truth_volume else nan
        rows.add(index, time, "chamfer", distances.chamfer, LENGTH)
        rows.add(index, time, "chamfer_candidate_to_truth", distances.candidate_to_truth, LENGTH)
        rows.add(index, time, "chamfer_truth_to_candidate", distances.truth_to_candidate, LENGTH)
        rows.add(index, time, "hausdorff", distances.hausdorff, LENGTH)
        rows.add(index, time, "iou", frame_iou, RATIO)
        rows.add(index, time, "volume_ratio", volume_ratio, RATIO)
        rows.add(index, time, "occupancy_outside", outside, RATIO)

        has_truth = np.isfinite(frame_profiles["truth"].width)
        has_candidate = np.isfinite(frame_profiles["candidate"].width)
        both = has_truth & has_candidate
        for role in profiles:
            profiles[role].add(_masked(frame_profiles[role], both))
        width_ratio = width.ratio_profile(frame_profiles["candidate"].width, frame_profiles["truth"].width)
        depth_ratio = width.ratio_profile(frame_profiles["candidate"].depth, frame_profiles["truth"].depth)
        if empty:
            width_ratio[:] = nan
            depth_ratio[:] = nan
        rows.add(index, time, "width_ratio_mean", np.nanmean(width_ratio) if np.isfinite(width_ratio).any() else nan,
                 RATIO)
        rows.add(index, time, "width_ratio_mad", width.mean_abs_deviation_from_one(width_ratio), RATIO)
        rows.add(index, time, "depth_ratio_mad", width.mean_abs_deviation_from_one(depth_ratio), RATIO)
        rows.add(index, time, "width_bins_missing", nan if empty else np.count_nonzero(has_truth & ~has_candidate),
                 COUNT)

        if motions is not None:
            motions.frame(rows.add, index, time, moving)

        if density is not None:
            stats = density(positions["candidate"]) if len(positions["candidate"]) else dict.fromkeys(DENSITY_METRICS, nan)
            for name in DENSITY_METRICS:
                rows.add(index, time, name, stats[name], RATIO)

    _sequence_rows(rows, averaged, profiles, settings, support, empty_frames, volume_change)
    if motions is not None:
        motions.sequence(rows.add)
    profile_table = _profile_table(label, terrain_name, spacing, profiles,
                                   {} if motions is None else motions.profile_columns())
    return Comparison(rows.frame(), profile_table, spacing)


def _sequence_rows(rows: _Rows, averaged, profiles, settings: MetricSettings, support: float, empty_frames: int,
                   volume_change: dict[str, float] | None) -> None:
    nan = float("nan")
    occupied = {role: shape.occupancy(field.mean(), settings.occupancy_threshold) for role, field in averaged.items()}
    truth_volume = np.count_nonzero(occupied["truth"])
    rows.add(-1, nan, "iou_time_averaged", shape.iou(occupied["candidate"], occupied["truth"]), RATIO)
    rows.add(-1, nan, "volume_ratio_time_averaged",
             np.count_nonzero(occupied["candidate"]) / truth_volume if truth_volume else nan, RATIO)
    mean = {role: profile.mean() for role, profile in profiles.items()}
    rows.add(-1, nan, "width_ratio_mad",
             width.mean_abs_deviation_from_one(width.ratio_profile(mean["candidate"].width, mean["truth"].width)), RATIO)
    rows.add(-1, nan, "depth_ratio_mad",
             width.mean_abs_deviation_from_one(width.ratio_profile(mean["candidate"].depth, mean["truth"].depth)), RATIO)
    rows.add(-1, nan, "empty_frames", empty_frames, COUNT)
    rows.add(-1, nan, "occupancy_support_radius", support, LENGTH)
    for key, value in (volume_change or {}).items():
        rows.add(-1, nan, f"volume_change_{key}", value, RATIO)


def _profile_table(label: str, terrain_name: str, spacing: float, profiles, extra: dict[str, np.ndarray]) -> pd.DataFrame:
    mean = {role: profile.mean() for role, profile in profiles.items()}
    edges = mean["truth"].s_edges
    values = {
        "width_candidate": mean["candidate"].width,
        "width_truth": mean["truth"].width,
        "width_ratio": width.ratio_profile(mean["candidate"].width, mean["truth"].width),
        "depth_candidate": mean["candidate"].depth,
        "depth_truth": mean["truth"].depth,
        "depth_ratio": width.ratio_profile(mean["candidate"].depth, mean["truth"].depth),
        "frames": mean["truth"].count,
        **extra,
    }
    rows = []
    for b in range(len(edges) - 1):
        centre = 0.5 * (edges[b] + edges[b + 1])
        for metric, column in values.items():
            for unit in PROFILE_METRICS[metric][0]:
                value = float(column[b]) / spacing if unit == "spacing" else float(column[b])
                rows.append((label, terrain_name, b, centre, edges[b], edges[b + 1], metric, value, unit))
    return pd.DataFrame(rows, columns=PROFILE_COLUMNS)


def volume_change_stats(diagnostics: dict, source: str = "diagnostics") -> dict[str, float]:
    """The numeric fields of a method diagnostics' ``volume_change`` entry (empty if absent), and
    ``inverted_fraction`` where the diagnostics flag an inverting field (method A's ``inverted``)."""
    entry = diagnostics.get("volume_change")
    if entry is None:
        log.warning("%s has no 'volume_change' entry: no volume-change rows", source)
        entry = {}
    if not isinstance(entry, dict):
        raise ValueError(f"{source}: 'volume_change' must be an object of statistics, got {type(entry).__name__}")
    stats = {}
    for key, value in entry.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            log.warning("%s: volume_change.%s is not a number (%r): skipped", source, key, value)
            continue
        stats[str(key)] = float(value) if math.isfinite(value) else float("nan")
    method = diagnostics.get("method_diagnostics")  # A+: the correction's diagnostics hold method A's
    inverted = diagnostics.get("inverted", method.get("inverted") if isinstance(method, dict) else None)
    if isinstance(inverted, dict) and isinstance(inverted.get("fraction"), (int, float)):
        # method A's flag of a field folding space over (det(I + grad v) <= 0), as a volume-change statistic
        stats["inverted_fraction"] = float(inverted["fraction"])
    return stats
