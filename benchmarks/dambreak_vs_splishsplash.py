"""Dam break, side by side: riverstudy's Numba DFSPH against pySPlisHSPlasH (DFSPH), interleaved.

The scene is SPlisHSPlasH's ``DamBreakModel``: a 1 x 1 x 1 m block of water in a
4 x 3 x 1.5 m box (3 m high), simulated for ``--duration`` s (1 s by default). Both solvers
fill the same block with a 2 r lattice and run DFSPH with the same tolerances (density
0.05 %, divergence 0.1 %, 2..100 iterations, warm start), CFL dt = 0.4 * 2r / v_max within
[1e-4, 5e-3] s (SPlisHSPlasH cflMethod 1 with cflFactor 1), XSPH 0.01, the same thread
count and passive OpenMP waiting (OMP_WAIT_POLICY=PASSIVE unless set: the machine is shared).

Configurations (``--configs``):

- ``splishsplash-akinci``: SPlisHSPlasH with Akinci boundary particles (its regular sampling
  of the box mesh, about 1.5 r apart), the same discrete problem as ours;
- ``splishsplash-volume``: SPlisHSPlasH's default boundary handling, volume maps (Bender
  2019), what a user of SPlisHSPlasH would run;
- ``ours``: riverstudy on ``PYTHONPATH`` (Akinci boundary particles ``box_walls``, 1.5 r);
- ``baseline``: riverstudy from ``--baseline`` (another checkout, e.g. the main branch) as it
  runs there (Numba's default threading layer, TBB where libtbb is installed, unless
  ``--baseline-layer`` names one): the speed-up of this code over that one.

Each configuration runs ``--repeats`` times, interleaved (round r runs every configuration
once, in the given order), each run in its own process; wall time covers the time loop only
(not set-up, not Numba compilation, not the density sampling; SPlisHSPlasH's from the end of
its first step, in which it builds its volume maps: one step of several hundred uncounted); CPU time
(``time.process_time``, the process's threads summed) over the same span beside it. The table gives medians with
the spread (min - max) over the repeats, and the ratios ours / other of the medians and of
the runs of the same round, of wall and of CPU time. On a shared machine absolute times are inflated by the other
jobs; interleaving exposes every configuration to the same load, so the ratios stay
meaningful. "density error" is the mean over samples every 0.05 s of the average compression
max(rho / rho_0 - 1, 0) over all particles, from each solver's own densities.

pySPlisHSPlasH is NOT a riverstudy dependency. Install it into a separate venv that sees the
project's packages (``benchmarks/README.md``) and run the script with that venv's Python:

    /tmp/venv-sph/bin/pip install pysplishsplash

Its wheel segfaults on import here unless the system libGLdispatch is preloaded; the script
does that for its SPlisHSPlasH worker (found with ``ldconfig -p | grep GLdispatch``).

    PYTHONPATH=. /tmp/venv-sph/bin/python benchmarks/dambreak_vs_splishsplash.py --threads 2 --repeats 3
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

RADIUS = 0.01316
DURATION = 1.0
SAMPLE_INTERVAL = 0.05  # s between density samples (and our frames)
CONFIGS = ("splishsplash-akinci", "splishsplash-volume", "ours", "baseline")
BOUNDARY_METHODS = {"splishsplash-akinci": 0, "splishsplash-volume": 2}  # Akinci 2012, Bender 2019
# SPlisHSPlasH coordinates (y up): box [-2, 2] x [0, 3] x [-0.75, 0.75].
BOX_SCALE = [4.0, 3.0, 1.5]
BLOCK_START = [-1.95, 0.05, -0.5]
BLOCK_END = [-0.95, 1.05, 0.5]


def gl_dispatch() -> str:
    out = subprocess.run(["ldconfig", "-p"], capture_output=True, text=True).stdout
    for line in out.splitlines():
        if "libGLdispatch.so.0" in line and "x86-64" in line:
            return line.split("=>")[-1].strip()
    raise SystemExit("libGLdispatch.so.0 not found (apt-get install libglvnd0)")


def splishsplash_scene(radius: float, workdir: Path, boundary_method: int) -> Path:
    import pysplishsplash  # noqa: F401  (only to locate the wheel's data folder)

    unit_box = Path(sys.executable).parent / "data" / "models" / "UnitBox.obj"
    scene = {
        "Configuration": {
            "particleRadius": radius, "simulationMethod": 4, "gravitation": [0, -9.81, 0], "timeStepSize": 0.001,
            "cflMethod": 1, "cflFactor": 1, "cflMinTimeStepSize": 0.0001, "cflMaxTimeStepSize": 0.005,
            "boundaryHandlingMethod": boundary_method,  # 0: Akinci 2012 particles, 2: Bender 2019 volume maps
            "DFSPH": {"minIterations": 2, "maxIterations": 100, "maxError": 0.05, "maxIterationsV": 100,
                      "maxErrorV": 0.1, "enableDivergenceSolver": True},
        },
        "Materials": [{"id": "Fluid", "density0": 1000, "viscosityMethod": 0, "xsph": 0.01}],
        "RigidBodies": [{"geometryFile": str(unit_box), "translation": [0, 1.5, 0], "scale": BOX_SCALE,
                         "isDynamic": False, "isWall": True, "mapInvert": True, "mapThickness": 0.0,
                         "mapResolution": [40, 30, 15]}],
        "FluidBlocks": [{"denseMode": 0, "start": BLOCK_START, "end": BLOCK_END}],
    }
    path = workdir / "dambreak.json"
    path.write_text(json.dumps(scene, indent=1))
    return path


def worker_splishsplash(radius: float, workdir: Path, duration: float, boundary_method: int) -> dict:
    import pysplishsplash as sph

    base = sph.Exec.SimulatorBase()
    base.init(sceneFile=str(splishsplash_scene(radius, workdir, boundary_method)), useCache=False,
              outputDir=str(workdir / "out"), initialPause=False, useGui=False, stopAt=duration)
    iterations, iterations_v, errors = [], [], []
    sampling = [0.0]
    next_sample = [0.0]
    state = {}

    def on_step():
        if "first_step_end" not in state:
            # SPlisHSPlasH builds its volume maps inside the first step: the clock starts after it.
            state["first_step_end"] = time.perf_counter()
            state["first_step_cpu"] = time.process_time()
        sim = sph.Simulation.getCurrent()
        step = sim.getTimeStep()
        iterations.append(step.getValueInt(sph.TimeStepDFSPH.SOLVER_ITERATIONS))
        iterations_v.append(step.getValueInt(sph.TimeStepDFSPH.SOLVER_ITERATIONS_V))
        now = sph.TimeManager.getCurrent().getTime()
        if now >= next_sample[0]:
            started = time.perf_counter()
            model = sim.getFluidModel(0)
            n = model.numActiveParticles()
            density = np.asarray(model.getFieldBuffer("density"))[:n].astype(np.float64)
            errors.append(float(np.maximum(density / model.getDensity0() - 1.0, 0.0).mean()))
            state["n"] = n
            next_sample[0] += SAMPLE_INTERVAL
            sampling[0] += time.perf_counter() - started

    base.setTimeStepCB(on_step)
    base.run()
    wall = time.perf_counter() - state["first_step_end"] - sampling[0]
    cpu = time.process_time() - state["first_step_cpu"] - sampling[0]
    return {"wall": wall, "cpu": cpu, "steps": len(iterations), "pressure_iterations": float(np.mean(iterations)),
            "divergence_iterations": float(np.mean(iterations_v)), "density_error": float(np.mean(errors)),
            "particles": state.get("n", 0)}


def our_scene(radius: float, duration: float = DURATION):
    from riverstudy.sph.boundary import akinci_volumes, box_walls
    from riverstudy.sph.kernels import support_radius_of
    from riverstudy.sph.scenes import block_lattice
    from riverstudy.sph.solver import Scene

    # z up: our (x, y, z) = SPlisHSPlasH (x + 2, z + 0.75, y).
    box = np.array([BOX_SCALE[0], BOX_SCALE[2], BOX_SCALE[1]])
    start = np.array([BLOCK_START[0] + 2.0, BLOCK_START[2] + 0.75, BLOCK_START[1]])
    end = np.array([BLOCK_END[0] + 2.0, BLOCK_END[2] + 0.75, BLOCK_END[1]])
    walls = box_walls(np.zeros(3), box, radius, 1.5, closed_top=True)
    fluid = block_lattice(start, end, radius)
    margin = support_radius_of(radius)
    return Scene(name="dambreak-benchmark", particle_radius=radius, boundary_positions=walls,
                 boundary_volumes=akinci_volumes(walls, radius), lower=np.full(3, -margin), upper=box + margin,
                 fluid_positions=fluid, fluid_velocities=np.zeros_like(fluid), start_time=0.0,
                 frame_rate=1.0 / SAMPLE_INTERVAL, frames=int(round(duration / SAMPLE_INTERVAL)) + 1)


def our_settings():
    """Our solver settings equal to the SPlisHSPlasH scene's (see the module docstring)."""
    from riverstudy.config import validate_config
    from riverstudy.sph.solver import SolverSettings

    config = validate_config({"study": {"name": "bench"}, "terrain": {}, "simulation": {
        "cfl": 0.4, "dt_min": 0.0001, "dt_max": 0.005, "density_tolerance": 0.0005, "divergence_tolerance": 0.001,
        "min_iterations": 2, "max_iterations": 100, "divergence_min_iterations": 1, "divergence_max_iterations": 100,
        "warm_start": 0.5, "viscosity": 0.01}})
    return SolverSettings.from_config(config["simulation"])


def worker_ours(radius: float, threads: int, duration: float) -> dict:
    from riverstudy.sph.solver import Simulation
    from riverstudy.stage import set_threads

    set_threads(threads)
    settings = our_settings()
    # Load (or compile) every kernel outside the timed run.
    warm = our_scene(0.05)
    warm.frames = 2
    Simulation(warm, settings).run(lambda info: None, disable_progress=True)
    scene = our_scene(radius, duration)
    simulation = Simulation(scene, settings)
    errors = []
    sampling = [0.0]

    def on_frame(info):
        started = time.perf_counter()
        if info.index > 0:
            errors.append(float(np.maximum(info.density / settings.rest_density - 1.0, 0.0).mean()))
        sampling[0] += time.perf_counter() - started

    started = time.perf_counter()
    started_cpu = time.process_time()
    rows = simulation.run(on_frame, disable_progress=True)
    wall = time.perf_counter() - started - sampling[0]
    cpu = time.process_time() - started_cpu - sampling[0]
    steps = [row["steps"] for row in rows[1:]]
    weighted = lambda key: float(np.sum([row[key] * row["steps"] for row in rows[1:]]) / np.sum(steps))
    import numba

    return {"wall": wall, "cpu": cpu, "steps": int(simulation.step_index), "layer": numba.threading_layer(),
            "pressure_iterations": weighted("pressure_iterations"),
            "divergence_iterations": weighted("divergence_iterations"), "density_error": float(np.mean(errors)),
            "particles": len(scene.fluid_positions)}


def run_worker(kind: str, threads: int, radius: float, duration: float, baseline: str | None,
               baseline_layer: str) -> dict:
    # Both use OpenMP; on a shared machine spinning idle threads slow either down several
    # times, so both wait passively (riverstudy.sph sets this default for itself too).
    env = dict(os.environ, OMP_NUM_THREADS=str(threads), NUMBA_NUM_THREADS=str(max(threads, 1)),
               OMP_WAIT_POLICY=os.environ.get("OMP_WAIT_POLICY", "PASSIVE"))
    worker = "ours"
    if kind.startswith("splishsplash"):
        env["LD_PRELOAD"] = gl_dispatch()
        worker = kind
    elif kind == "baseline":
        env["PYTHONPATH"] = str(Path(baseline).resolve())
        if baseline_layer:
            env["NUMBA_THREADING_LAYER"] = baseline_layer
    with tempfile.TemporaryDirectory() as workdir:
        result = subprocess.run([sys.executable, __file__, "--worker", worker, "--threads", str(threads),
                                 "--radius", str(radius), "--duration", str(duration), "--workdir", workdir],
                                env=env, capture_output=True, text=True)
    if result.returncode != 0:
        raise SystemExit(f"{kind} worker failed ({result.returncode}):\n{result.stderr[-3000:]}")
    return json.loads(result.stdout.strip().splitlines()[-1])


def _spread(values) -> str:
    return f"{np.median(values):8.1f} ({np.min(values):.1f}-{np.max(values):.1f})"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, nargs="+", default=[2, 1])
    parser.add_argument("--radius", type=float, default=RADIUS)
    parser.add_argument("--duration", type=float, default=DURATION, help="simulated seconds")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--configs", nargs="+", choices=CONFIGS, default=list(CONFIGS[:3]))
    parser.add_argument("--baseline", help="checkout whose riverstudy the 'baseline' configuration runs")
    parser.add_argument("--baseline-layer", default="",
                        help="Numba threading layer of the baseline (default: Numba's own choice, as it runs there)")
    parser.add_argument("--worker", choices=["splishsplash-akinci", "splishsplash-volume", "ours"],
                        help=argparse.SUPPRESS)
    parser.add_argument("--workdir", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker in BOUNDARY_METHODS:
        print(json.dumps(worker_splishsplash(args.radius, Path(args.workdir), args.duration,
                                             BOUNDARY_METHODS[args.worker])))
        return
    if args.worker == "ours":
        print(json.dumps(worker_ours(args.radius, args.threads[0], args.duration)))
        return
    if "baseline" in args.configs and not args.baseline:
        parser.error("the baseline configuration needs --baseline PATH")
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from machine import load_average, machine_line

    print(machine_line())
    print(f"dam break 1x1x1 m in 4x3x1.5 m, r = {args.radius} m, {args.duration} s simulated, "
          f"{args.repeats} interleaved repeats; configurations {' '.join(args.configs)}")
    if args.baseline:
        commit = subprocess.run(["git", "-C", args.baseline, "rev-parse", "--short", "HEAD"], capture_output=True,
                                text=True).stdout.strip()
        print(f"baseline: {args.baseline} at {commit or 'an exported tree'}, threading layer "
              f"{args.baseline_layer or 'Numba default'}")
    print(f"load average at start {load_average()}")
    for threads in args.threads:
        runs = {kind: [] for kind in args.configs}
        for repeat in range(args.repeats):
            for kind in args.configs:
                r = run_worker(kind, threads, args.radius, args.duration, args.baseline, args.baseline_layer)
                runs[kind].append(r)
                print(f"  threads {threads} round {repeat + 1} {kind:<20} {r['wall']:8.1f} s (CPU {r['cpu']:.1f} s)  "
                      f"{r.get('layer', 'OpenMP (SPlisHSPlasH)'):<22} load average {load_average()}", flush=True)
        print(f"{'threads':>7} {'configuration':<20} {'particles':>9} {'wall s median (min-max)':>26} "
              f"{'CPU s median (min-max)':>26} {'steps':>6} {'p-iter':>7} {'v-iter':>7} {'dens.err %':>10}")
        for kind, results in runs.items():
            median = lambda key: float(np.median([r[key] for r in results]))
            print(f"{threads:>7} {kind:<20} {results[0]['particles']:>9} {_spread([r['wall'] for r in results]):>26} "
                  f"{_spread([r['cpu'] for r in results]):>26} {median('steps'):>6.0f} "
                  f"{median('pressure_iterations'):>7.2f} {median('divergence_iterations'):>7.2f} "
                  f"{100 * median('density_error'):>10.4f}")
        if "ours" in runs:
            # CPU seconds (the process's, over the time loop) as well as wall: on a shared machine a
            # run's wall time also counts the time it waited for a core, its CPU time much less so.
            for clock in ("wall", "cpu"):
                ours = [r[clock] for r in runs["ours"]]
                for kind in args.configs:
                    if kind == "ours":
                        continue
                    other = [r[clock] for r in runs[kind]]
                    rounds = [a / b for a, b in zip(ours, other)]
                    print(f"{threads:>7} ours / {kind:<20} {clock:<4} ratio of medians "
                          f"{np.median(ours) / np.median(other):.2f}; per round {', '.join(f'{x:.2f}' for x in rounds)} "
                          f"(median {np.median(rounds):.2f})")
        print(f"load average {load_average()}")
        sys.stdout.flush()


if __name__ == "__main__":
    main()
