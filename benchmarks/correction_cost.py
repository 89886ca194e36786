"""What the incompressibility correction adds to method B, measured side by side.

    python benchmarks/correction_cost.py [--study quick] [--terrain bend] [--repeats 5] [--threads 2]

Needs a finished study (``results/<study>``: its terrains, the stored reference run and the
low-res target run). Runs, ``--repeats`` times in turn so that machine noise hits all of them
alike, the three stage commands the workflow runs for method B and B+:

1. the low-res target simulation on the deformed terrain (``riverstudy simulate``),
2. method B (``riverstudy deform-pca``),
3. method B+ (``riverstudy deform-pca --correct``: the same fit, every frame corrected in the
   same process),

each as its own process (start-up included, as Snakemake's ``benchmark:`` measures them), and
prints the median wall time of each, method B's total (1 + 2), the correction's cost (3 - 2)
and that cost as a share of method B's total: the issue's goal is at most 20 %. Also the
median of the per-repeat differences (3 - 2, run back to back) and the correction's own timer
from B+'s diagnostics (``timings.correct_s``). Outputs go to a temporary folder; the study's
results are only read.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def commands(study: Path, config: Path, terrain: str, seeds: dict, threads: int, out: Path) -> dict[str, list[str]]:
    cli = [sys.executable, "-m", "riverstudy.cli"]
    common = ["--config", str(config), "--threads", str(threads)]
    target = study / "sim" / terrain / f"low-seed{seeds['target']}.h5"
    pca = [*cli, "deform-pca", *common, "--reference", str(study / "sim" / "base" / f"high-seed{seeds['reference']}.h5"),
           "--target", str(target), "--base-terrain", str(study / "terrain" / "base.h5"),
           "--deformed-terrain", str(study / "terrain" / f"{terrain}.h5"), "--groups", str(out / "B.csv")]
    return {
        "low-res target simulation": [*cli, "simulate", *common, "--terrain", str(study / "terrain" / f"{terrain}.h5"),
                                      "--resolution", "low", "--seed", str(seeds["target"]),
                                      "--out", str(out / "low.h5"), "--diagnostics", str(out / "low.json")],
        "method B (deform-pca)": [*pca, "--out", str(out / "B.h5"), "--diagnostics", str(out / "B.json")],
        "method B+ (deform-pca --correct)": [*pca, "--out", str(out / "B+.h5"), "--diagnostics", str(out / "B+.json"),
                                             "--correct"],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--study", default="quick", help="study name: results/<study> and workflows/config/<study>.yaml")
    parser.add_argument("--terrain", default="bend")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    sys.path.insert(0, str(ROOT))
    from riverstudy.config import load_config

    study = ROOT / "results" / args.study
    config_path = ROOT / "workflows" / "config" / f"{args.study}.yaml"
    seeds = load_config(config_path)["simulation"]["seeds"]
    times: dict[str, list[float]] = {}
    own: list[float] = []  # the correction's own timer (setup + frames) in B+'s diagnostics
    with tempfile.TemporaryDirectory() as folder:
        runs = commands(study, config_path, args.terrain, seeds, args.threads, Path(folder))
        for repeat in range(args.repeats):
            for name, argv in runs.items():
                start = time.perf_counter()
                subprocess.run(argv, check=True, cwd=ROOT, capture_output=True)
                times.setdefault(name, []).append(time.perf_counter() - start)
            own.append(json.loads((Path(folder) / "B+.json").read_text())["timings"]["correct_s"])
            print(f"repeat {repeat + 1}/{args.repeats}: " + ", ".join(f"{t[-1]:.2f}" for t in times.values()),
                  flush=True)
    median = {name: statistics.median(values) for name, values in times.items()}
    names = list(median)
    simulation, plain, corrected = median.values()
    method_b = simulation + plain
    cost = corrected - plain
    print(f"\n{args.study}/{args.terrain}, {args.threads} threads, median of {args.repeats} runs each (in turn):")
    for name, value in median.items():
        print(f"  {name:34s} {value:6.2f} s   (runs: {', '.join(f'{t:.2f}' for t in times[name])})")
    print(f"  {'method B total (simulation + fit)':34s} {method_b:6.2f} s")
    print(f"  {'correction (B+ - B)':34s} {cost:6.2f} s = {100 * cost / method_b:.0f} % of method B (goal: <= 20 %)")
    # B and B+ of one repeat ran back to back: their difference cancels slow drifts of the machine.
    paired = statistics.median(c - p for p, c in zip(times[names[1]], times[names[2]]))
    print(f"  {'median of the repeats (B+ - B)':34s} {paired:6.2f} s = {100 * paired / method_b:.0f} %")
    timer = statistics.median(own)
    print(f"  {'the correction by its own timer':34s} {timer:6.2f} s = {100 * timer / method_b:.0f} %   "
          "(setup + frames; the rest of B+ - B is start-up: imports, cached kernels)")


if __name__ == "__main__":
    main()
