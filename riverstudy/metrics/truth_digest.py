"""The ground truth's own per-frame measures, computed once and read by every comparison with it.

Every comparison measures both sets frame by frame: the volume-fraction deposit, the share of
volume outside the grid, the channel coordinates and the width profile. For the truth these do
not depend on the candidate, yet a study compares dozens of candidates with one truth (the
scaling study: every label of every coarser level with the finest level's 177k-particle truth),
and the truth's share is about half of each such job (benchmarks/README.md, "The scaling
study's comparisons with the finest truth"). A digest file holds, per frame, the truth's occupied
voxels, its share outside the grid and its width profile, plus the sum of its volume fractions
over the frames (the time-averaged field). ``compare_sequences(..., truth_digest=...)`` reads them
instead of measuring the truth and gives the same rows, value for value.

A digest is made for one deposit reach and grid, those of a candidate of a given radius (the
rule ``truth_digest`` passes the scaling study's coarsest level, whose reach every comparison with
the finest truth shares in ``scaling.yaml``): a comparison whose reach differs measures the truth
itself, with a warning. It holds nothing of the motion metrics (momentum, per-particle channel
coordinates), so it serves comparisons without them (``metrics --no-motion``).
"""

from __future__ import annotations

import logging
import os

import h5py
import numpy as np
from tqdm import tqdm

from riverstudy.io.particles import ParticleSequenceReader
from riverstudy.metrics import shape, width
from riverstudy.metrics.compare import MetricSettings, SetMeasures, comparison_support, measure_set, occupancy_grid
from riverstudy.terrain.generate import RiverTerrain

log = logging.getLogger(__name__)

KIND = "truth_digest"
FORMAT_VERSION = 1


def _settings_key(settings: MetricSettings) -> dict:
    """The settings a digest's contents depend on (compared exactly when it is read); the deposit reach
    and grid, which also depend on the candidate's radius, are compared on their own."""
    return {
        "voxel_size": settings.voxel_size,
        "occupancy_threshold": settings.occupancy_threshold,
        "s_bins": settings.s_bins,
        "width_percentiles": list(settings.width_percentiles),
        "width_min_particles": settings.width_min_particles,
    }


def write_truth_digest(handle: h5py.File, truth: ParticleSequenceReader, terrain: RiverTerrain,
                       settings: MetricSettings, candidate_radius: float, attrs: dict | None = None) -> None:
    """Measure every frame of ``truth`` as a comparison with a candidate of ``candidate_radius`` would,
    into ``handle`` (an HDF5 file open for writing; the caller makes it atomic)."""
    support = comparison_support(candidate_radius, truth.particle_radius, settings)
    grid = occupancy_grid(terrain, settings, support)
    channel = width.ChannelCoordinates(terrain)
    s_edges = width.s_bin_edges(terrain, settings.s_bins)
    averaged = shape.TimeAveragedField(grid)
    frames = len(truth)
    bins = len(s_edges) - 1
    profiles = {name: np.full((frames, bins), np.nan) for name in ("width", "depth")}
    counts = np.zeros((frames, bins), dtype=np.int64)
    outside = np.zeros(frames)
    empty = np.zeros(frames, dtype=bool)
    offsets = np.zeros(frames + 1, dtype=np.int64)
    cells = []
    for index in tqdm(range(frames), desc="truth digest", unit="frame", disable=None):
        positions = truth.frame(index).positions  # the whole frame: its checksums and ids checked, as a comparison does
        measured = measure_set(positions, None, truth.particle_radius, grid, support, channel, s_edges, settings,
                               with_momentum=False)
        averaged.add(measured.fraction)
        empty[index] = measured.fraction is None
        outside[index] = measured.outside
        profiles["width"][index] = measured.profile.width
        profiles["depth"][index] = measured.profile.depth
        counts[index] = measured.profile.count
        occupied = (np.zeros(0, dtype=np.int64) if measured.fraction is None else
                    np.flatnonzero(shape.occupancy(measured.fraction, settings.occupancy_threshold)))
        cells.append(occupied)
        offsets[index + 1] = offsets[index] + len(occupied)
    handle.attrs.update(attrs or {})
    handle.attrs.update(kind=KIND, format_version=FORMAT_VERSION, truth=str(truth.path),
                        particle_radius=truth.particle_radius, candidate_radius=float(candidate_radius),
                        support_radius=support, grid_origin=grid.origin, grid_voxel_size=grid.voxel_size,
                        grid_shape=np.asarray(grid.shape), field_frames=averaged.frames,
                        settings=repr(sorted(_settings_key(settings).items())))
    handle["frame_sizes"] = np.array([truth.frame_size(index) for index in range(frames)], dtype=np.int64)
    handle["frame_times"] = np.array([truth.time(index) for index in range(frames)])
    handle.create_dataset("occupied_cells", data=np.concatenate(cells), compression="gzip", shuffle=True)
    handle["occupied_offsets"] = offsets
    handle["outside"] = outside
    handle["empty"] = empty
    handle["s_edges"] = s_edges
    handle["width"] = profiles["width"]
    handle["depth"] = profiles["depth"]
    handle["count"] = counts
    handle.create_dataset("field_sum", data=averaged.sum, compression="gzip", shuffle=True)
    log.info("truth digest of %s: %d frames, deposit reach %.4g m, %d occupied voxel-frames",
             truth.path, frames, support, offsets[-1])


class DigestFrames:
    """A digest opened for one comparison: the truth's measures frame by frame, and its time average."""

    ARRAYS = ("s_edges", "width", "depth", "count", "outside", "empty", "occupied_offsets", "occupied_cells")

    def __init__(self, handle: h5py.File, grid: shape.VoxelGrid, averaged: shape.TimeAveragedField):
        # read whole: a few MB for a 63-frame truth, and a gzip dataset is slow to read slice by slice
        self._arrays = {name: handle[name][()] for name in self.ARRAYS}
        self.grid, self.averaged = grid, averaged

    def frame(self, index: int) -> SetMeasures:
        arrays = self._arrays
        profile = width.WidthProfile(arrays["s_edges"], arrays["width"][index], arrays["depth"][index],
                                     arrays["count"][index])
        outside = float(arrays["outside"][index])
        if arrays["empty"][index]:
            return SetMeasures(None, None, outside, None, profile)
        start, end = arrays["occupied_offsets"][index:index + 2]
        occupied = np.zeros(int(np.prod(self.grid.shape)), dtype=bool)
        occupied[arrays["occupied_cells"][start:end]] = True
        return SetMeasures(None, None, outside, None, profile, occupied=occupied.reshape(self.grid.shape))


class TruthDigest:
    """A digest file (``write_truth_digest``), checked against the truth and comparison it serves."""

    def __init__(self, path: str | os.PathLike):
        self.path = path
        self.handle = h5py.File(path, "r")
        if self.handle.attrs.get("kind") != KIND or self.handle.attrs.get("format_version") != FORMAT_VERSION:
            self.close()
            raise ValueError(f"{path}: not a truth digest of format {FORMAT_VERSION} (riverstudy digest-truth)")

    def close(self) -> None:
        self.handle.close()

    def __enter__(self) -> "TruthDigest":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _check_truth(self, truth: ParticleSequenceReader, settings: MetricSettings) -> None:
        attrs = self.handle.attrs
        sizes = np.array([truth.frame_size(index) for index in range(len(truth))], dtype=np.int64)
        times = np.array([truth.time(index) for index in range(len(truth))])
        problems = []
        if attrs["particle_radius"] != truth.particle_radius:
            problems.append(f"particle radius {attrs['particle_radius']:g} m, the truth's {truth.particle_radius:g} m")
        if not np.array_equal(self.handle["frame_sizes"][()], sizes) or not np.array_equal(
                self.handle["frame_times"][()], times):
            problems.append("other frames (particle counts or times per frame)")
        if attrs["settings"] != repr(sorted(_settings_key(settings).items())):
            problems.append(f"metrics settings {attrs['settings']}, the comparison's "
                            f"{sorted(_settings_key(settings).items())}")
        if problems:
            raise ValueError(f"{self.path} is not a digest of {truth.path} for these metrics settings "
                             f"(it digests {attrs['truth']}): {'; '.join(problems)}; make it again with "
                             f"riverstudy digest-truth")

    def for_comparison(self, truth: ParticleSequenceReader, grid: shape.VoxelGrid, support: float,
                       settings: MetricSettings) -> DigestFrames | None:
        """The digest's frames for a comparison on ``grid`` with deposit reach ``support``, or None
        (with a warning) where its reach or grid differ: the comparison then measures the truth itself.
        Raises where it digests another truth or other metrics settings."""
        self._check_truth(truth, settings)
        attrs = self.handle.attrs
        same_grid = (attrs["support_radius"] == support and attrs["grid_voxel_size"] == grid.voxel_size
                     and np.array_equal(attrs["grid_origin"], grid.origin)
                     and tuple(int(v) for v in attrs["grid_shape"]) == tuple(grid.shape))
        if not same_grid:
            log.warning("%s was made for a deposit reach of %.4g m (candidate radius %g m), this comparison's is "
                        "%.4g m: the truth is measured again", self.path, attrs["support_radius"],
                        attrs["candidate_radius"], support)
            return None
        averaged = shape.TimeAveragedField(grid)
        averaged.restore(self.handle["field_sum"][()], int(attrs["field_frames"]))
        return DigestFrames(self.handle, grid, averaged)
