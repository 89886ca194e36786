"""Method C over particle sequences: the reference and the target paired frame by frame.

``transfer_sequence`` reads both sequences one frame pair at a time: every pair gives its
field on one lattice shared by the whole sequence (enclosing every frame of both sets plus
``method_c.lattice_padding``; a plan every ``method_c.plan_stride`` frames), ``SmoothedFields`` makes
every frame's field from the plans' fields by a local-linear fit in time (``TimeKernel``, Gaussian
of ``method_c.time_sigma`` frames), each reference frame is carried by its field (velocities
from its own target frame), ``PathSmoother`` smooths every particle's displacement along its own
path (``method_c.path_sigma`` frames), and the frames go to the writer. The frame pairs waiting
for their field and the key fields they need are held: about ``2 * 3 * time_sigma / plan_stride``
fields and ``3 * (time_sigma + path_sigma) + plan_stride`` frames.
"""

from __future__ import annotations

import logging
import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np
from tqdm import tqdm

from riverstudy.budget import check_memory
from riverstudy.deform.field.lattice import Lattice
from riverstudy.deform.field.method import StreamingSummary
from riverstudy.deform.field.sequence import INVERTED_VOLUME_CHANGE, LATTICE_NODE_BYTES, frame_box, inverted_entry
from riverstudy.deform.transfer.method import (PathSmoother, SmoothedFields, TimeKernel, TransferSettings, carry, frame_field,
                                               is_key_frame)
from riverstudy.io.particles import ParticleSequenceReader, check_paired

log = logging.getLogger(__name__)

METHOD = "C"


@dataclass
class TransferRun:
    """What ``transfer_sequence`` did: the lattice, per-frame statistics and timings."""

    lattice: Lattice
    timings: dict[str, float]  # bounds_s, transport_s (plans + fields), apply_s (carry + write)
    frames: list[dict] = field(default_factory=list)  # per frame: bins, plan cost, Laplace stats, uncovered
    volume_change: dict = field(default_factory=dict)
    particles_total: int = 0
    inverted_particles: int = 0


def time_kernel(settings: TransferSettings, frames: int) -> TimeKernel:
    return TimeKernel(frames, settings.plan_stride, settings.time_sigma)


def sequence_lattice(reference: ParticleSequenceReader, target: ParticleSequenceReader,
                     settings: TransferSettings, memory_budget_mb: float | None) -> Lattice:
    """The map's lattice around every frame of both sequences, refused above the memory budget."""
    boxes = [frame_box(reader, index) for reader in (reference, target) for index in range(len(reader))]
    lengths = settings.lengths(target.particle_radius)
    lattice = Lattice.enclosing(boxes, lengths.map_spacing, lengths.padding)
    # the key fields the time fit holds, the one being made, and the transport's lattice (map_cells^3
    # more nodes) while binning
    held = SmoothedFields.most_held(time_kernel(settings, len(reference)))
    nodes = lattice.n_nodes * (held + 1 + settings.map_cells**3)
    check_memory(f"method C's lattice of {lattice.shape} nodes and {held} key field(s)",
                 nodes * LATTICE_NODE_BYTES, memory_budget_mb,
                 "raise method_c.cell or plan_stride or lower method_c.time_sigma")
    return lattice


def transfer_sequence(reference: ParticleSequenceReader, target: ParticleSequenceReader, writer,
                      settings: TransferSettings, memory_budget_mb: float | None = None) -> TransferRun:
    """Carry every reference frame onto its target frame and write it to ``writer`` (anything
    with ``write(frame)``): times, densities and ids kept, positions and velocities new."""
    check_paired(reference, target)
    started = time.perf_counter()
    lattice = sequence_lattice(reference, target, settings, memory_budget_mb)
    run = TransferRun(lattice, {"bounds_s": time.perf_counter() - started, "transport_s": 0.0, "apply_s": 0.0})
    run.particles_total = int(sum(reference.frame_size(i) for i in range(len(reference))))
    volume_change = StreamingSummary(run.particles_total)
    split = settings.lengths(target.particle_radius).velocity_split
    smoothed = SmoothedFields(time_kernel(settings, len(reference)))
    paths = PathSmoother(settings.path_sigma)
    pending: deque = deque()  # frame pairs waiting for their field

    def write(done) -> None:
        for (ref_frame, velocities), displacement in done:
            writer.write(ref_frame.with_positions(ref_frame.positions + displacement, velocities))

    def emit(fields: list[np.ndarray]) -> None:
        for field_of_frame in fields:
            tick = time.perf_counter()
            index, ref_frame, tgt_frame = pending.popleft()
            carried = carry(field_of_frame, lattice, ref_frame.positions, ref_frame.velocities, tgt_frame.positions,
                            tgt_frame.velocities, split)
            write(paths.push(ref_frame.ids, carried.positions - ref_frame.positions, (ref_frame, carried.velocities)))
            volume_change.add(carried.volume_change)
            run.inverted_particles += int(np.count_nonzero(carried.volume_change <= INVERTED_VOLUME_CHANGE))
            run.frames[index]["uncovered"] = carried.uncovered
            run.timings["apply_s"] += time.perf_counter() - tick

    frames = len(reference)
    pairs = zip(reference, target)
    for index, (ref_frame, tgt_frame) in enumerate(tqdm(pairs, total=frames, desc="method C", unit="frame",
                                                        disable=None)):
        run.frames.append({"frame": index, "reference": len(ref_frame), "target": len(tgt_frame)})
        pending.append((index, ref_frame, tgt_frame))
        if not is_key_frame(index, frames, settings.plan_stride):
            continue
        tick = time.perf_counter()
        field_now, stats = frame_field(lattice, ref_frame.positions, reference.particle_radius, tgt_frame.positions,
                                       target.particle_radius, settings, memory_budget_mb)
        ready = smoothed.add(field_now)
        seconds = time.perf_counter() - tick
        run.timings["transport_s"] += seconds
        run.frames[index].update(stats, seconds=seconds)
        log.debug("method C frame %d/%d: %s", index + 1, frames, stats)
        emit(ready)
    emit(smoothed.finish())
    tick = time.perf_counter()
    write(paths.finish())
    run.timings["apply_s"] += time.perf_counter() - tick
    run.volume_change = volume_change.result()
    if run.inverted_particles:
        log.warning("method C's map inverts space (det(I + grad d) <= 0) at %d of %d particle-frames",
                    run.inverted_particles, run.particles_total)
    return run


def transfer_diagnostics(run: TransferRun, timings: dict, settings: TransferSettings) -> dict:
    """The method's own diagnostics (the stage adds its inputs and provenance)."""
    bins = np.array([f["bins"] for f in run.frames if "bins" in f]).reshape(-1, 2)
    return {
        "method": METHOD,
        "timings": timings,
        "lattice": {"shape": list(run.lattice.shape), "origin": run.lattice.origin.tolist(),
                    "spacing": run.lattice.spacing, "n_nodes": run.lattice.n_nodes},
        "bins": {"reference_max": int(bins[:, 0].max()) if len(bins) else 0,
                 "target_max": int(bins[:, 1].max()) if len(bins) else 0},
        "uncovered_particles": int(sum(f.get("uncovered", 0) for f in run.frames)),
        "volume_change": run.volume_change,
        "inverted": inverted_entry(run.inverted_particles, run.particles_total),
        "frames": run.frames,
        "particles_total": run.particles_total,
        "solver": settings.solver,
    }
