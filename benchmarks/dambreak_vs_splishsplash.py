"""Dam break, side by side: riverstudy's Numba DFSPH against pySPlisHSPlasH (DFSPH).

The scene is SPlisHSPlasH's ``DamBreakModel``: a 1 x 1 x 1 m block of water in a
4 x 3 x 1.5 m box (3 m high), simulated for 1 s. Both solvers fill the same block with a
2 r lattice, Akinci boundary particles (about 1.5 r apart in
both), DFSPH with the same tolerances (density 0.05 %, divergence 0.1 %, 2..100
iterations, warm start), CFL dt = 0.4 * 2r / v_max within [1e-4, 5e-3] s (SPlisHSPlasH
cflMethod 1 with cflFactor 1), XSPH 0.01, the same thread count and passive OpenMP waiting
(OMP_WAIT_POLICY=PASSIVE unless set: the machine is shared). Each solver runs in
its own process; wall time covers the time loop only (not set-up, not Numba compilation,
not the density sampling). "density error" is the mean over 20 samples in time of the
average compression max(rho / rho_0 - 1, 0) over all particles, from each solver's own
densities.

pySPlisHSPlasH is NOT a riverstudy dependency. Install it into the venv for this script only:

    /tmp/venv/bin/pip install pysplishsplash

Its wheel segfaults on import here unless the system libGLdispatch is preloaded; the script
does that for its SPlisHSPlasH worker (found with ``ldconfig -p | grep GLdispatch``).

    PYTHONPATH=. /tmp/venv/bin/python benchmarks/dambreak_vs_splishsplash.py --threads 1 2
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
SAMPLES = 20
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


def splishsplash_scene(radius: float, workdir: Path) -> Path:
    import pysplishsplash  # noqa: F401  (only to locate the wheel's data folder)

    unit_box = Path(sys.executable).parent / "data" / "models" / "UnitBox.obj"
    scene = {
        "Configuration": {
            "particleRadius": radius, "simulationMethod": 4, "gravitation": [0, -9.81, 0], "timeStepSize": 0.001,
            "cflMethod": 1, "cflFactor": 1, "cflMinTimeStepSize": 0.0001, "cflMaxTimeStepSize": 0.005,
            "boundaryHandlingMethod": 0,  # Akinci 2012 boundary particles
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


def worker_splishsplash(radius: float, workdir: Path) -> dict:
    import pysplishsplash as sph

    base = sph.Exec.SimulatorBase()
    base.init(sceneFile=str(splishsplash_scene(radius, workdir)), useCache=False, outputDir=str(workdir / "out"),
              initialPause=False, useGui=False, stopAt=DURATION)
    iterations, iterations_v, errors = [], [], []
    sampling = [0.0]
    next_sample = [0.0]
    state = {}

    def on_step():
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
            next_sample[0] += DURATION / SAMPLES
            sampling[0] += time.perf_counter() - started

    base.setTimeStepCB(on_step)
    started = time.perf_counter()
    base.run()
    wall = time.perf_counter() - started - sampling[0]
    return {"wall": wall, "steps": len(iterations), "pressure_iterations": float(np.mean(iterations)),
            "divergence_iterations": float(np.mean(iterations_v)), "density_error": float(np.mean(errors)),
            "particles": state.get("n", 0)}


def our_scene(radius: float):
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
                 frame_rate=SAMPLES / DURATION, frames=SAMPLES + 1)


def our_settings():
    """Our solver settings equal to the SPlisHSPlasH scene's (see the module docstring)."""
    from riverstudy.config import validate_config
    from riverstudy.sph.solver import SolverSettings

    config = validate_config({"study": {"name": "bench"}, "terrain": {}, "simulation": {
        "cfl": 0.4, "dt_min": 0.0001, "dt_max": 0.005, "density_tolerance": 0.0005, "divergence_tolerance": 0.001,
        "min_iterations": 2, "max_iterations": 100, "divergence_min_iterations": 1, "divergence_max_iterations": 100,
        "warm_start": 0.5, "viscosity": 0.01}})
    return SolverSettings.from_config(config["simulation"])


def worker_ours(radius: float, threads: int) -> dict:
    from riverstudy.sph.solver import Simulation
    from riverstudy.stage import set_threads

    set_threads(threads)
    settings = our_settings()
    # Load (or compile) every kernel outside the timed run.
    warm = our_scene(0.05)
    warm.frames = 2
    Simulation(warm, settings).run(lambda info: None, disable_progress=True)
    scene = our_scene(radius)
    simulation = Simulation(scene, settings)
    errors = []
    sampling = [0.0]

    def on_frame(info):
        started = time.perf_counter()
        if info.index > 0:
            errors.append(float(np.maximum(info.density / settings.rest_density - 1.0, 0.0).mean()))
        sampling[0] += time.perf_counter() - started

    started = time.perf_counter()
    rows = simulation.run(on_frame, disable_progress=True)
    wall = time.perf_counter() - started - sampling[0]
    steps = [row["steps"] for row in rows[1:]]
    weighted = lambda key: float(np.sum([row[key] * row["steps"] for row in rows[1:]]) / np.sum(steps))
    return {"wall": wall, "steps": int(simulation.step_index), "pressure_iterations": weighted("pressure_iterations"),
            "divergence_iterations": weighted("divergence_iterations"), "density_error": float(np.mean(errors)),
            "particles": len(scene.fluid_positions)}


def run_worker(kind: str, threads: int, radius: float) -> dict:
    # Both use OpenMP; on a shared machine spinning idle threads slow either down several
    # times, so both wait passively (riverstudy.sph sets this default for itself too).
    env = dict(os.environ, OMP_NUM_THREADS=str(threads), NUMBA_NUM_THREADS=str(max(threads, 1)),
               OMP_WAIT_POLICY=os.environ.get("OMP_WAIT_POLICY", "PASSIVE"))
    if kind == "splishsplash":
        env["LD_PRELOAD"] = gl_dispatch()
    with tempfile.TemporaryDirectory() as workdir:
        result = subprocess.run([sys.executable, __file__, "--worker", kind, "--threads", str(threads),
                                 "--radius", str(radius), "--workdir", workdir],
                                env=env, capture_output=True, text=True)
    if result.returncode != 0:
        raise SystemExit(f"{kind} worker failed ({result.returncode}):\n{result.stderr[-3000:]}")
    return json.loads(result.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--radius", type=float, default=RADIUS)
    parser.add_argument("--worker", choices=["splishsplash", "ours"], help=argparse.SUPPRESS)
    parser.add_argument("--workdir", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker == "splishsplash":
        print(json.dumps(worker_splishsplash(args.radius, Path(args.workdir))))
        return
    if args.worker == "ours":
        print(json.dumps(worker_ours(args.radius, args.threads[0])))
        return
    print(f"dam break 1x1x1 m in 4x3x1.5 m, r = {args.radius} m, {DURATION} s simulated")
    header = f"{'threads':>7} {'solver':<14} {'particles':>9} {'wall s':>8} {'steps':>6} {'p-iter':>7} {'v-iter':>7} {'dens.err %':>10}"
    print(header)
    for threads in args.threads:
        results = {kind: run_worker(kind, threads, args.radius) for kind in ("splishsplash", "ours")}
        for kind, r in results.items():
            print(f"{threads:>7} {kind:<14} {r['particles']:>9} {r['wall']:>8.1f} {r['steps']:>6} "
                  f"{r['pressure_iterations']:>7.2f} {r['divergence_iterations']:>7.2f} {100 * r['density_error']:>10.4f}")
        print(f"{threads:>7} {'ours/SPlisHSPlasH wall-time ratio':<40} {results['ours']['wall'] / results['splishsplash']['wall']:.2f}")
        sys.stdout.flush()


if __name__ == "__main__":
    main()
