"""The incompressibility correction over particle sequences: one frame in memory at a time.

``FrameCorrector`` holds what every frame on one terrain shares (terrain boundary samples with
Akinci volumes, the terrain floor, the settings) and corrects one frame's positions, returning
the corrected frame and its report: compression before/after (``sph.density.density_statistics``
of the SPH density with the terrain boundary), how far particles moved (mean, 95th percentile,
largest: each bounds how far the shape moved, since a particle's nearest neighbour in the other
set is at most its own move away), iterations and particles pushed out of the terrain.

``CorrectingWriter`` corrects every frame on its way into a sequence writer: the method stages
use it to produce A+ / B+ in their own process (``--correct``), the ``correct`` stage to
correct any stored sequence; ``correction_diagnostics`` is the JSON both write.

Velocities are kept as the method produced them: the correction moves particles by fractions
of a spacing and does not know the flow, so re-deriving velocities from the moves would add
a non-physical impulse; densities are the SPH densities at the corrected positions.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from dataclasses import dataclass

import numpy as np
from tqdm import tqdm

from riverstudy.deform.correction.method import (BoundaryIndex, CorrectionResult, CorrectionSettings, TerrainFloor,
                                                 correct_positions)
from riverstudy.io.particles import Frame, ParticleSequenceReader, ParticleSequenceWriter
from riverstudy.sph.density import DENSITY_METRICS, density_statistics
from riverstudy.sph.kernels import spacing_of, support_radius_of

log = logging.getLogger(__name__)

# Per-frame report keys summarised over the sequence (frames with particles): mean, max or sum.
MEAN_KEYS = tuple(f"{stage}_{name}" for stage in ("before", "after") for name in DENSITY_METRICS) + (
    "displacement_mean_m", "displacement_mean_spacing", "displacement_p95_m", "displacement_p95_spacing",
    "iterations", "evaluations", "seconds")
MAX_KEYS = ("before_compression_max", "after_compression_max", "displacement_max_m", "displacement_max_spacing",
            "displacement_p95_spacing", "iterations", "seconds")
SUM_KEYS = ("particles", "pushed_out", "unconverged", "iterations", "seconds")


@dataclass
class FrameCorrector:
    settings: CorrectionSettings
    particle_radius: float
    rest_density: float
    boundary: BoundaryIndex  # terrain samples with Akinci volumes, sorted into cells once
    floor: TerrainFloor
    density_excess: float  # metrics.density_excess
    setup_seconds: float = 0.0  # terrain samples, floor table and index

    @classmethod
    def for_terrain(cls, config: dict, terrain, particle_radius: float, grid: tuple | None = None,
                    settings: CorrectionSettings | None = None) -> "FrameCorrector":
        """Boundary samples and floor of ``terrain`` for particles of ``particle_radius``.

        ``grid = (xs, ys, heights)`` is the terrain's height-field grid if already at hand
        (e.g. read from the terrain file); otherwise it is sampled from the terrain.
        ``settings`` replace the config's ``correction`` section (library calls).
        """
        from riverstudy.sph.boundary import terrain_boundary

        start = time.perf_counter()
        simulation = config["simulation"]
        settings = CorrectionSettings.from_config(config) if settings is None else settings
        boundary_positions, boundary_volumes = terrain_boundary(
            terrain, particle_radius, simulation["boundary_margin"], simulation.get("boundary_spacing"))
        floor = TerrainFloor(terrain, settings.terrain_clearance * particle_radius, grid)
        boundary = BoundaryIndex.build(boundary_positions, boundary_volumes,
                                       support_radius_of(particle_radius))
        return cls(settings, float(particle_radius), float(simulation["rest_density"]), boundary, floor,
                   float(config["metrics"]["density_excess"]), time.perf_counter() - start)

    @classmethod
    def for_terrain_file(cls, config: dict, path, particle_radius: float, terrain=None,
                         settings: CorrectionSettings | None = None) -> "FrameCorrector":
        """As ``for_terrain`` for the terrain file ``path`` (``terrain``: the same terrain, if already loaded);
        the floor table is the height-field grid stored in the file."""
        from riverstudy.terrain.generate import load_terrain

        return cls.for_terrain(config, terrain if terrain is not None else load_terrain(path), particle_radius,
                               terrain_grid(path), settings)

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
        spacing = spacing_of(self.particle_radius)
        count = len(before)
        row = {"particles": count, "iterations": result.iterations, "unconverged": int(not result.converged),
               "evaluations": result.evaluations, "seconds": seconds, "pushed_out": int(result.pushed_out.sum())}
        minimum = self.settings.interior_min_neighbours
        for stage, density, neighbours in (("before", result.initial_relative_density, result.initial_neighbour_count),
                                           ("after", result.relative_density, result.neighbour_count)):
            stats = density_statistics(self.rest_density * density, self.rest_density, neighbours >= minimum,
                                       self.density_excess)
            row.update({f"{stage}_{name}": value for name, value in stats.items()})
        if count:
            moved = np.linalg.norm(result.positions - before, axis=1)
            lengths = {"displacement_mean": float(moved.mean()), "displacement_p95": float(np.percentile(moved, 95)),
                       "displacement_max": float(moved.max())}
        else:
            lengths = dict.fromkeys(("displacement_mean", "displacement_p95", "displacement_max"), float("nan"))
        for name, value in lengths.items():
            row[f"{name}_m"] = value
            row[f"{name}_spacing"] = value / spacing
        return row


def terrain_grid(path) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """The height-field grid stored in a terrain file (x, y, height), or None if absent."""
    import h5py

    with h5py.File(path, "r") as handle:
        if not all(name in handle for name in ("x", "y", "height")):
            return None
        return handle["x"][()], handle["y"][()], handle["height"][()]


class CorrectingWriter:
    """A ``ParticleSequenceWriter`` front that corrects every frame before it is written.

    ``reports`` collects each frame's report (``FrameCorrector.report`` plus frame index and
    time); ``seconds`` the time spent correcting and reporting, not writing.
    """

    def __init__(self, writer: ParticleSequenceWriter, corrector: FrameCorrector):
        if abs(writer.particle_radius - corrector.particle_radius) > 1e-12 * corrector.particle_radius:
            raise ValueError(f"particle radius {writer.particle_radius} of the sequence differs from the "
                             f"corrector's {corrector.particle_radius}")
        self.writer = writer
        self.corrector = corrector
        self.reports: list[dict] = []
        self.seconds = 0.0

    def write(self, frame: Frame) -> None:
        start = time.perf_counter()
        corrected, row = self.corrector(frame)
        self.seconds += time.perf_counter() - start
        index = len(self.reports)
        self.reports.append({"frame": index, "time": frame.time, **row})
        log.debug("frame %d: %d particles, compression %.3g -> %.3g in %d iterations (%.3f s)", index,
                  row["particles"], row["before_compression_mean"], row["after_compression_mean"], row["iterations"],
                  row["seconds"])
        self.writer.write(corrected)

    def set_attrs(self, **attrs) -> None:
        self.writer.set_attrs(**attrs)

    @classmethod
    def for_terrain_file(cls, config: dict, writer: ParticleSequenceWriter, terrain_path, terrain=None
                         ) -> "CorrectingWriter":
        """In front of a method stage's ``writer``, onto the deformed terrain (file ``terrain_path``)."""
        if not terrain_path:
            raise ValueError("--correct needs the deformed terrain file (--deformed-terrain)")
        return cls(writer, FrameCorrector.for_terrain_file(config, terrain_path, writer.particle_radius, terrain))

    @property
    def timings(self) -> dict:
        """The correction's own cost: setup (terrain samples, floor) plus correcting and reporting the frames."""
        setup = self.corrector.setup_seconds
        return {"setup_s": setup, "frames_s": self.seconds,
                "iterate_s": float(sum(row["seconds"] for row in self.reports)), "correct_s": setup + self.seconds}


def correct_sequence(reader: ParticleSequenceReader, writer: ParticleSequenceWriter,
                     corrector: FrameCorrector) -> CorrectingWriter:
    """Correct every frame of ``reader`` into ``writer`` (streamed); the front holds reports and timings."""
    front = CorrectingWriter(writer, corrector)
    for index in tqdm(range(len(reader)), desc="correct", unit="frame", disable=None):
        front.write(reader.frame(index))
    return front


def correction_diagnostics(front: CorrectingWriter, config: dict, method: str, input_method: str,
                           provenance: dict, **extra) -> dict:
    """The diagnostics JSON of a corrected sequence (``extra`` entries are added as they are)."""
    from riverstudy.io.provenance import provenance_json

    corrector = front.corrector
    return {
        "method": method,
        "input_method": input_method,
        "correction": config["correction"],
        "settings": dataclasses.asdict(corrector.settings),  # as used (tolerance and dead band resolved)
        "particle_radius": corrector.particle_radius,
        "boundary_samples": int(len(corrector.boundary.positions)),
        "timings": front.timings,
        "overall": summarize(front.reports),
        "frames": front.reports,
        "provenance": provenance_json(provenance),
        **extra,
    }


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


def write_correction_diagnostics(path, front: CorrectingWriter, config: dict, method: str, input_method: str,
                                 provenance: dict, stage: str, method_diagnostics: dict | None, out,
                                 timings: dict | None = None) -> None:
    """Write ``correction_diagnostics`` (``timings`` replace the front's) and log their summary."""
    from riverstudy.io.atomic import write_json_atomic

    extra = {"method_diagnostics": method_diagnostics} if method_diagnostics is not None else {}
    diagnostics = correction_diagnostics(front, config, method, input_method, provenance, stage=stage, **extra)
    if timings is not None:
        diagnostics["timings"] = timings
    overall = diagnostics["overall"]
    log.info("%s: %d frames, mean interior compression %.4g -> %.4g, %d iterations in total, correction %.2f s -> %s",
             method, overall["frames"], overall.get("mean", {}).get("before_compression_mean", float("nan")),
             overall.get("mean", {}).get("after_compression_mean", float("nan")),
             overall.get("total", {}).get("iterations", 0), diagnostics["timings"]["correct_s"], out)
    write_json_atomic(path, diagnostics)
