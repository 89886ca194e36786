"""One river run on every core, or one run per core? Throughput of `riverstudy simulate` both ways.

A study runs many simulations. Snakemake can give each run all the cores (`study.threads` =
the core count: one run at a time) or one core each (`study.threads: 1`: as many runs side by
side as there are cores). The first pays for what does not scale inside a run (the serial
emitter, re-sort and reductions, the threads' synchronisation); the second for the runs sharing
the memory bandwidth and caches. This benchmark measures which finishes more runs per hour on
this machine: each round starts a layout `KxT` (K runs side by side, T threads each) and times
it until its last run ends, the layouts interleaved over the rounds. Every run is the same
command (same config, terrain, seed), so its outputs must be the same whatever the layout
(checked: the diagnostics CSVs' per-frame particle counts and steps).

    PYTHONPATH=. python benchmarks/concurrent_runs.py --config /tmp/prof375.yaml \
        --terrain results/scaling/terrain/bend.h5 --layouts 1x2 2x1 --repeats 3

Prints each run's wall time, each layout's median wall time with its spread and its throughput
(runs per hour), and the throughput ratio of every layout to the first.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parent))
from machine import load_average, machine_line  # noqa: E402


def layout(text: str) -> tuple[int, int]:
    try:
        runs, threads = (int(part) for part in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"a layout is RUNSxTHREADS, e.g. 2x1; got {text!r}") from None
    if runs < 1 or threads < 1:
        raise argparse.ArgumentTypeError(f"runs and threads must be >= 1; got {text!r}")
    return runs, threads


def run_layout(args, runs: int, threads: int, folder: Path) -> tuple[float, list[float], list[Path]]:
    """Start ``runs`` simulations of ``threads`` threads at once; wall time until the last ends."""
    env = dict(os.environ, NUMBA_NUM_THREADS=str(threads), OMP_NUM_THREADS=str(threads))
    processes, started, outputs = [], time.perf_counter(), []
    for index in range(runs):
        out = folder / f"run{runs}x{threads}-{index}.h5"
        outputs.append(out.with_suffix(".csv"))
        command = ["riverstudy", "simulate", "--config", args.config, "--terrain", args.terrain,
                   "--resolution", args.resolution, "--seed", str(args.seed), "--threads", str(threads),
                   "--out", str(out), "--diagnostics", str(out.with_suffix(".csv"))]
        for override in args.set:
            command += ["--set", override]
        processes.append((subprocess.Popen(command, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE),
                          time.perf_counter()))
    ends = []
    for process, start in processes:
        _, error = process.communicate()
        ends.append(time.perf_counter() - start)
        if process.returncode:
            sys.exit(f"run failed ({process.returncode}):\n{error.decode()[-2000:]}")
    return time.perf_counter() - started, ends, outputs


def run_signature(csv: Path) -> tuple:
    table = pd.read_csv(csv, comment="#")
    return tuple(table["particles"]), tuple(table["step"])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--config", required=True)
    parser.add_argument("--terrain", required=True)
    parser.add_argument("--resolution", default="high")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--set", action="append", default=[], help="a config override for every run")
    parser.add_argument("--layouts", type=layout, nargs="+", default=[(1, 2), (2, 1)])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()

    print(machine_line())
    print(f"config {args.config}, terrain {args.terrain}, resolution {args.resolution}, seed {args.seed}, "
          f"overrides {args.set or 'none'}; {args.repeats} interleaved rounds; load average {load_average()}")
    walls = {key: [] for key in args.layouts}
    signatures = set()
    with tempfile.TemporaryDirectory(prefix="concurrent-runs-") as scratch:
        for round_index in range(args.repeats):
            for runs, threads in args.layouts:
                wall, ends, outputs = run_layout(args, runs, threads, Path(scratch))
                walls[(runs, threads)].append(wall)
                signatures.update(run_signature(csv) for csv in outputs)
                print(f"  round {round_index + 1} {runs}x{threads}: {wall:7.1f} s until the last run ended "
                      f"(runs {', '.join(f'{end:.1f}' for end in ends)} s); load average {load_average()}", flush=True)
    print(f"{'layout':>8} {'runs':>5} {'wall s median (min-max)':>26} {'runs per hour':>14} {'vs first':>9}")
    first = None
    for (runs, threads), values in walls.items():
        median = statistics.median(values)
        throughput = runs * 3600.0 / median
        first = first or throughput
        print(f"{runs}x{threads:<6} {runs:5d} {median:10.1f} ({min(values):.1f}-{max(values):.1f})"
              f"{'':>6} {throughput:14.1f} {throughput / first:9.2f}")
    print(f"every run the same (particle counts and steps per frame): {len(signatures) == 1}")
    print(f"load average at end {load_average()}")


if __name__ == "__main__":
    main()
