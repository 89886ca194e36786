"""What the finest truth's digest saves a comparison with it: `metrics --truth-digest` against measuring the truth.

On a finished scaling study, makes the digest of a deformation's finest truth once (timed), then runs
each `--labels` comparison with the finest truth both ways (`riverstudy metrics --no-density
--no-motion`, as the rule metrics_finest runs it), in fresh processes, interleaved over `--repeats`
rounds. Prints wall and CPU time (user + system of the job) as medians with min-max and the ratio
per round, the CPU model and the load average; then checks that both ways wrote the same tables
(pandas, provenance comment lines ignored, exact equality).

    PYTHONPATH=. python benchmarks/truth_digest.py --results results/scaling \\
        --config workflows/config/scaling.yaml --labels low "A@high_radius=0.005" "truth@high_radius=0.00375"

The candidates are the study's own runs (`sim/` and `deform/`), found by the study model.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from machine import load_average, machine_line  # noqa: E402


def timed(command: list[str]) -> tuple[float, float]:
    """Wall and CPU seconds (user + system) of one command in a fresh process."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    done = subprocess.run(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=dict(os.environ))
    wall = time.perf_counter() - start
    if done.returncode:
        sys.exit(f"{' '.join(command)} failed:\n{done.stderr.decode()[-2000:]}")
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def tables_equal(first: Path, second: Path) -> bool:
    read = lambda path: pd.read_csv(path, comment="#")  # noqa: E731
    try:
        pd.testing.assert_frame_equal(read(first), read(second), check_exact=True)
    except AssertionError:
        return False
    return True


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--results", required=True, type=Path, help="the finished study's results folder")
    parser.add_argument("--config", required=True, help="its config (the study model finds the runs)")
    parser.add_argument("--deformation", default="bend")
    parser.add_argument("--labels", nargs="+", required=True, help="stems compared with the finest truth")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()

    from riverstudy.config import load_config
    from riverstudy.study.model import Study
    from riverstudy.study.names import label_of

    config = load_config(args.config)
    study = Study(config, args.results)
    d = args.deformation
    truth = study.finest_truth(d)
    terrain = study.terrain_file(d)
    print(machine_line())
    print(f"study {args.results}, finest truth {truth}; {args.repeats} interleaved rounds; "
          f"load average {load_average()}")
    with tempfile.TemporaryDirectory(prefix="truth-digest-") as scratch:
        scratch = Path(scratch)
        digest = scratch / "digest.h5"
        wall, cpu = timed([sys.executable, "-m", "riverstudy.cli", "digest-truth", "--config", args.config,
                           "--truth", str(truth), "--terrain", str(terrain), "--out", str(digest),
                           "--candidate-radius", str(study.levels[0])])  # as the rule truth_digest makes it
        print(f"digest-truth: {wall:.1f} s wall, {cpu:.1f} s CPU, {digest.stat().st_size / 1e6:.1f} MB")
        times = {(label, way): [] for label in args.labels for way in ("measured", "digest")}
        for round_index in range(args.repeats):
            for label in args.labels:
                ways = ("measured", "digest") if round_index % 2 == 0 else ("digest", "measured")
                for way in ways:
                    command = [sys.executable, "-m", "riverstudy.cli", "metrics", "--config", args.config,
                               "--threads", "1", "--no-density", "--no-motion",
                               "--candidate", str(study.candidate_run(d, label)), "--truth", str(truth),
                               "--terrain", str(terrain), "--label", label_of(d, label),
                               "--out", str(scratch / f"{label}-{way}.csv")]
                    if way == "digest":
                        command += ["--truth-digest", str(digest)]
                    times[(label, way)].append(timed(command))
            print(f"  round {round_index + 1} done; load average {load_average()}", flush=True)
        print("| comparison | way | wall [s] | CPU [s] | CPU measured / digest (per round) |")
        print("|---|---|---|---|---|")
        total = {"measured": 0.0, "digest": 0.0}
        for label in args.labels:
            for way in ("measured", "digest"):
                walls = [w for w, _ in times[(label, way)]]
                cpus = [c for _, c in times[(label, way)]]
                total[way] += statistics.median(cpus)
                ratio = ""
                if way == "digest":
                    ratios = [m[1] / g[1] for m, g in zip(times[(label, "measured")], times[(label, "digest")])]
                    ratio = f"{statistics.median(ratios):.2f} ({min(ratios):.2f}-{max(ratios):.2f})"
                print(f"| {label} | {way} | {statistics.median(walls):.1f} ({min(walls):.1f}-{max(walls):.1f}) | "
                      f"{statistics.median(cpus):.1f} ({min(cpus):.1f}-{max(cpus):.1f}) | {ratio} |")
        print(f"sum of the median CPU times: measured {total['measured']:.1f} s, digest {total['digest']:.1f} s "
              f"(+ the digest's {cpu:.1f} s once)")
        for label in args.labels:
            same = all(tables_equal(scratch / f"{label}-measured{suffix}.csv", scratch / f"{label}-digest{suffix}.csv")
                       for suffix in ("", "_profile"))
            print(f"{label}: tables the same both ways: {same}")
    print(f"load average at end {load_average()}")


if __name__ == "__main__":
    main()
