"""The speed-ups at one level of a finished scaling study, measured side by side in one run.

The scaling study times every job once, inside a Snakemake run that runs two jobs at a time; a
job that ran beside a heavy neighbour (or another user's work) is slowed, and the speed-up of a
method is then the ratio of two single measurements taken at different moments. This benchmark
runs, at one level, the high-res re-simulation (the ground truth's own job) and the methods'
jobs again, each in a fresh process, one at a time, interleaved over ``--repeats`` rounds, and
prints each job's median wall time with its spread and the speed-ups per round.

Each command is the one its rule runs (a Snakemake dry run with the rule forced), its outputs
sent to a scratch folder instead of the study's:

    python benchmarks/level_speedup.py --config workflows/config/scaling.yaml --level 0.00375 \\
        [--methods A B B-flow] [--repeats 2] [--workdir .]
"""

from __future__ import annotations

import argparse
import os
import re
import shlex
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.stage_fixed_cost import cpu_model, load_line, spread  # noqa: E402

RULES = {"A": "deform_field", "B": "deform_pca", "B-flow": "deform_pca", "C": "deform_transfer"}


def job(target: str, rule: str, configs: list[str], workdir: Path, scratch: Path) -> list[str]:
    """The rule's command for ``target`` with every output of the job moved into ``scratch``."""
    # --cores all: a dry run without it plans every job on one core, so its commands would say --threads 1
    command = [sys.executable, "-m", "snakemake", "--snakefile", str(ROOT / "Snakefile"), "-n", "-p", "--cores", "all",
               "--forcerun", rule, "--configfile", *configs, "--", target]
    out = subprocess.run(command, cwd=workdir, capture_output=True, text=True)
    if out.returncode != 0:
        raise RuntimeError(f"dry run for {target} failed:\n{out.stdout[-2000:]}\n{out.stderr[-2000:]}")
    text = out.stdout + out.stderr
    blocks = text.split(f"rule {rule}:")
    outputs = re.search(r"^\s*output: (.+)$", blocks[-1], re.M).group(1).split(", ")
    shell = [line for line in text.splitlines() if line.strip().startswith(("riverstudy ", "Shell command: riverstudy "))]
    line = "riverstudy " + shell[-1].split("riverstudy ", 1)[1].split(" > ", 1)[0]
    for path in outputs:
        line = line.replace(path, str(scratch / path))
        (scratch / path).parent.mkdir(parents=True, exist_ok=True)
    return shlex.split(line)


def wall(command: list[str], cwd: Path) -> float:
    started = time.perf_counter()
    result = subprocess.run([sys.executable, "-m", "riverstudy.cli", *command[1:]], cwd=cwd, capture_output=True,
                            text=True)
    if result.returncode != 0:
        raise RuntimeError(f"{shlex.join(command)} failed:\n{result.stderr[-2000:]}")
    return time.perf_counter() - started


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", nargs="+", default=["workflows/config/scaling.yaml"])
    parser.add_argument("--level", type=float, required=True, help="the high-res radius of the level [m]")
    parser.add_argument("--methods", nargs="+", default=["A", "B"], choices=sorted(RULES))
    parser.add_argument("--terrain", default="bend")
    parser.add_argument("--seed", type=int, default=1, help="the ground truth's seed whose job is timed")
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--workdir", default=".", help="the folder the finished study ran in")
    args = parser.parse_args(argv)

    import yaml

    workdir = Path(args.workdir).resolve()
    name = None
    for path in args.config:
        name = (yaml.safe_load((workdir / path).read_text()).get("study") or {}).get("name", name)
    results = f"results/{name}"
    variant = f"@high_radius={args.level:g}"
    scratch = Path(tempfile.mkdtemp(prefix="level-speedup-"))
    jobs = {"re-simulation": job(f"{results}/sim/{args.terrain}/high{variant}-seed{args.seed}.h5", "simulate",
                                 args.config, workdir, scratch)}
    for method in args.methods:
        jobs[method] = job(f"{results}/deform/{args.terrain}/{method}{variant}.h5", RULES[method], args.config,
                           workdir, scratch)
    env_note = os.environ.get("NUMBA_NUM_THREADS", "the rules' --threads")
    print(f"# CPU: {cpu_model()}, {os.cpu_count()} logical cores; Python {sys.version.split()[0]}; "
          f"threads: {env_note}; {load_line()} (start)")
    print(f"# level {1000 * args.level:g} mm of {results} ({args.terrain}, ground truth seed {args.seed}); "
          f"{args.repeats} interleaved rounds, one job at a time, outputs in {scratch}")
    for label, command in jobs.items():
        print(f"#   {label}: {shlex.join(command)}")
    for label, command in jobs.items():  # one unmeasured run of each method (the re-simulation's minutes would
        if label != "re-simulation":  # double the benchmark; its start-up is a small part of it)
            wall(command, workdir)
    times: dict[str, list[float]] = {label: [] for label in jobs}
    for repeat in range(args.repeats):
        order = list(jobs) if repeat % 2 == 0 else list(reversed(jobs))
        for label in order:
            times[label].append(wall(jobs[label], workdir))
            print(f"#   round {repeat + 1} {label:14s} {times[label][-1]:8.2f} s  {load_line()}", flush=True)
    print("| job | wall [s] median (min-max) | speed-up of medians | per round |")
    print("|---|---|---|---|")
    resim = np.asarray(times["re-simulation"])
    for label, values in times.items():
        values = np.asarray(values)
        if label == "re-simulation":
            print(f"| {label} | {spread(values)} | 1 | |")
            continue
        rounds = ", ".join(f"{ratio:.0f}" for ratio in resim / values)
        print(f"| {label} | {spread(values)} | {np.median(resim) / np.median(values):.0f}× | {rounds} |")
    print(f"# {load_line()} (end)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
