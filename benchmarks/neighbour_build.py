"""The solver's fluid neighbour-list build (``NeighbourSearch`` on cell-ordered particles searched
against themselves: the upper-only scan and the mirror) timed for two code trees side by side.

Each tree runs in its own process (``PYTHONPATH=<tree>``), on the same jittered lattice of
particles at the river's spacing, with 1 and 2 threads; the trees alternate over ``--repeats``
rounds and the script prints each one's median time per build, its spread, and the ratio of the
medians, with the CPU model.

    python benchmarks/neighbour_build.py --tree main=/tmp/main-code --tree new=. --particles 30000 180000
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.stage_fixed_cost import cpu_model, load_line, spread  # noqa: E402

CHILD = r"""
import json, sys, time
import numpy as np, numba
from riverstudy.sph.neighbors import NeighbourSearch, grid_for_points, sort_into_cells
count, threads, builds = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
numba.set_num_threads(threads)
radius = 0.0025
spacing, support = 2 * radius, 4 * radius
side = np.array([4.0, 2.0, 1.0]) * (count / 8.0) ** (1 / 3)  # a slab of water 4:2:1
axes = [np.arange(int(round(n))) * spacing for n in side]
points = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
points = points + np.random.default_rng(0).normal(0.0, 0.05 * spacing, points.shape)
grid = grid_for_points(points, cell_size=support)
cell_start, order = sort_into_cells(points, grid)
points = np.ascontiguousarray(points[order])
cell_start, _ = sort_into_cells(points, grid)
search = NeighbourSearch()
search(points, points, grid, cell_start, None, support, True)  # compile or load, size the table
times = []
for _ in range(builds):
    started = time.perf_counter()
    search(points, points, grid, cell_start, None, support, True)
    times.append(time.perf_counter() - started)
print(json.dumps({"particles": len(points), "seconds": float(np.median(times))}))
"""


def build_time(tree: str, count: int, threads: int, builds: int) -> tuple[int, float]:
    env = dict(os.environ, PYTHONPATH=tree, NUMBA_NUM_THREADS=str(max(threads, 2)))
    out = subprocess.run([sys.executable, "-c", CHILD, str(count), str(threads), str(builds)], env=env,
                         capture_output=True, text=True, cwd=tree)
    if out.returncode != 0:
        raise RuntimeError(out.stderr[-2000:])
    result = json.loads(out.stdout.strip().splitlines()[-1])
    return result["particles"], result["seconds"]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tree", action="append", required=True, metavar="NAME=PATH", help="twice")
    parser.add_argument("--particles", type=int, nargs="+", default=[30000, 180000])
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--builds", type=int, default=15, help="builds per process (their median is one sample)")
    args = parser.parse_args(argv)
    trees = dict(item.split("=", 1) for item in args.tree)
    print(f"# CPU: {cpu_model()}; {load_line()} (start)")
    print(f"# trees: {trees}; {args.repeats} interleaved rounds of {args.builds} builds each (the median per round)")
    print("| particles | threads | " + " | ".join(f"{name} [ms]" for name in trees) + " | ratio (first / second) |")
    print("|---|---|" + "---|" * len(trees) + "---|")
    for count in args.particles:
        for threads in args.threads:
            samples: dict[str, list[float]] = {name: [] for name in trees}
            for round_ in range(args.repeats):
                names = list(trees) if round_ % 2 == 0 else list(trees)[::-1]
                for name in names:
                    particles, seconds = build_time(trees[name], count, threads, args.builds)
                    samples[name].append(1000.0 * seconds)
            medians = [float(np.median(samples[name])) for name in trees]
            print(f"| {particles} | {threads} | " + " | ".join(spread(samples[name]) for name in trees)
                  + f" | {medians[0] / medians[1]:.2f} |")
    print(f"# {load_line()} (end)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
