"""What every stage pays before its work: interpreter, imports, Numba cache loading, terrain, files.

Runs each stage's own command (as its Snakemake rule does) on a finished small study (default: the
tiny study, made here first if it is missing) and splits its wall time:

- interpreter: ``python -c pass``;
- imports + parser: ``riverstudy <stage> --help`` minus the interpreter (what the stage imports and
  the command line it builds before reading anything);
- run: the stage's whole command on the small study's inputs (a fresh process, outputs rewritten in
  a scratch copy of the study), so ``run − imports − interpreter`` is its work on tiny data plus what
  it pays at run time; in a profiled run of the same command (cProfile, in process) the cumulative
  time of: imports done at run time, Numba dispatch (first calls: cache loading, or compiling),
  of which cache loading, terrain (loading and boundary sampling), HDF5 files opened, config
  loading (schema validation).

Repeats are interleaved (stage 1, 2, ..., then again) and medians with min-max reported; the
machine is shared, so the load average before and after is printed with the CPU model. ``--code``
names package trees to compare side by side in one run (e.g. a checkout of the commit before a
change and this one): every measurement alternates between them.

    python benchmarks/stage_fixed_cost.py [--config workflows/config/tiny.yaml] [--repeats 3] \
        [--code before=/tmp/before after=.] [--workdir DIR --variant @high_radius=0.00375]
"""

from __future__ import annotations

import argparse
import os
import platform
import pstats
import re
import shlex
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

# (stage, rule, target relative to results/<study>) — the stages a study runs most, and the report's
STAGES = [
    ("terrain", "terrain", "terrain/bend.h5"),
    ("simulate", "simulate", "sim/bend/low-seed{target_seed}.h5"),
    ("deform-field", "deform_field", "deform/bend/A{variant}.h5"),
    ("deform-pca", "deform_pca", "deform/bend/B{variant}.h5"),
    ("metrics", "metrics", "metrics/bend/A{variant}.csv"),
    ("summarize", "summarize", "tables/summary.csv"),
    ("table1", "table1", "tables/table1.csv"),
    ("figure-accuracy", "figure_accuracy", "figures/speed_accuracy.png"),
    ("report", "report", "report/study.html"),
]
# profile categories: (name, pattern of 'file:function' of the functions whose cumulative time counts)
CATEGORIES = [
    ("imports at run time", r"<frozen importlib\._bootstrap>:_find_and_load$"),
    ("numba dispatch", r"numba/core/dispatcher\.py:_compile_for_args$"),
    ("  of which cache load", r"numba/core/caching\.py:load_overload$"),
    ("terrain", r"riverstudy/terrain/generate\.py:load_terrain$|riverstudy/sph/boundary\.py:(terrain_boundary|river_walls)$"),
    ("HDF5 open", r"h5py/_hl/files\.py:__init__$"),
    ("config", r"riverstudy/config\.py:load_config$"),
]


def wall(command: list[str], env: dict, cwd: Path) -> float:
    started = time.perf_counter()
    result = subprocess.run(command, env=env, cwd=cwd, capture_output=True, text=True)
    elapsed = time.perf_counter() - started
    if result.returncode != 0:
        raise RuntimeError(f"{shlex.join(command)} failed:\n{result.stdout[-2000:]}\n{result.stderr[-2000:]}")
    return elapsed


def snakemake(args: list[str], cwd: Path, env: dict, snakefile: Path = ROOT / "Snakefile") -> str:
    command = [sys.executable, "-m", "snakemake", "--snakefile", str(snakefile), *args]
    result = subprocess.run(command, cwd=cwd, env=env, capture_output=True, text=True)
    if result.returncode != 0:
        raise RuntimeError(f"snakemake {' '.join(args)} failed:\n{result.stdout[-3000:]}\n{result.stderr[-3000:]}")
    return result.stdout + result.stderr


def stage_command(rule: str, target: str, configs: list[str], cwd: Path, env: dict, tree: Path = ROOT) -> list[str]:
    """The shell command Snakemake runs for ``target`` (a dry run with the rule forced), log redirect dropped:
    the rule of ``tree``'s Snakefile (a rule's command changes with the code), this checkout's without one."""
    snakefile = tree / "Snakefile" if (tree / "Snakefile").exists() else ROOT / "Snakefile"
    out = snakemake(["-n", "-p", "--forcerun", rule, "--configfile", *configs, "--", target], cwd, env, snakefile)
    lines = [line.split("riverstudy ", 1)[1] for line in out.splitlines() if line.strip().startswith(
        ("riverstudy ", "Shell command: riverstudy "))]
    lines = [f"riverstudy {line}" for line in lines]
    if not lines:
        raise RuntimeError(f"no riverstudy command for {target} in the dry run:\n{out[-2000:]}")
    return shlex.split(lines[-1].split(" > ", 1)[0])


def profile_categories(profile: Path) -> dict[str, float]:
    stats = pstats.Stats(str(profile)).stats
    sums = {}
    for name, pattern in CATEGORIES:
        regex = re.compile(pattern)
        sums[name] = sum(ct for (file, _, function), (_, _, _, ct, _) in stats.items()
                         if regex.search(f"{file}:{function}"))
    return sums


def load_line() -> str:
    return "load average " + " ".join(f"{x:.2f}" for x in os.getloadavg())


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def spread(values) -> str:
    values = np.asarray(values, dtype=float)
    return f"{np.median(values):6.2f} ({values.min():.2f}-{values.max():.2f})"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", nargs="+", default=[str(ROOT / "workflows" / "config" / "tiny.yaml")],
                        help="the small study's config file(s), merged in order as Snakemake merges them")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--warmup", type=int, default=1,
                        help="unmeasured runs of every command per tree first (a fresh tree compiles its Numba cache)")
    parser.add_argument("--workdir", help="where the small study is (made if missing); default: a scratch folder")
    parser.add_argument("--stages", nargs="*", help="only these stages")
    parser.add_argument("--variant", default="", help="the methods' variant, e.g. '@high_radius=0.00375' (a level "
                        "of the scaling study: its stored sequence, not the base level's)")
    parser.add_argument("--code", nargs="*", default=[f"this={ROOT}"], metavar="NAME=PACKAGE_ROOT",
                        help="package trees (folders holding riverstudy/) to measure side by side")
    args = parser.parse_args(argv)

    import yaml

    from riverstudy.config import validate_config
    from riverstudy.study.model import Study

    def merged(into: dict, extra: dict) -> dict:
        for key, value in extra.items():
            into[key] = merged(into.get(key, {}), value) if isinstance(value, dict) and isinstance(
                into.get(key), dict) else value
        return into

    raw: dict = {}
    for path in args.config:
        raw = merged(raw, yaml.safe_load(Path(path).read_text()))
    config = validate_config(raw, source=" + ".join(args.config))
    study = Study.from_config(config)
    env = dict(os.environ)
    env["PATH"] = str(Path(sys.executable).parent) + os.pathsep + env.get("PATH", "")
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    env.setdefault("NUMBA_NUM_THREADS", "1")
    trees = dict(item.split("=", 1) for item in args.code)
    envs = {name: env | {"PYTHONPATH": str(Path(tree).resolve())} for name, tree in trees.items()}
    workdir = Path(args.workdir or tempfile.mkdtemp(prefix="stage-fixed-cost-"))
    stages = [(s, r, t.format(target_seed=study.target_seed, variant=args.variant)) for s, r, t in STAGES
              if not args.stages or s in args.stages]
    targets = [str(study.results / target) for _, _, target in stages]
    print(f"# {cpu_model()}; {os.cpu_count()} cores; python {platform.python_version()}; "
          f"NUMBA_NUM_THREADS={env['NUMBA_NUM_THREADS']}; {load_line()} (start)")
    if not all((workdir / t).exists() for t in targets):
        print(f"# making the {config['study']['name']} study's inputs in {workdir} ...", flush=True)
        snakemake(["--cores", "2", "--configfile", *args.config, "--", *targets], workdir, env)
    scratch = Path(tempfile.mkdtemp(prefix="stage-fixed-cost-run-"))
    shutil.copytree(workdir / "results", scratch / "results")
    commands = {(code, stage): stage_command(rule, target, args.config, scratch, envs[code], Path(trees[code]))
                for (stage, rule, _), target in zip(stages, targets) for code in envs}

    for _ in range(args.warmup):
        for stage, _, _ in stages:
            for code, run_env in envs.items():
                wall([sys.executable, "-m", "riverstudy.cli", *commands[code, stage][1:]], run_env, scratch)
    interpreter = []
    keys = [(code, stage) for stage, _, _ in stages for code in envs]
    helps = {key: [] for key in keys}
    runs = {key: [] for key in keys}
    categories = {key: {name: [] for name, _ in CATEGORIES} for key in keys}
    for repeat in range(args.repeats):
        interpreter.append(wall([sys.executable, "-c", "pass"], env, scratch))
        for stage, _, _ in stages:
            order = list(envs) if repeat % 2 == 0 else list(reversed(envs))  # neither tree always goes first
            for code in order:
                run_env, command = envs[code], commands[code, stage]
                helps[code, stage].append(wall([sys.executable, "-m", "riverstudy.cli", stage, "--help"], run_env,
                                               scratch))
                runs[code, stage].append(wall([sys.executable, "-m", "riverstudy.cli", *command[1:]], run_env, scratch))
                profile = scratch / f"{stage}.prof"
                wall([sys.executable, "-m", "cProfile", "-o", str(profile), "-m", "riverstudy.cli", *command[1:]],
                     run_env, scratch)
                for name, value in profile_categories(profile).items():
                    categories[code, stage][name].append(value)
    python = float(np.median(interpreter))
    print(f"# interpreter (python -c pass): {spread(interpreter)} s; medians (min-max) of {args.repeats} "
          "interleaved repeats, seconds")
    names = [name for name, _ in CATEGORIES]
    header = ["stage", "code", "imports+parser", "run (total)", *names]
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    for code, stage in keys:
        imports = [h - python for h in helps[code, stage]]
        cells = [stage, code, spread(imports), spread(runs[code, stage]),
                 *(spread(categories[code, stage][n]) for n in names)]
        print("| " + " | ".join(cells) + " |")
    print(f"# {load_line()} (end); profiled categories are cumulative times under cProfile (its overhead "
          "included); 'run (total)' includes the interpreter and imports")
    shutil.rmtree(scratch, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
