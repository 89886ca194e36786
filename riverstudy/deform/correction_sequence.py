"""The incompressibility correction over particle sequences: one frame in memory at a time.

``FrameCorrector`` holds what every frame on one terrain shares (terrain boundary samples with
Akinci volumes, the terrain floor, the settings) and corrects one frame's positions, returning
the corrected frame and its report: compression before/after (``metrics.density`` statistics
of the SPH density with the terrain boundary), the Chamfer/Hausdorff distance between the set
before and after (``metrics.shape.shape_distances``: how far the correction moved the shape),
displacements, iterations and particles pushed out of the terrain.

Velocities are kept as the method produced them: the correction moves particles by fractions
of a spacing and does not know the flow, so re-deriving velocities from the moves would add
a non-physical impulse; densities are the SPH densities at the corrected positions.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import numpy as np
from tqdm import tqdm

from riverstudy.deform.correction import (BoundaryIndex, CorrectionResult, CorrectionSettings, TerrainFloor,
                                          correct_positions)
from riverstudy.io.particles import Frame, ParticleSequenceReader, ParticleSequenceWriter
from riverstudy.metrics.density import DENSITY_METRICS, density_statistics
from riverstudy.metrics.shape import SPACING_PER_RADIUS, shape_distances
from riverstudy.sph.kernels import support_radius_of

log = logging.getLogger(__name__)

# Per-frame report keys summarised over the sequence (frames with particles): mean, max or sum.
MEAN_KEYS = tuple(f"{stage}_{name}" for stage in ("before", "after") for name in DENSITY_METRICS) + (
    "chamfer_m", "chamfer_spacing", "hausdorff_m", "hausdorff_spacing", "displacement_mean_m",
    "displacement_mean_spacing", "iterations", "seconds")
MAX_KEYS = ("before_compression_max", "after_compression_max", "displacement_max_m", "displacement_max_spacing",
            "hausdorff_spacing", "iterations", "seconds")
SUM_KEYS = ("particles", "pushed_out", "unconverged", "iterations", "seconds")


@dataclass
class FrameCorrector:
    settings: CorrectionSettings
    particle_radius: float
    rest_density: float
    boundary: BoundaryIndex  # terrain samples with Akinci volumes, sorted into cells once
    floor: TerrainFloor
    density_excess: float  # metrics.density_excess
    hausdorff_percentile: float  # metrics.hausdorff_percentile
    workers: int = 1  # KD-tree threads for the shape distance

    @classmethod
    def for_terrain(cls, config: dict, terrain, particle_radius: float, grid: tuple | None = None,
                    workers: int = 1) -> "FrameCorrector":
        """Boundary samples and floor of ``terrain`` for particles of ``particle_radius``.

        ``grid = (xs, ys, heights)`` is the terrain's height-field grid if already at hand
        (e.g. read from the terrain file); otherwise it is sampled from the terrain.
        """
        from riverstudy.sph.boundary import terrain_boundary

        simulation = config["simulation"]
        settings = CorrectionSettings.from_config(config)
        boundary_positions, boundary_volumes = terrain_boundary(
            terrain, particle_radius, simulation["boundary_margin"], simulation.get("boundary_spacing"))
        floor = TerrainFloor(terrain, settings.terrain_clearance * particle_radius, grid)
        boundary = BoundaryIndex.build(boundary_positions, boundary_volumes,
                                       support_radius_of(particle_radius))
        return cls(settings, float(particle_radius), float(simulation["rest_density"]), boundary, floor, float(config["metrics"]["density_excess"]),
                   float(config["metrics"]["hausdorff_percentile"]), int(workers))

    def correct(self, positions: np.ndarray) -> CorrectionResult:
        return correct_positions(positions, self.particle_radius, self.settings, floor=self.floor,
                                 boundary=self.boundary)

    def __call__(self, frame: Frame) -> tuple[Frame, dict]:
        """The corrected frame (same ids and velocities, new positions and SPH densities) and its report."""
        start = time.perf_counter()
        result = self.correct(frame.positions)
        seconds = time.perf_counter() - start
        corrected = Frame(frame.time, result.positions, frame.velocities, self.rest_density * result.relative_density,
                          frame.ids)
        return corrected, self.report(frame.positions, result, seconds)

    def report(self, before: np.ndarray, result: CorrectionResult, seconds: float) -> dict:
        spacing = SPACING_PER_RADIUS * self.particle_radius
        count = len(before)
        row = {"particles": count, "iterations": result.iterations, "unconverged": int(not result.converged),
               "evaluations": result.evaluations, "seconds": seconds,
               "pushed_out": int(result.pushed_out.sum())}
        minimum = self.settings.interior_min_neighbours
        for stage, density, neighbours in (("before", result.initial_relative_density, result.initial_neighbour_count),
                                           ("after", result.relative_density, result.neighbour_count)):
            stats = density_statistics(self.rest_density * density, self.rest_density, neighbours >= minimum,
                                       self.density_excess)
            row.update({f"{stage}_{name}": value for name, value in stats.items()})
        if count:
            distances = shape_distances(result.positions, before, self.hausdorff_percentile, self.workers)
            moved = np.linalg.norm(result.positions - before, axis=1)
            lengths = {"chamfer": distances.chamfer, "hausdorff": distances.hausdorff,
                       "displacement_mean": float(moved.mean()), "displacement_max": float(moved.max())}
        else:
            lengths = dict.fromkeys(("chamfer", "hausdorff", "displacement_mean", "displacement_max"), float("nan"))
        for name, value in lengths.items():
            row[f"{name}_m"] = value
            row[f"{name}_spacing"] = value / spacing
        return row


def correct_sequence(reader: ParticleSequenceReader, writer: ParticleSequenceWriter,
                     corrector: FrameCorrector) -> list[dict]:
    """Correct every frame of ``reader`` into ``writer`` (streamed); the per-frame reports."""
    if abs(reader.particle_radius - corrector.particle_radius) > 1e-12 * corrector.particle_radius:
        raise ValueError(f"{reader.path}: particle radius {reader.particle_radius} differs from the corrector's "
                         f"{corrector.particle_radius}")
    reports = []
    for index in tqdm(range(len(reader)), desc="correct", unit="frame", disable=None):
        frame = reader.frame(index)
        corrected, row = corrector(frame)
        writer.write(corrected)
        row = {"frame": index, "time": frame.time, **row}
        reports.append(row)
        log.debug("frame %d: %d particles, compression %.3g -> %.3g in %d iterations (%.3f s)", index,
                  row["particles"], row["before_compression_mean"], row["after_compression_mean"], row["iterations"],
                  row["seconds"])
    return reports


def summarize(reports: list[dict]) -> dict:
    """Sequence-level figures over the frames with particles: {"mean": ..., "max": ..., "total": ...}."""
    rows = [row for row in reports if row["particles"] > 0]
    summary: dict = {"frames": len(reports), "empty_frames": len(reports) - len(rows)}
    if not rows:
        return summary

    def column(key):
        return np.array([row[key] for row in rows], dtype=np.float64)

    summary["mean"] = {key: float(np.nanmean(column(key))) if np.isfinite(column(key)).any() else float("nan")
                       for key in MEAN_KEYS}
    summary["max"] = {key: float(np.nanmax(column(key))) if np.isfinite(column(key)).any() else float("nan")
                      for key in MAX_KEYS}
    summary["total"] = {key: float(column(key).sum()) if key == "seconds" else int(column(key).sum())
                        for key in SUM_KEYS}
    before, after = summary["mean"]["before_compression_mean"], summary["mean"]["after_compression_mean"]
    summary["compression_reduction"] = before / after if after > 0 else None  # None: nothing left
    return summary
