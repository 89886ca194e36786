"""What keeps the hydrostatic tank moving? Its RMS speed split by where the particles are, per variant.

Settles ``simulation.scenes.tank`` once with the default settings (``tank_scene``; cached as a
pickle in ``--cache``, the settling is the slow part), then runs each variant for
``--duration`` s from that same settled water, so the variants differ only in the solver.
``--set key=value`` overrides ``simulation.key`` for the run (not the settling);
``--warm-start-everywhere`` is ``--set warm_start_compressed_only=false``: the warm start
applies the stored stiffness to every particle, not only to those compressed at the start of
the solve. After every step it records the RMS
speed in per cent of sqrt(2 g d) of all particles and of three groups, fixed by their
settled positions (the water barely moves): ``top`` (within one spacing of the top particle),
``wall`` (the layer next to a wall or the floor, below the top) and ``interior`` (the rest),
and of the vertical velocity alone (``--count-masked``: also the share of particles whose warm
start the solve's mask switches off). Prints the medians over the last second, the RMS at
t = 1 s, and the mean pressure and divergence iterations and density errors of the last second.

    PYTHONPATH=. python benchmarks/tank_noise.py --duration 2 --set warm_start=0
"""

from __future__ import annotations

import argparse
import dataclasses
import pickle
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from machine import machine_line  # noqa: E402


def simulation_config(overrides: list[str], duration: float, frame_rate: float) -> dict:
    import yaml

    from riverstudy.config import validate_config

    raw = {"study": {"name": "tank"}, "terrain": {}, "simulation": {}}
    for item in overrides:
        key, _, value = item.partition("=")
        raw["simulation"][key] = yaml.safe_load(value)
    raw["simulation"].setdefault("scenes", {}).setdefault("tank", {}).update(
        frames=int(round(duration * frame_rate)) + 1, frame_rate=frame_rate)
    return validate_config(raw)["simulation"]


def settled_tank(cache: Path, simulation: dict):
    from riverstudy.sph.scenes import tank_scene

    path = cache / "tank_settled_default.pkl"
    if path.exists():
        return pickle.loads(path.read_bytes())
    scene = tank_scene(simulation)
    cache.mkdir(parents=True, exist_ok=True)
    path.write_bytes(pickle.dumps(scene))
    return scene


def count_masked_warm_starts(run, groups: dict[str, np.ndarray], counts: list) -> None:
    """Wrap the solver's Jacobi solve: before each constant-density solve, append the fraction of
    particles (all and per group) that hold a stored stiffness but are not compressed at the
    start of the solve, i.e. whose warm start the mask in ``jacobi_solve`` switches off."""
    import riverstudy.sph.solver as solver
    from riverstudy.sph import dfsph

    solve = solver.jacobi_solve

    def jacobi_solve(mode, velocities, density, alpha, pair_gradients, boundary_gradient, fluid_offsets,
                     fluid_indices, neighbour_counts, min_neighbours, dt, *rest):
        if mode == dfsph.DENSITY:
            kappa = np.empty(len(velocities))
            dfsph.solver_error(velocities, density, alpha, pair_gradients, boundary_gradient, fluid_offsets,
                               fluid_indices, neighbour_counts, min_neighbours, dt, mode, kappa)
            masked = np.empty(len(velocities), dtype=bool)
            masked[run.ids] = (kappa <= 0.0) & (rest[3] > 0.0)  # rest[3]: the stored stiffness (after tolerance, min and max iterations)
            counts.append([run.time, masked.mean(), *(masked[g].mean() for g in groups.values())])
        return solve(mode, velocities, density, alpha, pair_gradients, boundary_gradient, fluid_offsets,
                     fluid_indices, neighbour_counts, min_neighbours, dt, *rest)

    solver.jacobi_solve = jacobi_solve


def particle_groups(positions: np.ndarray, box, radius: float, spacing: float) -> dict[str, np.ndarray]:
    box = np.asarray(box, dtype=np.float64)
    gaps = np.column_stack([positions[:, 0], box[0] - positions[:, 0], positions[:, 1], box[1] - positions[:, 1],
                            positions[:, 2]])
    top = positions[:, 2] > positions[:, 2].max() - spacing
    wall = (gaps.min(axis=1) < 2.2 * radius + 0.75 * spacing) & ~top  # the layer at the rest clearance 2.2 r
    return {"top": top, "wall": wall, "interior": ~top & ~wall}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=2.0)
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override simulation.KEY")
    parser.add_argument("--warm-start-everywhere", action="store_true")
    parser.add_argument("--count-masked", action="store_true",
                        help="also print the share of particles whose warm start is masked off")
    parser.add_argument("--cache", default="/tmp/tank_noise", help="directory of the settled tank")
    args = parser.parse_args()

    from riverstudy.sph.kernels import spacing_of
    from riverstudy.sph.solver import Simulation, SolverSettings

    overrides = args.set + (["warm_start_compressed_only=false"] if args.warm_start_everywhere else [])
    simulation = simulation_config(overrides, args.duration, 10.0)
    tank = simulation["scenes"]["tank"]
    scene = settled_tank(Path(args.cache), simulation_config([], args.duration, 10.0))
    scene = dataclasses.replace(scene, frames=tank["frames"], frame_rate=tank["frame_rate"])
    run = Simulation(scene, SolverSettings.from_config(simulation))
    groups = particle_groups(scene.fluid_positions, tank["box"], tank["particle_radius"],
                             spacing_of(tank["particle_radius"]))
    scale = 100.0 / np.sqrt(2.0 * simulation["gravity"] * tank["water_depth"])
    records = []
    advance = run._advance

    def recorded_advance(until):
        advance(until)
        v = np.empty_like(run.velocities)
        v[run.ids] = run.velocities  # back in the settled order the groups index
        step = run._interval[-1]
        records.append([run.time, step["pressure_iterations"], step["divergence_iterations"], step["density_error"],
                        step["density_error_max"], scale * np.sqrt(np.mean(np.sum(v**2, axis=1))),
                        *(scale * np.sqrt(np.mean(np.sum(v[g]**2, axis=1))) for g in groups.values()),
                        scale * np.sqrt(np.mean(v[:, 2]**2))])

    run._advance = recorded_advance
    masked = []
    if args.count_masked:
        count_masked_warm_starts(run, groups, masked)
    started = time.perf_counter()
    run.run(lambda info: None, disable_progress=True)
    r = np.array(records)
    last = r[:, 0] > r[-1, 0] - 1.0 - 1e-9
    at_1s = r[np.argmin(np.abs(r[:, 0] - 1.0)), 5]
    median = np.median(r[last], axis=0)
    mean = r[last].mean(axis=0)
    print(machine_line())
    print(f"overrides {args.set or 'none'}{', warm start everywhere' if args.warm_start_everywhere else ''}; "
          f"{len(r)} steps, wall {time.perf_counter() - started:.1f} s; particles "
          + " ".join(f"{name} {int(g.sum())}" for name, g in groups.items()))
    print(f"rms [%] median over the last second: all {median[5]:.3f}, top {median[6]:.3f}, wall {median[7]:.3f}, "
          f"interior {median[8]:.3f}, vertical {median[9]:.3f}; at 1 s {at_1s:.3f}; pressure iterations "
          f"{mean[1]:.1f}, divergence {mean[2]:.2f}, density error mean {mean[3]:.2e} max {mean[4]:.2e}")
    if masked:
        m = np.array(masked)
        share = 100.0 * m[m[:, 0] > m[-1, 0] - 1.0 - 1e-9, 1:].mean(axis=0)
        print("warm start masked off (stored stiffness, not compressed at the solve's start), mean over the last "
              "second [% of particles]: all {:.1f}, ".format(share[0])
              + ", ".join(f"{name} {value:.1f}" for name, value in zip(groups, share[1:])))


if __name__ == "__main__":
    main()
