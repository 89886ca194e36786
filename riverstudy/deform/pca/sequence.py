"""Method B over particle sequences: streamed statistics, fit, streamed application, reports.

Two passes over the reference file and one over the target, one frame in memory at a time:

1. statistics: every frame's particles are added to fine q bins (``BinnedSums``); with
   ``grouping: all_frames`` (the paper's Figure 3(b), default) all frames of a set are
   superimposed into one accumulator and one transform set serves the whole sequence; with
   ``per_frame`` each frame is grouped on its own and its statistics may be pooled over a
   centred window of ``smoothing_window`` frames before fitting;
2. application: every reference frame is transformed by its fit and written as it goes.

Which coordinate groups the particles is the ``Correspondence`` of each set: straight-line
distance from that terrain's emitter (method B) or arc length s along that terrain's channel
(B-flow: base terrain for the reference, deformed terrain for the target).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

from typing import TYPE_CHECKING

import numpy as np
from tqdm import tqdm

from riverstudy.deform.pca.method import (
    FLAG_ACTIONS,
    BinnedSums,
    GroupFit,
    GroupStatistics,
    PcaSettings,
    fit_transforms,
    pool_statistics,
    range_report,
)
from riverstudy.io.particles import ParticleSequenceReader, ParticleSequenceWriter

if TYPE_CHECKING:
    import pandas as pd

log = logging.getLogger(__name__)

VARIANTS = {"standard": "B", "flow": "B-flow"}


@dataclass(frozen=True)
class Correspondence:
    """How one particle set gets its grouping coordinate q.

    ``standard``: the distance from ``origin`` (the emitter's centre); ``flow``: the arc length
    s along ``channel`` (anything with ``to_channel(x, y)`` and ``centerline_frame(s)``: a
    ``Centerline`` or a terrain), whose tangents also give the cross-section frames.
    """

    variant: str  # "standard" | "flow"
    origin: np.ndarray  # (3,) statistics' origin; the distance is measured from it (standard)
    channel: object | None = None  # the set's channel centerline (flow)

    def __post_init__(self) -> None:
        if self.variant not in VARIANTS:
            raise ValueError(f"variant {self.variant!r} is not allowed; allowed: {', '.join(VARIANTS)}")
        origin = np.asarray(self.origin, dtype=np.float64).reshape(-1)
        if origin.shape != (3,) or not np.isfinite(origin).all():
            raise ValueError(f"the grouping origin must be 3 finite numbers (x, y, z), got {self.origin!r}")
        object.__setattr__(self, "origin", origin)
        if self.variant == "flow" and self.channel is None:
            raise ValueError("variant 'flow' (B-flow) groups by arc length along a channel: give its centerline")

    @classmethod
    def for_terrain(cls, variant: str, terrain) -> "Correspondence":
        """The grouping of a set simulated on ``terrain``: from its emitter, or along its channel."""
        return cls(variant, terrain.emitter.center, terrain if variant == "flow" else None)

    @property
    def frame_terrain(self):
        """Channel whose centerline gives the cross-section frames (B-flow), else None."""
        return self.channel if self.variant == "flow" else None

    def coordinate(self, positions: np.ndarray) -> np.ndarray:
        if self.variant == "flow":
            s, _ = self.channel.to_channel(positions[:, 0], positions[:, 1])
            return s
        return np.linalg.norm(positions - self.origin, axis=1)


@dataclass
class SequenceFit:
    """The fits of a sequence: one (all_frames) or one per reference frame (per_frame)."""

    fits: list[GroupFit]
    frame_labels: list[int]  # -1 for the superimposed fit
    ranges: list[dict]
    ref_particles: int
    tgt_particles: int

    def fit_of_frame(self, index: int) -> GroupFit:
        return self.fits[0] if len(self.fits) == 1 else self.fits[index]


def _progress(iterable, total: int, description: str):
    return tqdm(iterable, total=total, desc=description, disable=None, leave=False)


def superimposed_statistics(reader: ParticleSequenceReader, correspondence: Correspondence, quantum: float,
                            n_groups: int, binning: str, label: str, trim: float = 0.0) -> tuple[GroupStatistics, int]:
    """Groups of all frames superimposed, and the number of particles added."""
    sums = BinnedSums(quantum, correspondence.origin)
    for frame in _progress(reader, len(reader), f"B statistics {label}"):
        sums.add(frame.positions, correspondence.coordinate(frame.positions))
    log.info("%s: %d particles over %d frames in %d fine bins", label, sums.total, len(reader), len(sums.keys))
    if sums.total == 0:
        raise ValueError(f"{reader.path}: the {label} holds no particle in any frame; method B has nothing to fit")
    return sums.groups(n_groups, binning, trim), sums.total


def per_frame_statistics(reader: ParticleSequenceReader, correspondence: Correspondence, quantum: float,
                         n_groups: int, binning: str, label: str, trim: float = 0.0) -> tuple[list[GroupStatistics], int]:
    stats = []
    total = 0
    for index, frame in enumerate(_progress(reader, len(reader), f"B statistics {label}")):
        sums = BinnedSums(quantum, correspondence.origin)
        sums.add(frame.positions, correspondence.coordinate(frame.positions))
        if sums.total == 0:
            raise ValueError(
                f"{reader.path}: frame {index} of the {label} holds no particle; method_b.grouping = per_frame "
                "needs particles in every frame (use all_frames)"
            )
        stats.append(sums.groups(n_groups, binning, trim))
        total += sums.total
    return stats, total


def smoothed(stats: list[GroupStatistics], window: int) -> list[GroupStatistics]:
    """Statistics pooled over a centred window of ``window`` frames (truncated at the ends)."""
    if window <= 1:
        return stats
    before = (window - 1) // 2
    after = window // 2
    out = []
    for index in range(len(stats)):
        low, high = max(0, index - before), min(len(stats), index + after + 1)
        out.append(pool_statistics(stats[low:high], index - low))
    return out


def fit_sequence(ref_reader: ParticleSequenceReader, tgt_reader: ParticleSequenceReader,
                 ref_corr: Correspondence, tgt_corr: Correspondence, settings: PcaSettings) -> SequenceFit:
    """Pass 1: statistics of both sets, then the fit(s)."""
    n_groups, binning = settings.groups, settings.binning
    ref_quantum = settings.bin_width(ref_reader.particle_radius)
    tgt_quantum = settings.bin_width(tgt_reader.particle_radius)
    options = settings.fit_options(ref_reader.particle_radius)
    terrains = (ref_corr.frame_terrain, tgt_corr.frame_terrain)
    tolerance, trim = settings.range_tolerance, settings.range_trim
    if settings.grouping == "all_frames":
        ref_stats, ref_total = superimposed_statistics(ref_reader, ref_corr, ref_quantum, n_groups, binning,
                                                       "reference", trim)
        tgt_stats, tgt_total = superimposed_statistics(tgt_reader, tgt_corr, tgt_quantum, n_groups, binning, "target",
                                                       trim)
        try:
            fit = fit_transforms(ref_stats, tgt_stats, options, *terrains)
        except ValueError as err:
            raise ValueError(f"{ref_reader.path} / {tgt_reader.path}: {err}") from err
        ranges = [range_report(ref_stats.coordinate_range, tgt_stats.coordinate_range, tolerance)]
        return SequenceFit([fit], [-1], ranges, ref_total, tgt_total)
    if settings.grouping != "per_frame":
        raise ValueError(f"method_b.grouping {settings.grouping!r} is not allowed; allowed: all_frames, per_frame")
    if len(ref_reader) != len(tgt_reader):
        raise ValueError(
            f"method_b.grouping = per_frame pairs frames, but {ref_reader.path} holds {len(ref_reader)} frames "
            f"and {tgt_reader.path} holds {len(tgt_reader)}"
        )
    ref_frames, ref_total = per_frame_statistics(ref_reader, ref_corr, ref_quantum, n_groups, binning, "reference",
                                                 trim)
    tgt_frames, tgt_total = per_frame_statistics(tgt_reader, tgt_corr, tgt_quantum, n_groups, binning, "target", trim)
    window = settings.smoothing_window
    fits, ranges = [], []
    for index, (ref_stats, tgt_stats) in enumerate(zip(smoothed(ref_frames, window), smoothed(tgt_frames, window))):
        try:
            fits.append(fit_transforms(ref_stats, tgt_stats, options, *terrains))
        except ValueError as err:
            raise ValueError(f"{ref_reader.path} / {tgt_reader.path}, frame {index}: {err}") from err
        ranges.append(range_report(ref_frames[index].coordinate_range, tgt_frames[index].coordinate_range, tolerance))
    return SequenceFit(fits, list(range(len(fits))), ranges, ref_total, tgt_total)


def apply_sequence(ref_reader: ParticleSequenceReader, writer: ParticleSequenceWriter, ref_corr: Correspondence,
                   fitted: SequenceFit) -> None:
    """Pass 2: transform every reference frame and write it (times, densities and ids kept)."""
    for index, frame in enumerate(_progress(ref_reader, len(ref_reader), "B apply")):
        fit = fitted.fit_of_frame(index)
        positions, velocities = fit.apply(frame.positions, ref_corr.coordinate(frame.positions), frame.velocities)
        writer.write(frame.with_positions(positions, velocities))
        log.debug("method B frame %d/%d: %d particles", index + 1, len(ref_reader), len(frame))


# ----------------------------------------------------------------------------- reports
def _vector_columns(prefix: str, values: np.ndarray) -> dict[str, np.ndarray]:
    return {f"{prefix}_{axis}": values[:, k] for k, axis in enumerate("xyz")}


def groups_table(fitted: SequenceFit) -> pd.DataFrame:
    """One row per (frame, group): counts, centroids, frames, std devs, scales, det(S), flags."""
    import pandas as pd

    return pd.DataFrame(groups_columns(fitted))


def groups_columns(fitted: SequenceFit) -> dict[str, np.ndarray]:
    """``groups_table``'s columns, every frame's groups one after another (the stage writes them with
    ``riverstudy.io.tables.write_csv``, so method B's process needs no pandas)."""
    tables = []
    for frame, fit in zip(fitted.frame_labels, fitted.fits):
        n_groups = len(fit.valid)
        columns: dict[str, object] = {
            "frame": np.full(n_groups, frame),
            "group": np.arange(n_groups),
            "valid": fit.valid,
            "count_ref": fit.ref_counts,
            "count_target": fit.tgt_counts,
            "edge_ref_lo": fit.ref_edges[:-1],
            "edge_ref_hi": fit.ref_edges[1:],
            "edge_target_lo": fit.tgt_edges[:-1],
            "edge_target_hi": fit.tgt_edges[1:],
            "q_ref": fit.ref_coordinate,
            "q_target": fit.tgt_coordinate,
        }
        for prefix, frames, centroids in (("ref", fit.ref_frames, fit.ref_centroids),
                                          ("target", fit.tgt_frames, fit.tgt_centroids)):
            columns.update(_vector_columns(f"{prefix}_centroid", centroids))
            for row, name in enumerate(("tangent", "axis1", "axis2")):
                columns.update(_vector_columns(f"{prefix}_{name}", frames[:, row]))
        columns.update({
            "ref_std1": fit.ref_std[:, 0],
            "ref_std2": fit.ref_std[:, 1],
            "target_std1": fit.tgt_std[:, 0],
            "target_std2": fit.tgt_std[:, 1],
            "scale_tangent": fit.scales[:, 0],
            "scale_axis1": fit.scales[:, 1],
            "scale_axis2": fit.scales[:, 2],
            "det_S": fit.det_s,
            "flags": [";".join(sorted(flags)) if flags else "ok" for flags in fit.flags],
        })
        tables.append(columns)
    return {name: np.concatenate([np.asarray(table[name]) for table in tables]) for name in tables[0]}


def degenerate_reports(fitted: SequenceFit) -> dict:
    """Every degenerate case met, with the groups (per frame) and what was done."""
    reports = []
    totals: dict[str, int] = {}
    for frame, fit in zip(fitted.frame_labels, fitted.fits):
        for name, groups in fit.flag_groups().items():
            reports.append({"case": name, "frame": frame, "groups": groups, "action": FLAG_ACTIONS[name]})
            totals[name] = totals.get(name, 0) + len(groups)
    ranges = [dict(report, frame=frame) for frame, report in zip(fitted.frame_labels, fitted.ranges)]
    for report in ranges:
        if report["mismatch"]:
            reports.append({"case": "range_mismatch", "frame": report["frame"], "groups": [],
                            "action": report["action"], "relative_difference": report["relative_difference"]})
            totals["range_mismatch"] = totals.get("range_mismatch", 0) + 1
    return {"reports": reports, "counts": totals, "ranges": ranges}
