"""Is the hydrostatic tank at rest? Column height and RMS speed against time, this code against others.

Runs ``simulation.scenes.tank`` of ``--config`` (the schema's defaults unless given: a
0.2 x 0.2 x 0.3 m box, 0.2 m of water, r = 0.005 m) with its solver settings for
``--duration`` simulated seconds, once with this checkout's riverstudy (``ours``); with
``--baseline DIR`` once with the riverstudy of DIR (e.g. ``git archive main`` unpacked
there); with ``--splishsplash`` once with pySPlisHSPlasH (Akinci boundary particles, its own
fluid-block placement: centres one particle diameter inside the box; the same solver
settings, mapped from the config as in ``dambreak_vs_splishsplash.py``; run the script with
the interpreter that has pySPlisHSPlasH, see the README). Each runs in its own process.
``--set key=value`` overrides ``simulation.key`` for all (e.g. ``dt_max=0.0025``, to see how
the noise floor moves with the time step). Each process stores its frames; this one reads
them and prints the rest clearance of a flat Akinci wall (``wall_rest_clearance``), the
density of the water each code starts from at t = 0 (after settling where the code settles),
and per frame:

- ``height``: the water height in the tank's interior minus ``water_depth`` [mm]
  (``riverstudy.sph.scenes.tank_water_height``: the mean top of the particles' cells);
- ``rms``: the RMS particle speed in per cent of sqrt(2 g d), d = ``water_depth``;

then per code: the first frame time from which the RMS speed stays below 0.5, 1 and 2 %
(``never`` if it does not by the end), its median over the last second (the noise floor once
the start is forgotten), the steps and pressure iterations a step, and the wall time of the
scene's preparation (placement and, where the code has one, settling) and of the run. Not a
timing benchmark: the runs are not repeated, the machine is shared (its load average is
printed).

    PYTHONPATH=. python benchmarks/tank_rest.py --baseline /tmp/main-code --duration 3
    PYTHONPATH=. /tmp/venv-sph/bin/python benchmarks/tank_rest.py --splishsplash --duration 3
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from machine import load_average, machine_line  # noqa: E402

THRESHOLDS = (0.005, 0.01, 0.02)  # RMS speed / sqrt(2 g d)


def _raw_config(config_path: str | None, overrides: list[str], duration: float, frame_rate: float) -> dict:
    """The config as written (each code fills in its own schema's defaults): ``--config``'s file
    or a bare study, with the overrides and the tank's frames for ``duration``."""
    import yaml

    raw = yaml.safe_load(Path(config_path).read_text()) if config_path else {"study": {"name": "tank"}, "terrain": {}}
    simulation = raw.setdefault("simulation", {})
    for item in overrides:
        key, _, value = item.partition("=")
        simulation[key] = yaml.safe_load(value)
    tank = simulation.setdefault("scenes", {}).setdefault("tank", {})
    tank.update(frames=int(round(duration * frame_rate)) + 1, frame_rate=frame_rate)
    return raw


def worker(config_json: str, threads: int, out: str) -> None:
    """Runs in the code under test: only APIs every version has (config, tank_scene, Simulation)."""
    import time

    from riverstudy.config import validate_config
    from riverstudy.sph.scenes import tank_scene
    from riverstudy.sph.solver import Simulation, SolverSettings
    from riverstudy.stage import set_threads

    config = validate_config(json.loads(config_json))
    set_threads(threads)
    started = time.perf_counter()
    scene = tank_scene(config["simulation"])
    prepared = time.perf_counter()
    simulation = Simulation(scene, SolverSettings.from_config(config["simulation"]))
    times, positions, velocities = [], [], []

    def record(info):
        times.append(info.time)
        positions.append(info.positions.copy())
        velocities.append(info.velocities.copy())

    rows = simulation.run(record, disable_progress=True)
    steps = sum(row["steps"] for row in rows[1:])
    iterations = sum(row["pressure_iterations"] * row["steps"] for row in rows[1:]) / max(steps, 1)
    np.savez(out, times=np.array(times), positions=np.array(positions, dtype=object),
             velocities=np.array(velocities, dtype=object), iterations=np.array([iterations, steps]),
             boundary=scene.boundary_positions,
             boundary_volumes=scene.boundary_volumes, walls=np.array([prepared - started, time.perf_counter() - prepared]))


def worker_splishsplash(config_json: str, threads: int, out: str) -> None:
    """The tank in pySPlisHSPlasH (y up; its box centred on x = z = 0), frames stored in our axes."""
    import time

    import pysplishsplash as sph

    from riverstudy.config import validate_config

    simulation = validate_config(json.loads(config_json))["simulation"]
    tank = simulation["scenes"]["tank"]
    (bx, by, bz), depth = tank["box"], tank["water_depth"]
    workdir = Path(out).parent / "splishsplash"
    workdir.mkdir()
    scene = {
        "Configuration": {
            "particleRadius": tank["particle_radius"], "simulationMethod": 4, "gravitation": [0, -simulation["gravity"], 0],
            "timeStepSize": simulation["dt_max"], "cflMethod": 1, "cflFactor": simulation["cfl"] / 0.4,
            "cflMinTimeStepSize": simulation["dt_min"], "cflMaxTimeStepSize": simulation["dt_max"],
            "boundaryHandlingMethod": 0,  # Akinci 2012 boundary particles, as ours
            "DFSPH": {"minIterations": simulation["min_iterations"], "maxIterations": simulation["max_iterations"],
                      "maxError": 100 * simulation["density_tolerance"],
                      "maxIterationsV": simulation["divergence_max_iterations"],
                      "maxErrorV": 100 * simulation["divergence_tolerance"],
                      "enableDivergenceSolver": simulation["divergence_solve"]},
        },
        "Materials": [{"id": "Fluid", "density0": simulation["rest_density"], "viscosityMethod": 0,
                       "xsph": simulation["viscosity"]}],
        "RigidBodies": [{"geometryFile": str(Path(sys.executable).parent / "data" / "models" / "UnitBox.obj"),
                         "translation": [0, bz / 2, 0], "scale": [bx, bz, by], "isDynamic": False, "isWall": True,
                         "mapInvert": True, "mapThickness": 0.0, "mapResolution": [20, 30, 20]}],
        "FluidBlocks": [{"denseMode": 0, "start": [-bx / 2, 0.0, -by / 2], "end": [bx / 2, depth, by / 2]}],
    }
    (workdir / "tank.json").write_text(json.dumps(scene))
    frame_times = np.arange(tank["frames"]) / tank["frame_rate"]
    times, positions, velocities = [], [], []

    def to_ours(field, shift):  # ours (x, y, z) = SPlisHSPlasH (x, z, y) + shift
        return field[:, [0, 2, 1]] + shift

    def record():
        model = sph.Simulation.getCurrent().getFluidModel(0)
        n = model.numActiveParticles()
        times.append(sph.TimeManager.getCurrent().getTime())
        positions.append(to_ours(np.asarray(model.getFieldBuffer("position"))[:n].astype(np.float64),
                                 np.array([bx / 2, by / 2, 0.0])))
        velocities.append(to_ours(np.asarray(model.getFieldBuffer("velocity"))[:n].astype(np.float64), 0.0))

    iterations = []

    def on_step():  # after each step: store the state at each frame time passed
        iterations.append(sph.Simulation.getCurrent().getTimeStep().getValueInt(sph.TimeStepDFSPH.SOLVER_ITERATIONS))
        if len(times) < len(frame_times) and sph.TimeManager.getCurrent().getTime() >= frame_times[len(times)] - 1e-9:
            record()

    base = sph.Exec.SimulatorBase()
    started = time.perf_counter()
    base.init(sceneFile=str(workdir / "tank.json"), useCache=False, outputDir=str(workdir / "out"), initialPause=False,
              useGui=False, stopAt=float(frame_times[-1]))
    base.setTimeStepCB(on_step)
    prepared = time.perf_counter()
    base.run()  # its fluid exists only once it runs: the first frame is the state after its first step
    from riverstudy.sph.boundary import akinci_volumes, box_walls

    # Its boundary samples are not exposed: the starting density is taken against our walls of the same box.
    walls = box_walls(np.zeros(3), tank["box"], tank["particle_radius"], simulation["boundary_spacing"])
    np.savez(out, times=np.array(times), positions=np.array(positions, dtype=object),
             velocities=np.array(velocities, dtype=object), iterations=np.array([np.mean(iterations), len(iterations)]),
             boundary=walls,
             boundary_volumes=akinci_volumes(walls, tank["particle_radius"]),
             walls=np.array([prepared - started, time.perf_counter() - prepared]))


def run_code(name: str, path: Path, raw: dict, threads: int, workdir: Path) -> dict:
    out = workdir / f"{name}.npz"
    env = dict(os.environ, PYTHONPATH=str(path.resolve()), NUMBA_NUM_THREADS=str(threads), OMP_NUM_THREADS=str(threads),
               OMP_WAIT_POLICY=os.environ.get("OMP_WAIT_POLICY", "PASSIVE"))
    kind = ["--worker"]
    if name == "splishsplash":
        from dambreak_vs_splishsplash import gl_dispatch

        env["LD_PRELOAD"] = gl_dispatch()
        kind = ["--splishsplash-worker"]
    result = subprocess.run([sys.executable, __file__, *kind, json.dumps(raw), "--threads", str(threads), "--out",
                             str(out)], env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    if result.returncode != 0:  # its log (SPlisHSPlasH's is long) only when it failed
        raise SystemExit(f"{name} worker failed ({result.returncode}):\n{result.stdout[-3000:]}")
    with np.load(out, allow_pickle=True) as data:
        return {"times": data["times"], "positions": list(data["positions"]), "velocities": list(data["velocities"]),
                "boundary": data["boundary"], "boundary_volumes": data["boundary_volumes"],
                "pressure_iterations": float(data["iterations"][0]), "steps": int(data["iterations"][1]),
                "prepare_wall": float(data["walls"][0]), "run_wall": float(data["walls"][1])}


def measures(run: dict, tank: dict, gravity: float) -> tuple[np.ndarray, np.ndarray]:
    from riverstudy.sph.kernels import spacing_of
    from riverstudy.sph.scenes import tank_water_height

    spacing = spacing_of(tank["particle_radius"])
    heights = np.array([tank_water_height(x, tank["box"], spacing) for x in run["positions"]]) - tank["water_depth"]
    scale = np.sqrt(2.0 * gravity * tank["water_depth"])
    rms = np.array([np.sqrt(np.mean(np.sum(v**2, axis=1))) for v in run["velocities"]]) / scale
    return heights, rms


def start_density(run: dict, tank: dict) -> str:
    """The density (rest = 1) of the water at t = 0 with the run's own boundary: below the top layer
    its range, and the mean of the layer nearest each wall (x = 0, x = X, y = 0, y = Y, floor)."""
    from riverstudy.sph.density import sph_density
    from riverstudy.sph.kernels import spacing_of

    positions, box, radius = run["positions"][0], np.asarray(tank["box"]), tank["particle_radius"]
    density, _ = sph_density(positions, radius, 1.0, run["boundary"], run["boundary_volumes"])
    below = positions[:, 2] < positions[:, 2].max() - 0.5 * spacing_of(radius)
    gaps = np.column_stack([positions[:, 0], box[0] - positions[:, 0], positions[:, 1], box[1] - positions[:, 1],
                            positions[:, 2]])
    layers = [density[gaps[:, k] < gaps[:, k].min() + 0.5 * spacing_of(radius)].mean() for k in range(5)]
    return (f"{density[below].min():.3f}..{density[below].max():.3f} below the top layer; wall layers "
            + " ".join(f"{name} {value:.3f} ({gaps[:, k].min() / radius:.2f} r)"
                       for k, (name, value) in enumerate(zip(("x=0", "x=X", "y=0", "y=Y", "floor"), layers))))


def print_wall_clearance(radius: float) -> None:
    from riverstudy.sph.scenes import wall_layer_density, wall_rest_clearance

    print("rest clearance of a flat wall (this code): " + ", ".join(
        f"{wall_rest_clearance(radius, b) / radius:.3f} r at boundary spacing {b} r" for b in (1.0, 1.5, 2.0)))
    print("its first layer's density at 1.5 r spacing: " + ", ".join(
        f"{wall_layer_density(c * radius, radius, 1.5):.3f} at {c} r" for c in (2.0, 2.2, 2.5, 3.5)))


def settles_at(times: np.ndarray, rms: np.ndarray, threshold: float) -> str:
    above = np.flatnonzero(rms >= threshold)
    if not len(above):
        return f"{times[0]:.2f} s"
    return "never" if above[-1] == len(rms) - 1 else f"{times[above[-1] + 1]:.2f} s"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", help="study config (default: the schema's defaults)")
    parser.add_argument("--baseline", help="checkout (or exported tree) whose riverstudy to compare with")
    parser.add_argument("--duration", type=float, default=3.0, help="simulated seconds")
    parser.add_argument("--frame-rate", type=float, default=10.0)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override simulation.KEY")
    parser.add_argument("--splishsplash", action="store_true", help="also run the tank in pySPlisHSPlasH")
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    parser.add_argument("--splishsplash-worker", help=argparse.SUPPRESS)
    parser.add_argument("--out", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        worker(args.worker, args.threads, args.out)
        return
    if args.splishsplash_worker:
        worker_splishsplash(args.splishsplash_worker, args.threads, args.out)
        return

    from riverstudy.config import validate_config

    raw = _raw_config(args.config, args.set, args.duration, args.frame_rate)
    simulation = validate_config(json.loads(json.dumps(raw)))["simulation"]
    tank, gravity = simulation["scenes"]["tank"], float(simulation["gravity"])
    codes = {"ours": Path(__file__).resolve().parent.parent}
    if args.baseline:
        codes["baseline"] = Path(args.baseline)
    if args.splishsplash:
        codes["splishsplash"] = codes["ours"]  # its worker needs our config code only
    print(machine_line())
    print(f"load average before: {load_average()}")
    print(f"tank {tank['box']} m, water depth {tank['water_depth']} m, r = {tank['particle_radius']} m, "
          f"{args.duration} s, {args.threads} thread(s), overrides {args.set or 'none'}; codes: "
          + ", ".join(f"{name} = {path}" for name, path in codes.items()))
    results = {}
    with tempfile.TemporaryDirectory() as workdir:
        for name, path in codes.items():
            run = run_code(name, path, raw, args.threads, Path(workdir))
            results[name] = (run, *measures(run, tank, gravity))
    print(f"load average after: {load_average()}")
    print_wall_clearance(tank["particle_radius"])
    for name, (run, _, _) in results.items():
        against = " (after its first step, against our walls of the box)" if name == "splishsplash" else ""
        print(f"{name} at t = 0{against}, density: {start_density(run, tank)}")
    names = list(results)
    print(f"{'t [s]':>7}" + "".join(f"{name + ' height-d [mm]':>28}{name + ' rms [%]':>22}" for name in names))
    times = results[names[0]][0]["times"]
    for k, t in enumerate(times):
        print(f"{t:>7.3f}" + "".join(f"{1000 * results[n][1][k]:>+28.2f}{100 * results[n][2][k]:>22.3f}" for n in names))
    for name in names:
        run, heights, rms = results[name]
        last = run["times"] >= run["times"][-1] - 1.0 + 1e-9
        stays = ", ".join(f"< {100 * c:g} % from {settles_at(run['times'], rms, c)}" for c in THRESHOLDS)
        print(f"{name}: {len(run['positions'][0])} particles; rms {stays}; median rms over the last second "
              f"{100 * np.median(rms[last]):.3f} %; height {1000 * heights[-1]:+.2f} mm at the end; "
              f"{run['steps']} steps, {run['pressure_iterations']:.1f} pressure iterations a step; wall "
              f"{run['prepare_wall']:.1f} s preparing, {run['run_wall']:.1f} s running")


if __name__ == "__main__":
    main()
