"""Does a shorter reach give the same answers? Two finished scaling studies side by side.

Issue 17 asks to model no more river than the scene needs: if a shorter reach around the new bend
gives the same answers for less, use it and show it does. This script reads two finished studies
that differ only in ``terrain.length`` (or any other setting) and prints, per level, what each
answers and costs:

- the re-simulation's particle count and wall time (the cost a shorter reach cuts);
- every label's error as a multiple of its level's noise floor (Chamfer, width, 1 - IoU) and its
  speed-up over the high-res re-simulation;
- the verdicts the report draws from them: per level and metric, the labels that beat the low-res
  simulation as it is, the speed-accuracy Pareto front (speed-up against error multiple), and the
  rank correlation (Spearman) of the labels' errors between the two studies;
- the ground truth's convergence (each level's truth against the finest, in floor multiples);
- the whole run's job time (the sum of Snakemake's benchmark files).

    python benchmarks/reach_compare.py --study 3.0m=results/reach30 --study 2.2m=results/reach22
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.stats import spearmanr

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.machine import machine_line  # noqa: E402
from riverstudy.metrics.pareto import pareto_front  # noqa: E402

METRICS = {"chamfer": "chamfer_x_floor", "width": "width_ratio_mad_x_floor", "1-IoU": "iou_time_averaged_error_x_floor"}
BASELINE = "low-res"


def read(folder: Path, name: str) -> pd.DataFrame:
    return pd.read_csv(folder / "tables" / name, comment="#")


def job_time(folder: Path) -> tuple[int, float]:
    """(jobs, summed wall seconds) over the study's Snakemake benchmark files."""
    walls = [pd.read_csv(path, sep="\t")["s"].iloc[-1] for path in (folder / "benchmarks").rglob("*.tsv")]
    return len(walls), float(np.sum(walls))


def verdicts(level: pd.DataFrame, column: str) -> tuple[set, set]:
    """The labels that beat the low-res baseline on ``column``, and the Pareto front of speed-up and error."""
    valid = level.dropna(subset=[column, "speedup"])
    baseline = valid.loc[valid.method == BASELINE, column]
    beats = set(valid.loc[valid[column] < baseline.min(), "method"]) if len(baseline) else set()
    front = pareto_front(1.0 / valid["speedup"].to_numpy(), valid[column].to_numpy())
    return beats, set(valid.iloc[front]["method"])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--study", action="append", required=True, metavar="NAME=RESULTS",
                        help="a finished study's results folder (twice: the two to compare)")
    args = parser.parse_args(argv)
    studies = dict(item.split("=", 1) for item in args.study)
    if len(studies) != 2:
        parser.error("--study: give exactly two, NAME=RESULTS each")
    (first, first_dir), (second, second_dir) = [(name, Path(path)) for name, path in studies.items()]
    print(f"# {machine_line()}")
    scaling = {name: read(Path(path), "scaling.csv") for name, path in studies.items()}
    convergence = {name: read(Path(path), "convergence.csv") for name, path in studies.items()}

    for name, path in studies.items():
        jobs, seconds = job_time(Path(path))
        print(f"{name}: {jobs} jobs, {seconds:.0f} s of job time (Snakemake benchmark files, {path})")

    merged = scaling[first].merge(scaling[second], on=["high_radius", "method"], suffixes=(f" {first}", f" {second}"))
    print("\nper level: the high-res re-simulation")
    truth = merged.drop_duplicates("high_radius")
    for _, row in truth.iterrows():
        print(f"  {row.high_radius * 1000:g} mm: particles {row[f'particles {first}']} / {row[f'particles {second}']}"
              f" ({row[f'particles {second}'] / row[f'particles {first}']:.2f}x), wall {row[f'truth_wall_time_s {first}']:.1f}"
              f" / {row[f'truth_wall_time_s {second}']:.1f} s "
              f"({row[f'truth_wall_time_s {second}'] / row[f'truth_wall_time_s {first}']:.2f}x)")

    columns = ["speedup", *METRICS.values()]
    for level, rows in merged.groupby("high_radius", sort=False):
        print(f"\nlevel {level * 1000:g} mm ({first} / {second}): speed-up, errors in floor multiples")
        print(f"  {'label':12s} " + " ".join(f"{key:>17s}" for key in ["speed-up", *METRICS]))
        for _, row in rows.iterrows():
            cells = [f"{row[f'{c} {first}']:8.2f}/{row[f'{c} {second}']:<8.2f}" for c in columns]
            print(f"  {row.method:12s} " + " ".join(cells))
        for key, column in METRICS.items():
            answers = [verdicts(scaling[name][scaling[name].high_radius == level], column) for name in (first, second)]
            both = rows.dropna(subset=[f"{column} {first}", f"{column} {second}"])
            rho = spearmanr(both[f"{column} {first}"], both[f"{column} {second}"]).statistic if len(both) > 2 else np.nan
            same = ("same" if answers[0][0] == answers[1][0] else "DIFFERENT",
                    "same" if answers[0][1] == answers[1][1] else "DIFFERENT")
            print(f"  {key:7s} rank correlation {rho:5.2f}; beat {BASELINE}: {same[0]} "
                  f"({sorted(answers[0][0])} / {sorted(answers[1][0])}); Pareto front: {same[1]} "
                  f"({sorted(answers[0][1])} / {sorted(answers[1][1])})")

    print("\nthe ground truth against the finest level's, in multiples of the level's floor")
    keys = ["truth_chamfer_x_floor", "truth_iou_error_x_floor", "truth_width_x_floor"]
    both = convergence[first].merge(convergence[second], on="high_radius", suffixes=(f" {first}", f" {second}"))
    for _, row in both.iterrows():
        print(f"  {row.high_radius * 1000:g} mm: " + ", ".join(
            f"{key.removeprefix('truth_').removesuffix('_x_floor')} {row[f'{key} {first}']:.2f} / {row[f'{key} {second}']:.2f}"
            for key in keys))
    return 0


if __name__ == "__main__":
    sys.exit(main())
