"""Whole ``riverstudy metrics`` jobs of a finished study: this code against a baseline revision, side by side.

Each job is the command the study's ``metrics`` rule runs (from a Snakemake dry run), in a fresh
process, outputs redirected to a scratch folder; the study's results are only read (through a
symlink, so nothing is written into them). The two code trees alternate on every job and repeat
(neither always goes first); wall and CPU time (user + system of the job's process) are reported as
medians with min-max, with the CPU model and the load average before and after (the machine is
shared: CPU time moves less with the load than wall time). Then every output table of each tree is
compared with the study's own (pandas, provenance comment lines ignored, exact equality).

    PYTHONPATH=. nice -n 19 python benchmarks/metrics_job.py --root /work/main --baseline main \\
        [--targets results/quick/metrics/bend/A.csv ...] [--repeats 5]

``--baseline`` is a git revision of this repository; its ``riverstudy`` package and workflow are
extracted to a scratch folder (``git archive``) and run from there. Each tree runs the command its
own Snakefile gives the target (rules ``metrics`` and ``metrics_finest``), so a rule that asks for
fewer metrics is measured as it runs; a table with fewer rows than the study's is compared on the
rows it has.
"""

from __future__ import annotations

import argparse
import io
import os
import resource
import shlex
import shutil
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from machine import load_average, machine_line  # noqa: E402
from stage_fixed_cost import snakemake, spread  # noqa: E402

TARGETS = ["results/quick/metrics/bend/A.csv", "results/quick/metrics/bend/B.csv",
           "results/quick/metrics/bend/C.csv", "results/quick/metrics/bendback/low.csv"]


def extract_package(revision: str, into: Path) -> Path:
    """The ``riverstudy`` package and workflow of ``revision`` (git archive: its Snakefile gives its commands), as a
    tree to put on PYTHONPATH."""
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", revision, "riverstudy", "workflows", "Snakefile"],
                             capture_output=True, check=True).stdout
    with tarfile.open(fileobj=io.BytesIO(archive)) as tar:
        tar.extractall(into, filter="data")
    return into


def metrics_commands(targets: list[str], config: str, cwd: Path, env: dict, snakefile: Path) -> dict[str, list[str]]:
    """The ``riverstudy metrics`` command of each target in ``snakefile``'s workflow (a dry run with the
    rules forced), log redirect dropped."""
    out = snakemake(["-n", "-p", "--forcerun", "metrics", "metrics_finest", "--configfile", config, "--", *targets],
                    cwd, env, snakefile)
    commands = {}
    for line in out.splitlines():
        line = line.strip().removeprefix("Shell command: ")
        if line.startswith("riverstudy metrics "):
            command = shlex.split(line.split(" > ", 1)[0])
            commands[command[command.index("--out") + 1]] = command
    missing = [target for target in targets if target not in commands]
    if missing:
        raise RuntimeError(f"no metrics command for {missing} in the dry run:\n{out[-2000:]}")
    return {target: commands[target] for target in targets}


def redirected(command: list[str], folder: Path) -> list[str]:
    """``command`` writing its --out and --profile tables into ``folder``."""
    command = list(command)
    for option in ("--out", "--profile"):
        at = command.index(option) + 1
        command[at] = str(folder / Path(command[at]).name)
    return command


def timed(command: list[str], env: dict, cwd: Path) -> tuple[float, float]:
    """(wall, CPU = user + system) seconds of ``command`` run to its end."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    started = time.perf_counter()
    result = subprocess.run(command, env=env, cwd=cwd, capture_output=True, text=True)
    elapsed = time.perf_counter() - started
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if result.returncode != 0:
        raise RuntimeError(f"{shlex.join(command)} failed:\n{result.stdout[-2000:]}\n{result.stderr[-2000:]}")
    return elapsed, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def table_difference(path: Path, reference: Path) -> str:
    """'identical (rows x columns)', or what differs, of two tables read as the study reads them."""
    import pandas as pd

    table, expected = pd.read_csv(path, comment="#"), pd.read_csv(reference, comment="#")
    subset = ""
    if len(table) < len(expected) and list(table.columns) == list(expected.columns):
        # a lean job (e.g. metrics_finest's --no-motion): the study's rows of the metrics it computes
        keys = [c for c in ("label", "terrain", "frame", "s_bin", "metric", "unit") if c in table.columns]
        kept = set(table["metric"])
        subset = f" on its metrics, {len(set(expected['metric']) - kept)} of the study's left out"
        expected = expected[expected["metric"].isin(kept)]
        table, expected = (t.sort_values(keys).reset_index(drop=True) for t in (table, expected))
    try:
        pd.testing.assert_frame_equal(table, expected, check_exact=True)
    except AssertionError as err:
        return f"DIFFERENT: {str(err).splitlines()[0:6]}"
    return f"identical ({table.shape[0]} x {table.shape[1]}){subset}"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--root", default=str(ROOT), help="the project folder holding the finished study's results/")
    parser.add_argument("--config", default=str(ROOT / "workflows" / "config" / "quick.yaml"))
    parser.add_argument("--targets", nargs="+", default=TARGETS, help="metrics tables of the study (relative to --root)")
    parser.add_argument("--baseline", default="main", help="git revision to measure against")
    parser.add_argument("--revision", help="git revision to measure (default: this working tree as it is)")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)

    scratch = Path(tempfile.mkdtemp(prefix="metrics-job-"))
    (scratch / "results").symlink_to(Path(args.root).resolve() / "results")  # read through, never written
    trees = {"baseline": extract_package(args.baseline, scratch / "baseline"),
             "this": extract_package(args.revision, scratch / "this") if args.revision else ROOT}
    env = dict(os.environ)
    env["PATH"] = str(Path(sys.executable).parent) + os.pathsep + env.get("PATH", "")
    env.setdefault("NUMBA_NUM_THREADS", "1")
    envs = {code: env | {"PYTHONPATH": str(tree)} for code, tree in trees.items()}
    per_tree = {code: metrics_commands(args.targets, args.config, scratch, envs[code], tree / "Snakefile")
                for code, tree in trees.items()}
    commands = per_tree["this"]
    runs = {code: {target: redirected(command, scratch / code) for target, command in per_tree[code].items()}
            for code in trees}
    for code in trees:
        (scratch / code).mkdir(exist_ok=True)  # outputs beside the extracted package
    python = [sys.executable, "-m", "riverstudy.cli"]

    print(f"# {machine_line()}; NUMBA_NUM_THREADS={env['NUMBA_NUM_THREADS']}; nice {os.nice(0)}")
    def commit(revision: str) -> str:
        return subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", revision], capture_output=True,
                              text=True).stdout.strip()

    this = f"{args.revision} ({commit(args.revision)})" if args.revision else f"the working tree {ROOT}"
    print(f"# baseline: {args.baseline} ({commit(args.baseline)}); this: {this}; {args.repeats} interleaved repeats "
          "after one warm-up run each (Numba caches)")
    print(f"# load average {load_average()} (start)", flush=True)
    for target in args.targets:  # warm-up: a fresh tree compiles its Numba cache
        for code in trees:
            timed(python + runs[code][target][1:], envs[code], scratch)
    times = {(code, target): [] for code in trees for target in args.targets}
    for repeat in range(args.repeats):
        for target in args.targets:
            for code in (list(trees) if repeat % 2 == 0 else list(reversed(trees))):
                times[code, target].append(timed(python + runs[code][target][1:], envs[code], scratch))
    print(f"# load average {load_average()} (end)")

    print("| job | code | wall [s] | CPU [s] | CPU baseline / this |")
    print("|---|---|---|---|---|")
    totals = {code: np.zeros((args.repeats, 2)) for code in trees}
    for target in args.targets:
        label = commands[target][commands[target].index("--label") + 1]
        for code in trees:
            measured = np.array(times[code, target])
            totals[code] += measured
            ratio = np.array(times["baseline", target])[:, 1] / np.array(times["this", target])[:, 1]
            cell = spread(ratio) if code == "this" else ""
            print(f"| {label} | {code} | {spread(measured[:, 0])} | {spread(measured[:, 1])} | {cell} |")
    ratio = totals["baseline"][:, 1] / totals["this"][:, 1]
    for code in trees:
        cell = spread(ratio) if code == "this" else ""
        print(f"| all {len(args.targets)} | {code} | {spread(totals[code][:, 0])} | {spread(totals[code][:, 1])} | {cell} |")
    print("# medians (min-max) over the repeats; the ratio is per repeat (interleaved pairs)")

    print("# outputs against the study's own tables (pandas, comment lines ignored, exact):")
    different = 0
    for target in args.targets:
        for table in (target, str(Path(target).with_name(Path(target).stem + "_profile.csv"))):
            for code in trees:
                verdict = table_difference(scratch / code / Path(table).name, Path(args.root) / table)
                different += verdict.startswith("DIFFERENT")
                print(f"#   {table} ({code}): {verdict}")
    shutil.rmtree(scratch, ignore_errors=True)
    return 1 if different else 0


if __name__ == "__main__":
    sys.exit(main())
