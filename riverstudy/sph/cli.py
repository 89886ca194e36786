"""``riverstudy simulate`` (river runs) and ``riverstudy scene`` (tank, dam break) with DFSPH.

Both stream frames into an H5Part file (atomic: nothing under the final name unless the
run completes) and write the per-frame diagnostics table as CSV with a provenance header.
An unstable run exits non-zero with a message naming the simulated time, step and quantity.
"""

from __future__ import annotations

import argparse
import logging
import resource
import time
from pathlib import Path

from riverstudy.budget import check_memory
from riverstudy.io.atomic import atomic_outputs
from riverstudy.io.particles import ParticleSequenceWriter
from riverstudy.io.provenance import provenance_attrs, provenance_header
from riverstudy.io.tables import write_csv
from riverstudy.stage import INPUT, OUTPUT, add_config_argument, load_stage_config

log = logging.getLogger(__name__)

RESOLUTIONS = ("low", "medium", "high")
FRAME_ROW_BYTES = 4096  # what the run keeps per stored frame until the end: its diagnostics row and time
SCENES = ("tank", "dambreak")


def configure(parser: argparse.ArgumentParser) -> None:
    add_config_argument(parser)
    parser.add_argument("--terrain", required=True, type=INPUT, help="terrain HDF5 file (riverstudy terrain)")
    parser.add_argument("--resolution", required=True, choices=RESOLUTIONS,
                        help="particle radius from simulation.resolutions")
    parser.add_argument("--seed", type=int, default=None, help="emitter jitter seed (default: study.seed)")
    parser.add_argument("--out", required=True, type=OUTPUT, help="particle sequence (.h5, H5Part)")
    parser.add_argument("--diagnostics", required=True, type=OUTPUT, help="per-frame diagnostics CSV")


def configure_scene(parser: argparse.ArgumentParser) -> None:
    add_config_argument(parser)
    parser.add_argument("--scene", required=True, choices=SCENES, help="validation scene (simulation.scenes.*)")
    parser.add_argument("--out", required=True, type=OUTPUT, help="particle sequence (.h5, H5Part)")
    parser.add_argument("--diagnostics", required=True, type=OUTPUT, help="per-frame diagnostics CSV")
    parser.add_argument("--front", type=OUTPUT, help="dam break only: surge-front position over time (CSV)")


def _simulate(scene, config: dict, seed: int, out: str, diagnostics: str, extra_attrs: dict, on_frame=None,
              extra_outputs=()) -> list:
    """Run ``scene`` into ``out`` and ``diagnostics``; ``extra_outputs``: (path, write(temporary path))
    pairs written after the run. All outputs appear together, only when the run completes."""
    from riverstudy.sph.solver import Simulation, SimulationUnstable, SolverSettings

    settings = SolverSettings.from_config(config["simulation"])
    check_memory("simulation frames", scene.frames * FRAME_ROW_BYTES, config, "simulation.frames")
    simulation = Simulation(scene, settings)
    attrs = provenance_attrs(config, seed, scene=scene.name, **extra_attrs)
    started = time.perf_counter()
    extra_paths = [path for path, _ in extra_outputs]
    with atomic_outputs(out, diagnostics, *extra_paths) as (run_tmp, diagnostics_tmp, *extra_tmps):
        try:
            with ParticleSequenceWriter(run_tmp, attrs, scene.particle_radius, scene.frame_rate) as writer:
                def frame(info):
                    writer.write_frame(info.time, info.positions, info.velocities, info.density, info.ids)
                    if on_frame is not None:
                        on_frame(info)

                rows = simulation.run(frame)
                wall = time.perf_counter() - started
                writer.set_attrs(wall_time=wall, steps=simulation.step_index, emitted=simulation.emitted,
                                 removed_outlet=simulation.removed_outlet,
                                 removed_escaped=simulation.removed_escaped,
                                 peak_memory_mb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0)
        except SimulationUnstable as err:
            # A ValueError, which the CLI reports with exit status 2 (riverstudy.cli.StageError would
            # be a second class when the CLI runs as ``python -m riverstudy.cli``).
            raise ValueError(f"simulation unstable ({Path(out).name} not written): {err}") from err
        header = provenance_header(config, seed, scene=scene.name, **extra_attrs)
        write_csv(diagnostics_tmp, list(rows), header)
        for (_, write), tmp in zip(extra_outputs, extra_tmps):
            write(tmp)
    log.info("%s: %d frames, %d steps, %.1f s wall, %d emitted, %d removed at the outlet, %d escaped -> %s",
             scene.name, len(rows), simulation.step_index, wall, simulation.emitted, simulation.removed_outlet,
             simulation.removed_escaped, out)
    return rows


def run(args: argparse.Namespace) -> None:
    from riverstudy.sph.scenes import river_scene
    from riverstudy.terrain.generate import load_terrain

    config = load_stage_config(args)
    terrain = load_terrain(args.terrain)
    radius = config["simulation"]["resolutions"][args.resolution]
    seed = config["study"]["seed"] if args.seed is None else args.seed
    scene = river_scene(config["simulation"], terrain, radius, seed)
    _simulate(scene, config, seed, args.out, args.diagnostics,
              {"resolution": args.resolution, "terrain_file": Path(args.terrain).name})


def run_scene(args: argparse.Namespace) -> None:
    from riverstudy.stage import StageError
    from riverstudy.sph.scenes import dambreak_scene, surge_front, tank_scene

    config = load_stage_config(args)
    simulation = config["simulation"]
    if args.front and args.scene != "dambreak":
        raise StageError(f"--front is only meaningful for --scene dambreak, not {args.scene}")
    scene = tank_scene(simulation) if args.scene == "tank" else dambreak_scene(simulation)
    fronts = []
    on_frame = None
    if args.front:
        front_height = simulation["scenes"]["dambreak"]["front_height"]
        column = simulation["scenes"]["dambreak"]["column_width"]

        def on_frame(info):
            front = surge_front(info.positions, scene.particle_radius, front_height)
            fronts.append({"time": info.time, "front": front, "front_over_a": front / column})

    extra_outputs = []
    if args.front:
        header = provenance_header(config, config["study"]["seed"], scene="dambreak")
        extra_outputs.append((args.front, lambda tmp: write_csv(tmp, fronts, header)))
    _simulate(scene, config, config["study"]["seed"], args.out, args.diagnostics, {}, on_frame, extra_outputs)
