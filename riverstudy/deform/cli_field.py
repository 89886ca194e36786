"""Method A: deform a stored particle sequence with a Laplace-smoothed terrain displacement field.

Correspondences come from the two terrain files (``method_a.correspondences`` pairs sampled
with the study seed) or from ``method_a.correspondence_file`` (CSV x0,y0,z0,x1,y1,z1; then
the terrain files are optional). Writes the deformed sequence, the field on its lattice
(HDF5, optionally .vti for ParaView) and a diagnostics JSON (timings, clamped particles,
volume change det(I + grad v) - 1). All outputs appear together, only on success.
With ``--correct`` every frame is corrected for incompressibility before it is written
(variant A+, in this process; see ``riverstudy.deform.cli_pca``).

The lattice encloses both terrains, the correspondence points and every stored particle
(plus ``method_a.lattice_padding``), so the stage itself never clamps; the clamped counts
in the diagnostics guard the library path, where a caller may pass any lattice.

Field file (HDF5): root attributes ``origin`` (3,), ``spacing``, ``shape`` (3,), ``solver``
(JSON: unknowns, iterations) and the provenance (config, seed, versions, method "A");
datasets ``field`` (nx, ny, nz, 3) displacement in metres at node
``origin + spacing * (i, j, k)``, ``fixed_mask`` (nx, ny, nz) 1 where a correspondence
fixed the node, ``correspondences/p0`` and ``correspondences/p1`` (N, 3).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import time

import h5py
import numpy as np
from tqdm import tqdm

from riverstudy.deform.cli_pca import add_correct_argument, correcting_writer
from riverstudy.deform.vector_field import (
    Lattice,
    StreamingSummary,
    assign_correspondences,
    check_spacing_resolves_channel,
    deform_frame,
    read_correspondence_csv,
    solve_laplace,
)
from riverstudy.io.atomic import atomic_output
from riverstudy.io.particles import ParticleSequenceReader, ParticleSequenceWriter
from riverstudy.io.provenance import derived_attrs, provenance_attrs
from riverstudy.stage import add_config_argument, load_stage_config
from riverstudy.terrain.deform import sample_correspondences
from riverstudy.terrain.generate import RiverTerrain, load_terrain

log = logging.getLogger(__name__)

METHOD = "A"


def configure(parser: argparse.ArgumentParser) -> None:
    add_config_argument(parser)
    parser.add_argument("--reference", required=True, help="stored high-resolution particle sequence (H5Part)")
    parser.add_argument("--base-terrain", help="terrain HDF5 the reference was simulated on (T0)")
    parser.add_argument("--deformed-terrain", help="deformed terrain HDF5 (T1)")
    parser.add_argument("--out", required=True, help="deformed particle sequence (H5Part)")
    parser.add_argument("--field", required=True, help="the displacement field on its lattice (HDF5)")
    parser.add_argument("--field-vti", help="also write the field as VTK image data (.vti) for ParaView")
    parser.add_argument("--diagnostics", required=True, help="diagnostics JSON (timings, clamping, volume change)")
    add_correct_argument(parser)


def run(args: argparse.Namespace) -> None:
    started = time.perf_counter()
    config = load_stage_config(args)
    method = config["method_a"]
    seed = config["study"]["seed"]
    terrains = _load_terrains(args, method)
    timings: dict[str, float] = {}

    with ParticleSequenceReader(args.reference) as reference:
        build_start = time.perf_counter()
        p0, p1, source = _correspondences(method, terrains, seed)
        timings["correspondences_s"] = time.perf_counter() - build_start

        tick = time.perf_counter()
        boxes = [frame_box(reference, index) for index in range(len(reference))]
        timings["particle_bounds_s"] = time.perf_counter() - tick

        tick = time.perf_counter()
        point_sets = [terrain.bounds() for terrain in terrains] + [p0, p1] + boxes
        lattice = Lattice.enclosing(
            point_sets, method["lattice_spacing"], method["lattice_padding"], method["max_lattice_nodes"]
        )
        fixed_mask, fixed_values = assign_correspondences(lattice, p0, p1, method["splat"])
        timings["assign_s"] = time.perf_counter() - tick

        tick = time.perf_counter()
        solver_stats: dict = {}
        field = solve_laplace(
            lattice,
            fixed_mask,
            fixed_values,
            solver=method["solver"],
            tol=method["cg_tolerance"],
            max_iterations=method["cg_max_iterations"],
            preconditioner=method["cg_preconditioner"],
            direct_max_unknowns=method["direct_max_unknowns"],
            stats=solver_stats,
        )
        timings["solve_s"] = time.perf_counter() - tick
        timings["field_build_s"] = time.perf_counter() - build_start
        log.info(
            "field on lattice %s (%d nodes, %d fixed) built in %.2f s (%s)",
            lattice.shape, lattice.n_nodes, solver_stats["n_fixed"], timings["field_build_s"], solver_stats,
        )

        provenance = provenance_attrs(
            config,
            seed,
            stage="deform-field",
            method=f"{METHOD}+" if args.correct else METHOD,
            reference_file=str(args.reference),
            base_terrain_file=str(args.base_terrain or ""),
            deformed_terrain_file=str(args.deformed_terrain or ""),
            correspondence_source=source,
        )
        with contextlib.ExitStack() as outputs:
            field_tmp = outputs.enter_context(atomic_output(args.field))
            vti_tmp = outputs.enter_context(atomic_output(args.field_vti)) if args.field_vti else None
            diagnostics_tmp = outputs.enter_context(atomic_output(args.diagnostics))
            writer = outputs.enter_context(
                ParticleSequenceWriter(
                    args.out, derived_attrs(reference.attrs, provenance, "reference"), reference.particle_radius,
                    reference.frame_rate,
                )
            )
            front = correcting_writer(args, config, writer, args.deformed_terrain,
                                      terrains[-1] if args.deformed_terrain else None)
            apply_start = time.perf_counter()
            particles_total = int(sum(reference.frame_size(i) for i in range(len(reference))))
            # streamed statistics: one value per particle-frame would grow with the sequence
            clamped_per_frame, volume_change = [], StreamingSummary(particles_total)
            for index, frame in enumerate(tqdm(reference, total=len(reference), desc="method A", unit="frame",
                                               disable=None)):
                moved = deform_frame(field, lattice, frame.positions, frame.velocities)
                (front or writer).write(frame.with_positions(moved.positions, moved.velocities))
                clamped_per_frame.append(int(moved.clamped.sum()))
                volume_change.add(moved.volume_change)
                log.debug("method A frame %d/%d: %d particles, %d clamped", index + 1, len(reference), len(frame),
                          clamped_per_frame[-1])
            timings["apply_s"] = time.perf_counter() - apply_start - (front.seconds if front else 0.0)

            write_field(field_tmp, lattice, field, fixed_mask, p0, p1, provenance, solver_stats)
            if vti_tmp is not None:
                field_image(lattice, field, fixed_mask).save(vti_tmp)
            timings["total_s"] = time.perf_counter() - started
            diagnostics = {
                "method": METHOD,
                "timings": timings,
                "clamped_particles": {
                    "total": int(sum(clamped_per_frame)),
                    "per_frame_max": int(max(clamped_per_frame)),
                    "per_frame": clamped_per_frame,
                },
                "volume_change": volume_change.result(),
                "lattice": {
                    "shape": list(lattice.shape),
                    "origin": lattice.origin.tolist(),
                    "spacing": lattice.spacing,
                    "n_nodes": lattice.n_nodes,
                    "n_fixed": int(fixed_mask.sum()),
                },
                "correspondences": {"count": len(p0), "source": source, "splat": method["splat"]},
                "solver": solver_stats,
                "frames": len(reference),
                "particles_total": particles_total,
                "provenance": {
                    "config": config,
                    "seed": seed,
                    "versions": json.loads(provenance["versions"]),
                    "created": provenance["created"],
                },
            }
            writer.set_attrs(method_a_diagnostics=json.dumps({k: diagnostics[k] for k in ("timings", "volume_change")}))
            if front:
                writer.set_attrs(timings=json.dumps(dict(timings, correction=front.timings)))
                from riverstudy.deform.correction_sequence import write_correction_diagnostics

                write_correction_diagnostics(diagnostics_tmp, front, config, f"{METHOD}+", METHOD,
                                             provenance, "deform-field", diagnostics, args.out)
            else:
                diagnostics_tmp.write_text(json.dumps(diagnostics, indent=2, sort_keys=True) + "\n")
    log.info(
        "method A: %d frames, field %.2f s, apply %.2f s, %d clamped -> %s",
        len(clamped_per_frame), timings["field_build_s"], timings["apply_s"], sum(clamped_per_frame), args.out,
    )


def _load_terrains(args: argparse.Namespace, method: dict) -> list[RiverTerrain]:
    given = [path for path in (args.base_terrain, args.deformed_terrain) if path]
    if method["correspondence_file"] is None and len(given) != 2:
        raise ValueError(
            "--base-terrain and --deformed-terrain are both required unless method_a.correspondence_file "
            "provides the correspondences"
        )
    terrains = [load_terrain(path) for path in given]
    for path, terrain in zip(given, terrains):
        narrowest = 2.0 * float(terrain.halfwidth(terrain.cl_s).min())
        check_spacing_resolves_channel(method["lattice_spacing"], narrowest, where=f"terrain {path}")
    return terrains


def _correspondences(method: dict, terrains: list[RiverTerrain], seed: int) -> tuple[np.ndarray, np.ndarray, str]:
    if method["correspondence_file"] is not None:
        p0, p1 = read_correspondence_csv(method["correspondence_file"])
        return p0, p1, f"file:{method['correspondence_file']}"
    base, deformed = terrains
    rng = np.random.default_rng(seed)
    p0, p1 = sample_correspondences(base, deformed, method["correspondences"], method["correspondence_band"], rng)
    if same_terrain(base, deformed):
        # The same terrain maps every point onto itself; the channel-coordinate round trip
        # would add ~1e-16 m of noise, so a zero-strength deformation is the identity exactly.
        p1 = p0.copy()
    return p0, p1, "sampled"


def same_terrain(first: RiverTerrain, second: RiverTerrain) -> bool:
    """Equal parameters, ignoring zero-amplitude bends (a deformation at strength 0 adds them)."""

    def essential(params: dict) -> dict:
        return dict(params, bends=[bend for bend in params["bends"] if bend["amplitude"] != 0.0])

    return essential(first.params) == essential(second.params)


def frame_box(reader: ParticleSequenceReader, index: int) -> np.ndarray:
    """(2, 3) min/max corners of one frame's positions ((0, 3) for an empty frame)."""
    positions = reader.frame(index).positions
    if len(positions) == 0:
        return np.empty((0, 3))
    return np.vstack([positions.min(axis=0), positions.max(axis=0)])


def write_field(path, lattice: Lattice, field: np.ndarray, fixed_mask: np.ndarray, p0, p1, provenance: dict,
                solver_stats: dict) -> None:
    """HDF5: ``field`` (nx, ny, nz, 3) displacement [m] at node origin + spacing * (i, j, k)."""
    with h5py.File(path, "w") as handle:
        for key, value in provenance.items():
            handle.attrs[key] = value
        handle.attrs["origin"] = lattice.origin
        handle.attrs["spacing"] = lattice.spacing
        handle.attrs["shape"] = np.asarray(lattice.shape, dtype=np.int64)
        handle.attrs["solver"] = json.dumps(solver_stats, sort_keys=True)
        handle.create_dataset("field", data=field, compression="gzip", shuffle=True)
        handle.create_dataset("fixed_mask", data=fixed_mask.astype(np.uint8), compression="gzip")
        group = handle.create_group("correspondences")
        group.create_dataset("p0", data=p0)
        group.create_dataset("p1", data=p1)


def read_field(path) -> tuple[Lattice, np.ndarray, np.ndarray]:
    """(lattice, field, fixed_mask) from a field file written by this stage."""
    with h5py.File(path, "r") as handle:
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
