"""Method C with more transport passes (``method_c.passes``): its cost and its errors, on a finished study.

Runs ``riverstudy deform-transfer`` (the command of rule ``deform_transfer``, outputs to a scratch
folder) with each ``--passes`` value, interleaved over ``--repeats`` rounds, each in a fresh
process, then ``riverstudy metrics`` of each result against the study's ground truth, and prints
each variant's median wall time with its spread and its errors (Chamfer, width, 1 - IoU time
averaged, the volume-profile error) beside the study's own C and low-res simulation, each also as
a multiple of the study's noise floor (its ``floor`` comparison: ground truth seed 2 against 1).

    python benchmarks/transfer_passes.py --results results/scaling --config results/scaling/configs/<hash>.yaml \\
        --deformation bend --passes 1 3 --repeats 2
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.stage_fixed_cost import cpu_model, load_line, spread  # noqa: E402
from riverstudy.config import load_config  # noqa: E402
from riverstudy.io.tables import read_table  # noqa: E402
from riverstudy.metrics.columns import COMPARISON_COLUMNS  # noqa: E402
from riverstudy.metrics.summary import label_metrics  # noqa: E402

ERRORS = {"chamfer mm": ("chamfer_m", 1000.0), "width": ("width_ratio_mad", 1.0),
          "1-IoU": ("iou_time_averaged", None), "volume profile": ("volume_profile_error", 1.0)}


def error_values(table: Path) -> dict[str, float]:
    values = label_metrics(read_table(table, COMPARISON_COLUMNS))
    return {name: (1.0 - values[key]) if scale is None else values[key] * scale for name, (key, scale) in ERRORS.items()}


def run(command: list[str]) -> float:
    started = time.perf_counter()
    result = subprocess.run([sys.executable, "-m", "riverstudy.cli", *command], cwd=ROOT, capture_output=True, text=True)
    if result.returncode != 0:
        raise RuntimeError(f"{' '.join(command)} failed:\n{result.stderr[-3000:]}")
    return time.perf_counter() - started


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--results", default="results/scaling")
    parser.add_argument("--config", required=True, help="the study's effective config (<results>/configs/<hash>.yaml)")
    parser.add_argument("--deformation", default="bend")
    parser.add_argument("--passes", type=int, nargs="+", default=[1, 3])
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args(argv)
    results = Path(args.results).resolve()
    config = load_config(args.config)
    seeds = config["simulation"]["seeds"]
    reference = results / "sim" / "base" / f"high-seed{seeds['reference']}.h5"
    target = results / "sim" / args.deformation / f"low-seed{seeds['target']}.h5"
    truth = results / "sim" / args.deformation / f"high-seed{seeds['ground_truth'][0]}.h5"
    terrain = results / "terrain" / f"{args.deformation}.h5"
    scratch = Path(tempfile.mkdtemp(prefix="transfer-passes-"))
    print(f"# CPU: {cpu_model()}; threads {args.threads}; {load_line()} (start)")
    print(f"# {results} ({Path(args.config).name}), {args.deformation}; {args.repeats} interleaved rounds; outputs in {scratch}")
    walls: dict[int, list[float]] = {p: [] for p in args.passes}
    for round_ in range(args.repeats):
        order = args.passes if round_ % 2 == 0 else args.passes[::-1]
        for passes in order:
            out = scratch / f"C-passes{passes}.h5"
            walls[passes].append(run(["deform-transfer", "--config", str(args.config), "--set", f"method_c.passes={passes}",
                                      "--threads", str(args.threads), "--reference", str(reference), "--target", str(target),
                                      "--deformed-terrain", str(terrain), "--out", str(out),
                                      "--diagnostics", str(out.with_suffix(".json"))]))
            print(f"#   round {round_ + 1} passes {passes}: {walls[passes][-1]:7.2f} s  {load_line()}")
    rows = {}
    for passes in args.passes:
        out = scratch / f"C-passes{passes}.h5"
        table = scratch / f"C-passes{passes}-metrics.csv"
        run(["metrics", "--config", str(args.config), "--threads", "1", "--candidate", str(out), "--truth", str(truth),
             "--terrain", str(terrain), "--label", f"{args.deformation}/C", "--out", str(table)])
        rows[f"C, passes {passes}"] = (spread(walls[passes]), error_values(table))
    study = results / "metrics" / args.deformation
    for name, stem in (("study's C", "C"), ("study's low-res", "low")):
        rows[name] = ("", error_values(study / f"{stem}.csv"))
    floor = error_values(study / "floor.csv")
    print("| variant | wall [s] median (min-max) | " + " | ".join(f"{name} (x floor)" for name in ERRORS) + " |")
    print("|---|---|" + "---|" * len(ERRORS))
    for name, (wall, errors) in rows.items():
        cells = [f"{errors[key]:.4g} ({errors[key] / floor[key]:.2f})" for key in ERRORS]
        print(f"| {name} | {wall} | " + " | ".join(cells) + " |")
    print("| floor | | " + " | ".join(f"{floor[key]:.4g}" for key in ERRORS) + " |")
    print(f"# {load_line()} (end)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
