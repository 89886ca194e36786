"""Sliced Wasserstein distance: our exact 1-D quantile cost against POT's, and what the subsample does.

    PYTHONPATH=. python benchmarks/sliced_wasserstein.py [--repeats 5] [--projections 32]

1. Speed: ``riverstudy.metrics.distribution.SlicedWasserstein.distance`` and
   ``ot.sliced_wasserstein_distance`` (same directions, so the same value) on two 6-D
   phase-space sets of n and 0.95 n points, interleaved repeats, median and min-max per size.
2. Subsample: the distance with at most m particles per set against the full sets' (32 000
   particles each, same directions), for a large distance (a lattice against its copy sheared
   and shifted along the flow by about a tenth of its depth) and a small one (a jittered copy
   missing 500 particles: as two ground-truth seeds differ), for three seeds.
Prints the CPU model and the load average (the machine is shared), then Markdown tables.
"""

import argparse
import os
import platform
import time

import numpy as np

from riverstudy.metrics.distribution import SlicedWasserstein
from riverstudy.metrics.synthetic import box_lattice


def cpu_model() -> str:
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def speed(sizes, repeats, projections):
    import ot

    rng = np.random.default_rng(0)
    print("| n | ours median s | ours min-max s | POT median s | POT min-max s | POT / ours | same value |")
    print("| ---: | ---: | ---: | ---: | ---: | ---: | --- |")
    for n in sizes:
        a, b = rng.uniform(size=(n, 6)), rng.uniform(size=(int(0.95 * n), 6)) + 0.01
        ours = SlicedWasserstein(projections, n, 3)
        directions = ours.directions(6)
        times = {"ours": [], "pot": []}
        values = {}
        for _ in range(repeats):  # interleaved: load changes hit both alike
            tick = time.perf_counter()
            values["ours"] = ours.distance(a, b)
            times["ours"].append(time.perf_counter() - tick)
            tick = time.perf_counter()
            values["pot"] = float(ot.sliced_wasserstein_distance(a, b, projections=directions, p=2))
            times["pot"].append(time.perf_counter() - tick)
        med = {k: float(np.median(v)) for k, v in times.items()}
        print(f"| {n} | {med['ours']:.3f} | {min(times['ours']):.3f}-{max(times['ours']):.3f} | {med['pot']:.3f} | "
              f"{min(times['pot']):.3f}-{max(times['pot']):.3f} | {med['pot'] / med['ours']:.0f} | "
              f"{np.isclose(values['ours'], values['pot'], rtol=1e-9)} |")


def subsample(projections):
    lattice = box_lattice([0, 0, 0], [0.8, 0.4, 0.1], 0.005)  # 32 000 particles, spacing 0.01 m
    sheared = lattice.copy()
    sheared[:, 0] += 0.1 * sheared[:, 2] + 0.01
    rng = np.random.default_rng(0)
    jittered = lattice[rng.permutation(len(lattice))[:len(lattice) - 500]]
    jittered = jittered + rng.normal(scale=0.002, size=jittered.shape)
    print("| pair | seed | full distance [m] | m = 4000 | m = 10 000 | m = 20 000 |")
    print("| --- | ---: | ---: | ---: | ---: | ---: |")
    for name, other in (("sheared (large)", sheared), ("jittered (small)", jittered)):
        for seed in (3, 4, 5):
            full = SlicedWasserstein(projections, len(lattice), seed).distance(lattice, other)
            ratios = [SlicedWasserstein(projections, m, seed).distance(lattice, other) / full
                      for m in (4000, 10000, 20000)]
            print(f"| {name} | {seed} | {full:.3g} | " + " | ".join(f"{r:.3f} x" for r in ratios) + " |")


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--projections", type=int, default=32)
    parser.add_argument("--sizes", type=int, nargs="+", default=[4000, 20000, 60000])
    args = parser.parse_args()
    print(f"CPU: {cpu_model()}, {os.cpu_count()} cores; load average before: {os.getloadavg()}")
    print(f"\n{args.projections} directions, {args.repeats} interleaved repeats\n")
    speed(args.sizes, args.repeats, args.projections)
    print()
    subsample(args.projections)
    print(f"\nload average after: {os.getloadavg()}")


if __name__ == "__main__":
    main()
