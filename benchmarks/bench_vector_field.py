"""Method A field build: direct (SuperLU) vs CG, side by side, for 1e5..1e6-node lattices.

Usage: python benchmarks/bench_vector_field.py [--config workflows/config/quick.yaml]
       [--nodes 1e5 3e5 1e6] [--deformation bend] [--particles 200000] [--solvers ...]

Columns: wall-clock seconds of solve_laplace (assembly + preconditioner/factorisation +
solve, x, y and z) per solver; the largest difference between the solvers' fields; the time
to deform 1e5 particles (trilinear displacement + Jacobian + velocity map + det).

The lattice encloses the base and deformed terrains plus a water layer; the correspondence
count and band come from the config's method_a section. Times are wall-clock seconds of
one run each; Numba kernels are compiled (or loaded from cache) before timing.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from riverstudy.config import load_config
from riverstudy.deform.field.laplace import solve_laplace
from riverstudy.deform.field.lattice import Lattice
from riverstudy.deform.field.method import assign_correspondences, deform_frame
from riverstudy.stage import set_threads
from riverstudy.terrain.from_config import terrain_from_config
from riverstudy.terrain.deform import sample_correspondences

WATER_DEPTH = 0.15  # stands in for the particles' extent above the bed


def spacing_for(nodes: float, box: np.ndarray, padding: float) -> float:
    extent = box[1] - box[0] + 2 * padding
    return float((np.prod(extent) / nodes) ** (1.0 / 3.0))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="workflows/config/quick.yaml")
    parser.add_argument("--deformation", default="bend")
    parser.add_argument("--nodes", type=float, nargs="+", default=[1e5, 3e5, 1e6])
    parser.add_argument("--particles", type=int, default=200_000)
    parser.add_argument("--solvers", nargs="+", default=["direct", "cg-multigrid", "cg-jacobi"],
                        help="direct, cg-multigrid, cg-jacobi")
    parser.add_argument("--threads", type=int, default=None, help="Numba threads (default: study.threads)")
    parser.add_argument("--direct-max", type=float, default=1.5e5, help="skip the direct solver above this many nodes")
    args = parser.parse_args()

    config = load_config(args.config)
    set_threads(args.threads or config["study"]["threads"])
    method = config["method_a"]
    base = terrain_from_config(config, "base")
    deformed = terrain_from_config(config, args.deformation)
    box = np.vstack([base.bounds(), deformed.bounds()])
    box = np.array([box.min(axis=0), box.max(axis=0) + [0, 0, WATER_DEPTH]])
    p0, p1 = sample_correspondences(
        base, deformed, method["correspondences"], method["correspondence_band"], np.random.default_rng(1)
    )
    rng = np.random.default_rng(2)
    particles = rng.uniform(box[0], box[1], (args.particles, 3))
    velocities = rng.normal(size=(args.particles, 3))

    # compile (or load) every Numba kernel, multigrid levels included, before timing
    warm = Lattice.enclosing([box, p0, p1], spacing_for(3e4, box, method["lattice_padding"]), method["lattice_padding"])
    solve_laplace(warm, *assign_correspondences(warm, p0, p1, method["splat"]), "cg")
    print(f"config {args.config}, {len(p0)} correspondences, splat {method['splat']}, "
          f"cg_tolerance {method['cg_tolerance']:g}")
    header = f"{'nodes':>9} {'shape':>16} {'fixed':>6} " + " ".join(f"{s + ' [s]':>16}" for s in args.solvers)
    header += f" {'max|diff|':>10} {'apply/1e5 [s]':>14}"
    print(header)
    for nodes in args.nodes:
        spacing = spacing_for(nodes, box, method["lattice_padding"])
        lattice = Lattice.enclosing([box, p0, p1], spacing, method["lattice_padding"])
        mask, values = assign_correspondences(lattice, p0, p1, method["splat"])
        times, fields = [], []
        for name in args.solvers:
            if name == "direct" and lattice.n_nodes > args.direct_max:
                times.append(float("nan"))
                continue
            solver, _, preconditioner = name.partition("-")
            start = time.perf_counter()
            fields.append(solve_laplace(lattice, mask, values, solver, method["cg_tolerance"], 100_000,
                                        preconditioner=preconditioner or "multigrid"))
            times.append(time.perf_counter() - start)
        diff = max(float(np.abs(f - fields[0]).max()) for f in fields)
        deform_frame(fields[0], lattice, particles[:10], velocities[:10])  # compile / warm up
        start = time.perf_counter()
        deform_frame(fields[0], lattice, particles, velocities)
        apply = (time.perf_counter() - start) * 1e5 / args.particles
        print(f"{lattice.n_nodes:>9} {str(lattice.shape):>16} {int(mask.sum()):>6} "
              + " ".join(f"{t:>16.2f}" if t == t else f"{'skipped':>16}" for t in times) + f" {diff:>10.2e} {apply:>14.3f}", flush=True)


if __name__ == "__main__":
    main()
