"""The deformation methods as a library: a user's particle frames and terrain data in, arrays out.

Three calls, each running the same sequence functions as the workflow's stages
(``deform-field``, ``deform-pca``, ``correct``) on frames held in memory
(``InMemorySequence`` in, ``FrameCollector`` out), with settings objects whose defaults are
the config schema's (``FieldSettings.defaults(...)``, ``PcaSettings.defaults(...)``,
``CorrectionSettings.defaults(...)``; keys as in the config, validated the same way):

- ``deform_field(frames, correspondences)``: method A, a Laplace-smoothed displacement field
  from point pairs (p0 on the old terrain, p1 on the new) moving every particle;
- ``deform_pca(reference_frames, target_frames, ...)``: method B, per-group PCA transforms
  that fit a high-res reference to a low-res target simulated on the new terrain (grouped by
  the distance from an origin, or by arc length along a channel centerline: B-flow);
- ``deform_transfer(reference_frames, target_frames, ...)``: method C, optimal transport of the
  reference's water onto each target frame, smoothed by method A's Laplace lattice;
- ``correct(frames, terrain, particle_radius)``: the incompressibility correction (A+, B+, C+).

A frame is a ``Frame`` (``time``, ``positions`` (N, 3), ``velocities`` (N, 3), ``density``
(N,), ``ids`` (N,)); the calls also take a mapping with those keys (all but ``positions``
optional) or a bare (N, 3) position array, and always return ``Frame`` objects. Lengths are
metres; ``particle_radius`` is r of the particle set (spacing 2 r, see docs/conventions.md).

Files: ``read_frames(path)`` reads an H5Part file or a folder / pattern of per-frame .vtp or
.ply files (``.frames``, ``.particle_radius``, ``.format``), ``write_frames(path, frames,
format, particle_radius)`` writes them back in that format (``riverstudy.io.formats``);
``frame_polydata`` / ``read_polydata`` give ``pyvista.PolyData`` per frame.

Example (also in the README, where a test runs it)::

    import numpy as np
    from riverstudy import methods

    rng = np.random.default_rng(0)
    water = rng.uniform([0, 0, 0], [1, 0.2, 0.1], size=(2000, 3))
    p0 = rng.uniform([-0.1, -0.1, -0.1], [1.1, 0.3, 0.2], size=(500, 3))
    p1 = p0 + [0.0, 0.05, 0.0]                      # the new terrain: shifted 5 cm sideways
    result = methods.deform_field([water], (p0, p1), methods.FieldSettings.defaults(lattice_spacing=0.05))
    moved = result.frames[0].positions             # (2000, 3)
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from riverstudy.config import default_config
from riverstudy.deform.correction.method import CorrectionSettings
from riverstudy.deform.field.method import FieldSettings, read_correspondence_csv
from riverstudy.deform.field.lattice import Lattice
from riverstudy.deform.pca.method import PcaSettings
from riverstudy.deform.transfer.method import TransferSettings
from riverstudy.io.formats import read_frames, write_frames
from riverstudy.io.particles import Frame, FrameCollector, InMemorySequence
from riverstudy.io.vtk import frame_polydata, read_polydata
from riverstudy.terrain.centerline import Centerline

__all__ = [
    "Frame", "FieldSettings", "PcaSettings", "TransferSettings", "CorrectionSettings", "Centerline",
    "as_frames", "deform_field", "deform_pca", "deform_transfer", "correct", "FieldResult", "PcaResult",
    "TransferResult", "CorrectionResult",
    "read_frames", "write_frames", "frame_polydata", "read_polydata",
]


# ------------------------------------------------------------------------------ frames
def as_frames(frames, rest_density: float | None = None) -> list[Frame]:
    """``Frame`` objects from frames, mappings or bare (N, 3) position arrays.

    Missing velocities are zero, ids 0..N-1, densities the rest density
    (``simulation.rest_density``), times the frame index.
    """
    if isinstance(frames, (np.ndarray, Mapping, Frame)):
        raise TypeError("frames must be a sequence of frames (a list with one entry per frame), "
                        f"got a single {type(frames).__name__}")
    if rest_density is None:
        rest_density = default_config()["simulation"]["rest_density"]
    out = []
    for index, item in enumerate(frames):
        if isinstance(item, Frame):
            out.append(item)
            continue
        fields = dict(item) if isinstance(item, Mapping) else {"positions": item}
        unknown = set(fields) - {"positions", "velocities", "ids", "density", "time"}
        if unknown or "positions" not in fields:
            raise ValueError(f"frame {index}: a frame mapping holds 'positions' and optionally 'velocities', "
                             f"'ids', 'density', 'time'; got keys {sorted(fields)}")
        positions = np.asarray(fields["positions"], dtype=np.float64)
        if positions.ndim != 2 or positions.shape[1] != 3:
            raise ValueError(f"frame {index}: positions must be (N, 3), got {positions.shape}")
        count = len(positions)
        velocities = fields.get("velocities")
        ids = fields.get("ids")
        density = fields.get("density")
        frame = Frame(float(fields.get("time", index)), positions,
                      np.zeros((count, 3)) if velocities is None else np.asarray(velocities, dtype=np.float64),
                      np.full(count, float(rest_density)) if density is None else np.asarray(density, np.float64),
                      np.arange(count, dtype=np.int64) if ids is None else np.asarray(ids, dtype=np.int64))
        if frame.velocities.shape != (count, 3) or frame.density.shape != (count,) or frame.ids.shape != (count,):
            raise ValueError(f"frame {index}: velocities {frame.velocities.shape}, density {frame.density.shape} and "
                             f"ids {frame.ids.shape} must match positions {positions.shape}: (N, 3), (N,), (N,)")
        out.append(frame)
    if not out:
        raise ValueError("no frames given")
    for index, frame in enumerate(out):
        if not (np.isfinite(frame.positions).all() and np.isfinite(frame.velocities).all()):
            raise ValueError(f"frame {index}: positions or velocities contain NaN or inf")
    return out


def _sequence(frames, particle_radius: float | None, label: str) -> InMemorySequence:
    """The frames as a reader; a radius is only needed where the method uses it (B, the correction)."""
    return InMemorySequence(as_frames(frames), 1.0 if particle_radius is None else particle_radius, label=label)


# ------------------------------------------------------------------------------ method A
@dataclass
class FieldResult:
    """Method A's output: the moved frames and the field that moved them."""

    frames: list[Frame]
    lattice: Lattice
    field: np.ndarray  # (nx, ny, nz, 3) displacement [m] at node lattice.origin + spacing * (i, j, k)
    fixed_mask: np.ndarray  # (nx, ny, nz) nodes fixed by a correspondence
    diagnostics: dict  # solver, timings, clamped particles, volume change det(I + grad v) - 1
    correspondences: tuple[np.ndarray, np.ndarray]  # the pairs (p0, p1) used (given or sampled)

    def field_image(self):
        """The field as ``pyvista.ImageData`` (point data displacement, magnitude, fixed): save as .vti."""
        from riverstudy.deform.field.sequence import field_image

        return field_image(self.lattice, self.field, self.fixed_mask)


def deform_field(frames, correspondences, settings: FieldSettings | None = None, *,
                 memory_budget_mb: float | None = None) -> FieldResult:
    """Method A on ``frames`` with the terrain correspondences: point pairs (p0, p1), a CSV
    x0,y0,z0,x1,y1,z1, or a terrain pair (old, new) with channel coordinates (a procedural
    terrain or a ``HeightMapTerrain`` with its centerline), on which
    ``settings.correspondences`` pairs are sampled through equal (s, n) with ``settings.seed``.

    The lattice encloses the pairs, the terrains and every particle (plus
    ``settings.lattice_padding``); ``settings`` defaults to ``FieldSettings.defaults()``
    (the config's ``method_a``).
    """
    from riverstudy.deform.field.sequence import deform_sequence

    settings = FieldSettings.defaults() if settings is None else settings
    terrains: list = []
    if isinstance(correspondences, (str, os.PathLike)):
        pairs = read_correspondence_csv(correspondences)
    else:
        pairs = tuple(correspondences)
        if len(pairs) != 2:
            raise ValueError("correspondences are a pair (p0, p1) of (N, 3) arrays, a terrain pair (old, new) "
                             "or a CSV file path")
        if all(hasattr(terrain, "surface_point") for terrain in pairs):
            terrains, pairs = list(pairs), None
    reference = _sequence(frames, None, "frames")
    collector = FrameCollector(reference.particle_radius)
    run = deform_sequence(reference, collector, terrains, settings, memory_budget_mb, pairs=pairs)
    diagnostics = {
        "solver": run.solver_stats, "timings": run.timings, "clamped_per_frame": run.clamped_per_frame,
        "volume_change": run.volume_change, "inverted_particle_frames": run.inverted_particles,
        "correspondences": len(run.p0),
    }
    return FieldResult(collector.frames, run.lattice, run.field, run.fixed_mask, diagnostics, (run.p0, run.p1))


# ------------------------------------------------------------------------------ method B
@dataclass
class PcaResult:
    """Method B's output: the moved reference frames, the fit(s), the per-group table."""

    frames: list[Frame]
    fit: object  # riverstudy.deform.pca.sequence.SequenceFit
    groups: pd.DataFrame  # one row per (frame, group): counts, centroids, axes, scales, det(S), flags
    degenerate: dict  # degenerate cases met and what was done (riverstudy.deform.pca.method)


def grouping(origin=None, centerline=None, frames: list[Frame] | None = None):
    """The grouping coordinate of one set: distance from ``origin`` (method B) or arc length
    along ``centerline`` (a ``Centerline`` or its (M, 2) points; B-flow)."""
    from riverstudy.deform.pca.sequence import Correspondence

    if centerline is not None:
        channel = centerline if hasattr(centerline, "to_channel") else Centerline(centerline)
        # the statistics' origin only keeps the sums precise: any point near the water will do
        middle = np.mean(frames[0].positions, axis=0) if frames and len(frames[0]) else np.zeros(3)
        return Correspondence("flow", middle if origin is None else origin, channel)
    if origin is None:
        raise ValueError("method B groups by the distance from an origin (where the water enters, e.g. the emitter) "
                         "or by arc length along a centerline: give reference_origin/target_origin or "
                         "reference_centerline/target_centerline")
    return Correspondence("standard", origin)


def deform_pca(reference_frames, target_frames, *, reference_radius: float, target_radius: float,
               reference_origin=None, target_origin=None, reference_centerline=None, target_centerline=None,
               settings: PcaSettings | None = None) -> PcaResult:
    """Method B: fit the high-res ``reference_frames`` (particle radius ``reference_radius``, on
    the old terrain) to the low-res ``target_frames`` (``target_radius``, on the new terrain).

    Grouping: the distance from ``reference_origin`` / ``target_origin`` (each set's emitter),
    or with both centerlines the arc length along them (B-flow). ``settings`` defaults to
    ``PcaSettings.defaults()`` (the config's ``method_b``).
    """
    from riverstudy.deform.pca.sequence import apply_sequence, degenerate_reports, fit_sequence, groups_table

    settings = PcaSettings.defaults() if settings is None else settings
    if (reference_centerline is None) != (target_centerline is None):
        raise ValueError("B-flow needs both centerlines (reference_centerline and target_centerline)")
    reference = _sequence(reference_frames, reference_radius, "reference frames")
    target = _sequence(target_frames, target_radius, "target frames")
    ref_grouping = grouping(reference_origin, reference_centerline, reference.frames)
    tgt_grouping = grouping(target_origin, target_centerline, target.frames)
    fitted = fit_sequence(reference, target, ref_grouping, tgt_grouping, settings)
    collector = FrameCollector(reference.particle_radius)
    apply_sequence(reference, collector, ref_grouping, fitted)
    return PcaResult(collector.frames, fitted, groups_table(fitted), degenerate_reports(fitted))


# ------------------------------------------------------------------------------ method C
@dataclass
class TransferResult:
    """Method C's output: the carried reference frames and how each frame's transport went."""

    frames: list[Frame]
    lattice: Lattice
    per_frame: list[dict]  # bins, plan cost, Laplace statistics, uncovered mass
    timings: dict


def deform_transfer(reference_frames, target_frames, *, reference_radius: float, target_radius: float,
                    settings: TransferSettings | None = None, memory_budget_mb: float | None = None) -> TransferResult:
    """Method C: carry each high-res reference frame onto its low-res target frame (paired frame by
    frame: equal counts). ``settings`` defaults to ``TransferSettings.defaults()`` (the config's
    ``method_c``, with ``method_a``'s Laplace solver)."""
    from riverstudy.deform.transfer.sequence import transfer_sequence

    settings = TransferSettings.defaults() if settings is None else settings
    reference = _sequence(reference_frames, reference_radius, "reference frames")
    target = _sequence(target_frames, target_radius, "target frames")
    collector = FrameCollector(reference.particle_radius)
    run = transfer_sequence(reference, target, collector, settings, memory_budget_mb)
    return TransferResult(collector.frames, run.lattice, run.frames, run.timings)


# ------------------------------------------------------------------------------ correction
@dataclass
class CorrectionResult:
    frames: list[Frame]  # corrected positions, SPH densities at them; velocities and ids kept
    reports: list[dict]  # per frame: compression before/after, moves, iterations, pushed out
    timings: dict


def correct(frames, terrain, particle_radius: float, settings: CorrectionSettings | None = None,
            config: dict | None = None) -> CorrectionResult:
    """The incompressibility correction of (deformed) ``frames`` on ``terrain`` (a terrain object
    or a terrain file): variants A+ / B+.

    ``settings`` default to ``CorrectionSettings.defaults()``; ``config`` overrides the other
    sections the correction reads (``simulation``: rest density, boundary sampling;
    ``metrics``: interior neighbours, density excess), as section -> keys.
    """
    from riverstudy.deform.correction.sequence import FrameCorrector, correct_sequence

    full = default_config(config)
    sequence = _sequence(frames, particle_radius, "frames")
    if isinstance(terrain, (str, os.PathLike)):
        corrector = FrameCorrector.for_terrain_file(full, terrain, particle_radius, settings=settings)
    else:
        corrector = FrameCorrector.for_terrain(full, terrain, particle_radius, settings=settings)
    collector = FrameCollector(particle_radius)
    front = correct_sequence(sequence, collector, corrector)
    return CorrectionResult(collector.frames, front.reports, front.timings)
