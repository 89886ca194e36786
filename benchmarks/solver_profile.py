"""Where a step of our DFSPH solver spends its time: the dam break and the river at two resolutions.

Runs, one after the other in this process (kernels loaded or compiled by a short warm-up run
first), and prints for each the wall seconds and share of each phase of ``Simulation.timings``
(``riverstudy.sph.solver.PHASES``), the steps, pressure and divergence iterations per step and
the throughput in fluid particle-steps per second:

- ``dambreak``: the SPlisHSPlasH comparison's dam break (``dambreak_vs_splishsplash.py``,
  50,653 particles at r = 0.01316 m, its solver settings), for ``--dambreak-time`` seconds;
- ``river-low`` / ``river-high``: ``riverstudy simulate`` of ``--config``'s base terrain at
  its low and high resolution (the whole run: spin-up and every frame).

Frames are written to an H5Part file in a temporary folder, as the ``simulate`` stage does
(the "io" phase). Phases: emitter_outlet (removal at the outlet and domain edges, emission),
reorder (re-sorting the particles into cell order), fluid_neighbours (counting sort and
fluid-fluid lists), boundary_neighbours (fluid-boundary lists), density_factor (density,
DFSPH factors, per-pair kernel gradients and boundary gradient sums: the boundary's share of
the sums is inside these kernels), divergence_solve, pressure_solve, integration (CFL step,
gravity and viscosity, advection) and io (diagnostics row and frame writing).

With ``--pair-precision`` it then times, on the state the dam break ended in, the kernels
that read the per-pair kernel gradients (the fused density pass that writes them, the
solver's error pass and its pressure update) with the gradients stored in float64 (the
solver's) and in float32 (half the bytes every Jacobi iteration streams): the minimum over
``--repeats`` calls of the calling thread's CPU time (``time.thread_time``: with one thread
all the work runs on it), which the machine's other jobs disturb far less than wall time.

With ``--clock thread`` (one thread only) every timer, the phases' and the runs', reads the
calling thread's CPU time instead of the wall clock: on a shared machine the wall clock also
counts the time the run waited for a core, which moves the split by more than the code does.

    PYTHONPATH=. python benchmarks/solver_profile.py --threads 2
    PYTHONPATH=. python benchmarks/solver_profile.py --threads 1 --clock thread
    PYTHONPATH=. python benchmarks/solver_profile.py --threads 1 --scenes dambreak --pair-precision
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from dambreak_vs_splishsplash import RADIUS, our_scene, our_settings  # noqa: E402
from machine import load_average, machine_line  # noqa: E402


def _run(simulation, out_dir: Path, name: str) -> dict:
    from riverstudy.io.particles import ParticleSequenceWriter

    scene = simulation.scene
    with ParticleSequenceWriter(out_dir / f"{name}.h5", {"scene": name}, scene.particle_radius,
                                scene.frame_rate) as writer:
        started = time.perf_counter()
        rows = simulation.run(lambda info: writer.write_frame(info.time, info.positions, info.velocities,
                                                              info.density, info.ids), disable_progress=True)
        wall = time.perf_counter() - started
    steps = [row["steps"] for row in rows[1:]]
    weighted = lambda key: float(np.sum([row[key] * row["steps"] for row in rows[1:]]) / max(np.sum(steps), 1))
    return {"wall": wall, "timings": dict(simulation.timings), "steps": simulation.step_index,
            "particle_steps": simulation.particle_steps, "particles_end": len(simulation.positions),
            "pressure_iterations": weighted("pressure_iterations"),
            "divergence_iterations": weighted("divergence_iterations"),
            "density_error": weighted("density_error_avg")}


def dambreak_simulation(duration: float, radius: float = RADIUS):
    from riverstudy.sph.solver import Simulation

    scene = our_scene(radius)
    scene.frames = int(round(duration * scene.frame_rate)) + 1
    return Simulation(scene, our_settings())


def river_simulation(config: dict, resolution: str, frames: int | None = None):
    from riverstudy.sph.scenes import river_scene
    from riverstudy.sph.solver import Simulation, SolverSettings
    from riverstudy.terrain.from_config import terrain_from_config

    simulation_config = config["simulation"]
    scene = river_scene(simulation_config, terrain_from_config(config, "base"),
                        simulation_config["resolutions"][resolution], config["study"]["seed"])
    if frames is not None:
        scene.frames = frames
    return Simulation(scene, SolverSettings.from_config(simulation_config))


def pair_precision_times(simulation, repeats: int) -> None:
    """Thread CPU ms of the per-pair kernels with float64 and float32 pair gradients (see the module doc)."""
    from riverstudy.sph.dfsph import DENSITY, apply_pressure, density_factor_and_gradients, solver_error

    sim = simulation
    n = len(sim.positions)
    print(f"per-pair kernels on the dam break's last state: {n} particles, {len(sim.fluid_indices)} fluid pairs; "
          f"thread CPU ms, min of {repeats}")
    for dtype in (np.float64, np.float32):
        pairs = np.empty((len(sim.fluid_indices), 3), dtype=dtype)
        density, boundary_gradient, alpha = np.empty(n), np.empty((n, 3)), np.empty(n)
        kappa, kappa_total = np.empty(n), np.zeros(n)
        velocities = sim.velocities.copy()
        calls = {
            "density_factor": lambda: density_factor_and_gradients(
                sim.positions, sim.fluid_offsets, sim.fluid_indices, sim.boundary_positions, sim.boundary_offsets,
                sim.boundary_indices, sim.boundary_volumes, sim.volume, sim.support, density, pairs, boundary_gradient,
                alpha),
            "solver_error": lambda: solver_error(velocities, density, alpha, pairs, boundary_gradient, sim.fluid_offsets,
                                                 sim.fluid_indices, sim.neighbour_counts, 0, sim.dt, DENSITY, kappa),
            "apply_pressure": lambda: apply_pressure(velocities, kappa, kappa_total, pairs, boundary_gradient,
                                                     sim.fluid_offsets, sim.fluid_indices, sim.dt),
        }
        best = {}
        for name, call in calls.items():
            call()  # compiles the float32 variant
            times = []
            for _ in range(repeats):
                started = time.thread_time()
                call()
                times.append(time.thread_time() - started)
            best[name] = 1000 * min(times)
        print(f"  {np.dtype(dtype).name:<8}" + "  ".join(f"{name} {ms:.2f}" for name, ms in best.items()))


def print_profile(results: dict[str, dict]) -> None:
    from riverstudy.sph.solver import PHASES

    names = list(results)
    print(f"{'phase':<20}" + "".join(f"{name:>22}" for name in names))
    print(f"{'':<20}" + "".join(f"{'s':>12}{'share':>10}" for _ in names))
    for phase in (*PHASES, "other"):
        cells = []
        for name in names:
            r = results[name]
            seconds = r["wall"] - sum(r["timings"].values()) if phase == "other" else r["timings"].get(phase, 0.0)
            cells.append(f"{seconds:>12.2f}{100 * seconds / r['wall']:>9.1f}%")
        print(f"{phase:<20}" + "".join(cells))
    lines = [("loop wall s", "{wall:.2f}"), ("steps", "{steps}"), ("particles at end", "{particles_end}"),
             ("pressure iter/step", "{pressure_iterations:.2f}"), ("diverg. iter/step", "{divergence_iterations:.2f}"),
             ("density error %", "{density_error_percent:.4f}"), ("ms per step", "{ms_per_step:.1f}"),
             ("M particle-steps/s", "{throughput:.3f}")]
    for label, fmt in lines:
        cells = []
        for name in names:
            r = dict(results[name])
            r["density_error_percent"] = 100 * r["density_error"]
            r["ms_per_step"] = 1000 * r["wall"] / max(r["steps"], 1)
            r["throughput"] = r["particle_steps"] / r["wall"] / 1e6
            cells.append(f"{fmt.format(**r):>22}")
        print(f"{label:<20}" + "".join(cells))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--config", default="workflows/config/quick.yaml", help="study config of the river runs")
    parser.add_argument("--dambreak-time", type=float, default=0.3, help="simulated seconds of the dam break")
    parser.add_argument("--scenes", nargs="+", default=["dambreak", "river-low", "river-high"],
                        choices=["dambreak", "river-low", "river-high"])
    parser.add_argument("--pair-precision", action="store_true",
                        help="then time the per-pair kernels with float64 and float32 gradients (needs dambreak)")
    parser.add_argument("--repeats", type=int, default=15, help="calls per kernel timing of --pair-precision")
    parser.add_argument("--clock", choices=["wall", "thread"], default="wall",
                        help="thread: the timers read the thread's CPU time (with --threads 1: all the work)")
    args = parser.parse_args()
    if args.clock == "thread":
        if args.threads != 1:
            parser.error("--clock thread needs --threads 1 (other threads' work would go uncounted)")
        time.perf_counter = time.thread_time  # Simulation.timings and _run read perf_counter

    from riverstudy.config import load_config
    from riverstudy.stage import set_threads

    set_threads(args.threads)
    config = load_config(args.config)
    print(machine_line())
    print(f"threads {args.threads}; clock {args.clock}; load average at start {load_average()}")
    # Load (or compile) every kernel outside the timed runs.
    with tempfile.TemporaryDirectory() as tmp:
        _run(dambreak_simulation(0.1, radius=0.05), Path(tmp), "warm-dambreak")
        _run(river_simulation(config, "low", frames=2), Path(tmp), "warm-river")
    builders = {"dambreak": lambda: dambreak_simulation(args.dambreak_time),
                "river-low": lambda: river_simulation(config, "low"),
                "river-high": lambda: river_simulation(config, "high")}
    results = {}
    simulations = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.scenes:
            simulations[name] = builders[name]()
            results[name] = _run(simulations[name], Path(tmp), name)
            print(f"  {name}: {results[name]['wall']:.1f} s, load average {load_average()}", flush=True)
    print(f"dam break: {args.dambreak_time} s simulated; river: {args.config}, base terrain, whole run")
    print_profile(results)
    if args.pair_precision and "dambreak" in simulations:
        pair_precision_times(simulations["dambreak"], args.repeats)
    print(f"load average at end {load_average()}")


if __name__ == "__main__":
    main()
