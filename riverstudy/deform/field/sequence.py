"""Method A over a stored particle sequence: terrains in, the field built once, every frame moved.

``deform_sequence`` is the whole pipeline: correspondences (sampled on the two terrains, or
read from ``method_a.correspondence_file``), the lattice enclosing both terrains, the pairs
and every stored particle (plus ``method_a.lattice_padding``, so the stage itself never
clamps; the clamped counts guard the library path, where a caller may pass any lattice),
the Laplace solve, then one frame in memory at a time through ``deform_frame`` into a writer.
It returns the field and the diagnostics; ``field_diagnostics`` is the stage's JSON.

Field file (HDF5, ``write_field`` / ``read_field``): root attributes ``origin`` (3,),
``spacing``, ``shape`` (3,), ``solver`` (JSON: unknowns, iterations) and the provenance
(config, seed, versions, method "A"); datasets ``field`` (nx, ny, nz, 3) displacement in
metres at node ``origin + spacing * (i, j, k)``, ``fixed_mask`` (nx, ny, nz) 1 where a
correspondence fixed the node, ``correspondences/p0`` and ``correspondences/p1`` (N, 3).
"""

from __future__ import annotations

import json
import logging
import time
from dataclasses import dataclass

import h5py
import numpy as np
from tqdm import tqdm

from riverstudy.budget import check_memory
from riverstudy.deform.field.laplace import solve_laplace
from riverstudy.deform.field.lattice import Lattice, check_spacing_resolves_channel
from riverstudy.deform.field.method import (
    FieldSettings,
    StreamingSummary,
    assign_correspondences,
    check_correspondences,
    deform_frame,
    read_correspondence_csv,
)
from riverstudy.io.atomic import atomic_output
from riverstudy.io.hdf5 import hdf5_output
from riverstudy.io.particles import ParticleSequenceReader
from riverstudy.io.provenance import provenance_json
from riverstudy.terrain.deform import sample_correspondences
from riverstudy.terrain.generate import RiverTerrain, load_terrain

log = logging.getLogger(__name__)

METHOD = "A"
INVERTED_VOLUME_CHANGE = -1.0  # det(I + grad v) - 1 at or below this: the field folds space over
LATTICE_NODE_BYTES = 1024  # per lattice node while the field is built and applied (measured: 540, cg + multigrid)


@dataclass
class FieldRun:
    """What ``deform_sequence`` made: the field on its lattice and how building and applying it went."""

    lattice: Lattice
    field: np.ndarray  # (nx, ny, nz, 3) displacement [m]
    fixed_mask: np.ndarray  # (nx, ny, nz) bool: nodes fixed by a correspondence
    p0: np.ndarray  # (N, 3) correspondence points on the base terrain
    p1: np.ndarray  # (N, 3) their images on the deformed terrain
    solver_stats: dict  # unknowns, iterations
    # correspondences_s, particle_bounds_s, assign_s, solve_s, field_build_s and apply_s (streaming
    # the frames through the writer, the writer's own work included)
    timings: dict[str, float]
    clamped_per_frame: list[int]
    volume_change: dict  # StreamingSummary of det(I + grad v) - 1 over every particle-frame
    particles_total: int
    inverted_particles: int = 0  # particle-frames where the field inverts space: det(I + grad v) <= 0


def load_terrains(paths: list[str], settings: FieldSettings) -> list[RiverTerrain]:
    """The terrains at ``paths``, each checked to be resolved by the lattice spacing."""
    terrains = [load_terrain(path) for path in paths]
    for path, terrain in zip(paths, terrains):
        narrowest = 2.0 * float(terrain.halfwidth(terrain.cl_s).min())
        check_spacing_resolves_channel(settings.lattice_spacing, narrowest, where=f"terrain {path}")
    return terrains


def correspondences(settings: FieldSettings, terrains: list[RiverTerrain]) -> tuple[np.ndarray, np.ndarray]:
    """The pairs (p0, p1): from the correspondence file, or sampled on (base, deformed) with the seed."""
    if settings.correspondence_file is not None:
        return read_correspondence_csv(settings.correspondence_file)
    base, deformed = terrains
    rng = np.random.default_rng(settings.seed)
    p0, p1 = sample_correspondences(base, deformed, settings.correspondences, settings.correspondence_band, rng)
    if same_terrain(base, deformed):
        # The same terrain maps every point onto itself; the channel-coordinate round trip
        # would add ~1e-16 m of noise, so a zero-strength deformation is the identity exactly.
        p1 = p0.copy()
    return p0, p1


def same_terrain(first: RiverTerrain, second: RiverTerrain) -> bool:
    """Equal parameters, ignoring zero-amplitude bends (a deformation at strength 0 adds them)."""

    def essential(params: dict) -> dict:
        return dict(params, bends=[bend for bend in params["bends"] if bend["amplitude"] != 0.0])

    if first is second:
        return True
    if not all("bends" in getattr(terrain, "params", {}) for terrain in (first, second)):
        return False  # a height-map terrain: the identity only for the same object
    return essential(first.params) == essential(second.params)


def frame_box(reader: ParticleSequenceReader, index: int) -> np.ndarray:
    """(2, 3) min/max corners of one frame's positions ((0, 3) for an empty frame): the box the
    writer stored with the frame where there is one, else from the frame's positions."""
    stored = getattr(reader, "stored_box", None)  # in-memory sequences have none: their positions are at hand
    box = stored(index) if stored is not None else None
    if box is not None:
        return box
    positions = reader.positions(index)
    if len(positions) == 0:
        return np.empty((0, 3))
    return np.vstack([positions.min(axis=0), positions.max(axis=0)])


def deform_sequence(reference: ParticleSequenceReader, writer, terrains: list[RiverTerrain],
                    settings: FieldSettings, memory_budget_mb: float | None = None,
                    pairs: tuple[np.ndarray, np.ndarray] | None = None) -> FieldRun:
    """Build the field (``terrains``: [base, deformed], or those given with a correspondence file)
    and write every reference frame moved by it to ``writer`` (anything with ``write(frame)``);
    a lattice needing more than ``memory_budget_mb`` (study.memory_budget_mb) is refused.

    ``reference`` is anything read like a ``ParticleSequenceReader`` (``len``, iteration,
    ``frame(i)``, ``positions(i)``, ``frame_size(i)``), e.g. an ``InMemorySequence``. ``pairs`` = (p0, p1) are
    given correspondences (the library call's); then the terrains, if any, only widen the
    lattice box.
    """
    timings: dict[str, float] = {}
    build_start = time.perf_counter()
    p0, p1 = check_correspondences(*pairs) if pairs is not None else correspondences(settings, terrains)
    timings["correspondences_s"] = time.perf_counter() - build_start

    tick = time.perf_counter()
    boxes = [frame_box(reference, index) for index in range(len(reference))]
    timings["particle_bounds_s"] = time.perf_counter() - tick

    tick = time.perf_counter()
    point_sets = [terrain.bounds() for terrain in terrains] + [p0, p1] + boxes
    lattice = Lattice.enclosing(point_sets, settings.lattice_spacing, settings.lattice_padding,
                                settings.max_lattice_nodes)
    check_memory(f"method A's lattice of {lattice.shape} nodes", lattice.n_nodes * LATTICE_NODE_BYTES,
                 memory_budget_mb, "raise method_a.lattice_spacing")
    fixed_mask, fixed_values = assign_correspondences(lattice, p0, p1, settings.splat)
    timings["assign_s"] = time.perf_counter() - tick

    tick = time.perf_counter()
    solver_stats: dict = {}
    field = solve_laplace(
        lattice,
        fixed_mask,
        fixed_values,
        solver=settings.solver,
        tol=settings.cg_tolerance,
        max_iterations=settings.cg_max_iterations,
        preconditioner=settings.cg_preconditioner,
        direct_max_unknowns=settings.direct_max_unknowns,
        stats=solver_stats,
    )
    timings["solve_s"] = time.perf_counter() - tick
    timings["field_build_s"] = time.perf_counter() - build_start
    log.info(
        "field on lattice %s (%d nodes, %d fixed) built in %.2f s (%s)",
        lattice.shape, lattice.n_nodes, solver_stats["n_fixed"], timings["field_build_s"], solver_stats,
    )

    apply_start = time.perf_counter()
    particles_total = int(sum(reference.frame_size(i) for i in range(len(reference))))
    # streamed statistics: one value per particle-frame would grow with the sequence
    clamped_per_frame, volume_change = [], StreamingSummary(particles_total)
    inverted = 0
    for index, frame in enumerate(tqdm(reference, total=len(reference), desc="method A", unit="frame",
                                       disable=None)):
        moved = deform_frame(field, lattice, frame.positions, frame.velocities)
        writer.write(frame.with_positions(moved.positions, moved.velocities))
        clamped_per_frame.append(int(moved.clamped.sum()))
        volume_change.add(moved.volume_change)
        inverted += int(np.count_nonzero(moved.volume_change <= INVERTED_VOLUME_CHANGE))
        log.debug("method A frame %d/%d: %d particles, %d clamped", index + 1, len(reference), len(frame),
                  clamped_per_frame[-1])
    timings["apply_s"] = time.perf_counter() - apply_start
    if inverted:
        log.warning("method A's field inverts space (det(I + grad v) <= 0) at %d of %d particle-frames: the "
                    "deformation is too strong for the lattice (see 'inverted' in the diagnostics)", inverted,
                    particles_total)
    return FieldRun(lattice, field, fixed_mask, p0, p1, solver_stats, timings, clamped_per_frame,
                    volume_change.result(), particles_total, inverted)


def field_diagnostics(run: FieldRun, timings: dict, settings: FieldSettings, config: dict, provenance: dict) -> dict:
    """The stage's diagnostics JSON (``timings``: the run's, as the stage accounts them)."""
    return {
        "method": METHOD,
        "timings": timings,
        "clamped_particles": {
            "total": int(sum(run.clamped_per_frame)),
            "per_frame_max": int(max(run.clamped_per_frame)),
            "per_frame": run.clamped_per_frame,
        },
        "volume_change": run.volume_change,
        "inverted": inverted_entry(run.inverted_particles, run.particles_total),
        "lattice": {
            "shape": list(run.lattice.shape),
            "origin": run.lattice.origin.tolist(),
            "spacing": run.lattice.spacing,
            "n_nodes": run.lattice.n_nodes,
            "n_fixed": int(run.fixed_mask.sum()),
        },
        "correspondences": {"count": len(run.p0), "source": settings.correspondence_source, "splat": settings.splat},
        "solver": run.solver_stats,
        "frames": len(run.clamped_per_frame),
        "particles_total": run.particles_total,
        # the stage's whole provenance (code digest and machine too, as every other method's JSON)
        "provenance": dict(provenance_json(provenance), config=config, seed=settings.seed),
    }


def inverted_entry(count: int, total: int) -> dict:
    """The diagnostics' flag of an inverting field: how many particle-frames it maps through a
    negative (or zero) volume, where det(I + grad v) <= 0 (volume change <= -1)."""
    return {"particle_frames": int(count), "fraction": count / total if total else 0.0,
            "criterion": "det(I + grad v) <= 0, i.e. volume change <= -1"}


def write_field(path, run: FieldRun, provenance: dict) -> None:
    """HDF5: ``field`` (nx, ny, nz, 3) displacement [m] at node origin + spacing * (i, j, k)."""
    lattice = run.lattice
    with atomic_output(path) as tmp, hdf5_output(tmp) as handle:
        for key, value in provenance.items():
            handle.attrs[key] = value
        handle.attrs["origin"] = lattice.origin
        handle.attrs["spacing"] = lattice.spacing
        handle.attrs["shape"] = np.asarray(lattice.shape, dtype=np.int64)
        handle.attrs["solver"] = json.dumps(run.solver_stats, sort_keys=True)
        handle.create_dataset("field", data=run.field, compression="gzip", shuffle=True)
        handle.create_dataset("fixed_mask", data=run.fixed_mask.astype(np.uint8), compression="gzip")
        group = handle.create_group("correspondences")
        group.create_dataset("p0", data=run.p0)
        group.create_dataset("p1", data=run.p1)


def read_field(path) -> tuple[Lattice, np.ndarray, np.ndarray]:
    """(lattice, field, fixed_mask) from a field file written by ``write_field``."""
    with h5py.File(path, "r") as handle:
        missing = [f"attribute '{key}'" for key in ("origin", "spacing", "shape") if key not in handle.attrs]
        missing += [f"dataset '{key}'" for key in ("field", "fixed_mask") if key not in handle]
        if missing:
            raise ValueError(f"{path}: not a method A field file (deform-field --field): it lacks {', '.join(missing)}")
        lattice = Lattice(handle.attrs["origin"], float(handle.attrs["spacing"]), tuple(handle.attrs["shape"]))
        return lattice, handle["field"][()], handle["fixed_mask"][()].astype(bool)


def field_image(lattice: Lattice, field: np.ndarray, fixed_mask: np.ndarray):
    """The field as pyvista ImageData (point data 'displacement', 'magnitude', 'fixed')."""
    import pyvista as pv

    image = pv.ImageData(dimensions=lattice.shape, spacing=(lattice.spacing,) * 3, origin=lattice.origin)
    # VTK orders points with x fastest; the lattice arrays are (i, j, k) in C order.
    displacement = field.transpose(2, 1, 0, 3).reshape(-1, 3)
    image.point_data["displacement"] = displacement
    image.point_data["magnitude"] = np.linalg.norm(displacement, axis=1)
    image.point_data["fixed"] = fixed_mask.transpose(2, 1, 0).ravel().astype(np.uint8)
    return image
