"""Numba's threading layers side by side on the river: OpenMP against TBB, 1 and 2 threads.

On a machine with more busy processes than cores, OpenMP's static schedule makes every
parallel loop wait at its barrier for a thread the OS has descheduled; TBB's work stealing
lets the running thread take over the waiting one's share. This runs ``riverstudy
simulate``'s solver on ``--config``'s base terrain at ``--resolution`` for ``--frames``
frames, each configuration in its own process (kernels warmed up first), ``--repeats``
rounds interleaved, and prints the median loop wall time with its spread per configuration.
Both layers give the same numbers (no kernel depends on which thread runs which iterations:
``tests/physics/test_sph_solver.py`` checks 1 against 2 threads).

    PYTHONPATH=. python benchmarks/threading_layers.py --resolution high --frames 20 \
        --set simulation.min_particles_per_thread=1
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

CONFIGS = (("omp", 2), ("tbb", 2), ("omp", 1), ("tbb", 1))


def worker(config_path: str, resolution: str, frames: int, threads: int, overrides: list[str]) -> dict:
    import numba

    from riverstudy.config import load_config
    from riverstudy.stage import set_threads
    from solver_profile import river_simulation

    set_threads(threads)
    config = load_config(config_path, overrides)
    river_simulation(config, "low", frames=2).run(lambda info: None, disable_progress=True)  # warm-up
    simulation = river_simulation(config, resolution, frames=frames)
    started = time.perf_counter()
    simulation.run(lambda info: None, disable_progress=True)
    wall = time.perf_counter() - started
    return {"wall": wall, "steps": simulation.step_index, "particles": len(simulation.positions),
            "layer": numba.threading_layer(), "checksum": float(np.abs(simulation.positions).sum())}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="workflows/config/quick.yaml")
    parser.add_argument("--resolution", default="high", choices=["low", "medium", "high"])
    parser.add_argument("--frames", type=int, default=20)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE",
                        help="config overrides, e.g. simulation.min_particles_per_thread=1 to run every step on "
                             "all threads (by default small steps run single-threaded whatever --threads says)")
    parser.add_argument("--worker", nargs=2, metavar=("LAYER", "THREADS"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        print(json.dumps(worker(args.config, args.resolution, args.frames, int(args.worker[1]), args.set)))
        return
    from machine import load_average, machine_line

    print(machine_line())
    print(f"river {args.config} base terrain, {args.resolution} resolution, {args.frames} frames; "
          f"{args.repeats} interleaved repeats; overrides {args.set}; load average at start {load_average()}")
    runs = {config: [] for config in CONFIGS}
    for repeat in range(args.repeats):
        for layer, threads in CONFIGS:
            env = dict(os.environ, NUMBA_THREADING_LAYER=layer, NUMBA_NUM_THREADS=str(threads))
            out = subprocess.run([sys.executable, __file__, "--config", args.config, "--resolution", args.resolution,
                                  "--frames", str(args.frames), "--worker", layer, str(threads), "--set", *args.set],
                                 env=env, capture_output=True, text=True)
            if out.returncode != 0:
                raise SystemExit(f"{layer}/{threads} worker failed:\n{out.stderr[-3000:]}")
            result = json.loads(out.stdout.strip().splitlines()[-1])
            runs[(layer, threads)].append(result)
            print(f"  round {repeat + 1} {layer} {threads} threads: {result['wall']:.1f} s, {result['steps']} steps, "
                  f"{result['particles']} particles, layer {result['layer']}, load average {load_average()}", flush=True)
    print(f"{'layer':<6} {'threads':>7} {'wall s median (min-max)':>26} {'ms/step':>8}")
    for (layer, threads), results in runs.items():
        walls = [r["wall"] for r in results]
        print(f"{layer:<6} {threads:>7} {np.median(walls):>12.1f} ({np.min(walls):.1f}-{np.max(walls):.1f})"
              f"{'':>6} {1000 * np.median(walls) / results[0]['steps']:>8.1f}")
    sums = {r["checksum"] for results in runs.values() for r in results}
    print(f"final positions identical in every run: {len(sums) == 1}; load average at end {load_average()}")


if __name__ == "__main__":
    main()
