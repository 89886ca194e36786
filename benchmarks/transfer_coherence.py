"""Method C's accuracy and cost side by side, per setting of its transport and coherence knobs, on a
stored reference, low-res target and ground truth (e.g. a study's ``sim/base/high-seed1.h5``,
``sim/<deformation>/low-seed1.h5``, ``sim/<deformation>/high-seed1.h5`` and the noise floor's
comparison ``metrics/<deformation>/floor.csv``).

Cost: the whole sequence layer (``transfer_sequence``, frames carried but not written), settings
interleaved in every repeat; median and range of the wall time and of its transport part. Accuracy:
each setting once through the stage (``riverstudy deform-transfer --set ...``) and the metrics stage
(``riverstudy metrics``) against the ground truth, as floor multiples of the noise floor's comparison
(the summary stage's own ``summarize`` of the two tables, so the numbers are the study's
``summary.csv`` columns) and the RMS acceleration ratio to the truth's.

    PYTHONPATH=. NUMBA_NUM_THREADS=1 OMP_NUM_THREADS=1 python benchmarks/transfer_coherence.py \\
        --config CONFIG --reference REF.h5 --target LOW.h5 --truth TRUTH.h5 --terrain TERRAIN.h5 \\
        --floor FLOOR.csv --setting main plan_stride=6,time_sigma=0,path_sigma=0 --setting ... [--repeats 3]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

from riverstudy.cli import main as riverstudy
from riverstudy.config import load_config
from riverstudy.deform.transfer.method import TransferSettings
from riverstudy.deform.transfer.sequence import transfer_sequence
from riverstudy.io.particles import ParticleSequenceReader
from riverstudy.metrics.summary import summarize

from machine import load_average, machine_line  # benchmarks/ is the script's own directory

# (summary column, table heading, decimals)
MULTIPLES = [("flicker_acceleration_error_x_floor", "flicker x floor", 1), ("chamfer_x_floor", "Chamfer x floor", 2),
             ("width_ratio_mad_x_floor", "width x floor", 2), ("volume_deficit_max_x_floor", "deficit x floor", 1),
             ("volume_profile_error_x_floor", "profile x floor", 2),
             ("iou_time_averaged_error_x_floor", "IoU (time-averaged) x floor", 2)]


class Discard:
    def write(self, frame) -> None:
        pass


def parse_setting(text: list[str]) -> tuple[str, dict[str, str]]:
    name, keys = text
    return name, dict(item.split("=", 1) for item in keys.split(",") if item)


def accuracy(args, name: str, keys: dict[str, str], work: Path) -> dict:
    """The setting's floor multiples through the two stages, as the study computes them."""
    sets = [argument for key, value in keys.items() for argument in ("--set", f"method_c.{key}={value}")]
    out, diagnostics, table = work / f"{name}.h5", work / f"{name}.json", work / f"{name}.csv"
    common = ["--config", args.config, "--threads", "1"]
    floor = pd.read_csv(args.floor, comment="#")
    terrain = str(floor["terrain"].dropna().iloc[0])  # the label's terrain must be the floor's to be compared
    if riverstudy(["deform-transfer", *common, *sets, "--reference", args.reference, "--target", args.target,
                   "--out", str(out), "--diagnostics", str(diagnostics)]) != 0:
        raise RuntimeError(f"deform-transfer failed for {name}")
    if riverstudy(["metrics", *common, "--candidate", str(out), "--truth", args.truth, "--terrain", args.terrain,
                   "--label", f"{terrain}/{name}", "--terrain-name", terrain, "--method-diagnostics", str(diagnostics),
                   "--out", str(table), "--profile", str(work / f"{name}_profile.csv")]) != 0:
        raise RuntimeError(f"metrics failed for {name}")
    summary = summarize([pd.read_csv(table, comment="#")], [floor], breakdown_multiple=4.0)
    row = summary[~summary["is_noise_floor"]].iloc[0]
    out.unlink()
    return {"acceleration_ratio": row["flicker_acceleration_ratio"]} | {column: row[column] for column, _, _ in MULTIPLES}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    for name in ("config", "reference", "target", "truth", "terrain", "floor"):
        parser.add_argument(f"--{name}", required=True)
    parser.add_argument("--setting", nargs=2, action="append", required=True, metavar=("NAME", "KEY=VALUE,..."),
                        help="a named setting: method_c keys over the config's")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    settings = dict(parse_setting(s) for s in args.setting)
    config = load_config(args.config)
    base = TransferSettings.from_config(config["method_c"], config["method_a"])
    fields = {f.name: f.type for f in dataclasses.fields(TransferSettings)}

    def typed(keys: dict[str, str]) -> TransferSettings:
        cast = {"int": int, "float": float, "str": str}
        return dataclasses.replace(base, **{k: cast[fields[k].split(" ")[0]](v) for k, v in keys.items()})

    print(f"{machine_line()}; NUMBA_NUM_THREADS={os.environ.get('NUMBA_NUM_THREADS', '(unset)')}; "
          f"load average {load_average()} (start)", flush=True)
    seconds = {name: [] for name in settings}
    cpu = {name: [] for name in settings}  # this process's CPU time: less disturbed by other jobs on a shared machine
    transport = {name: [] for name in settings}
    plans: dict[str, int] = {}
    bins: dict[str, float] = {}  # median reference bins per plan
    with ParticleSequenceReader(args.reference) as reference, ParticleSequenceReader(args.target) as target:
        transfer_sequence(reference, target, Discard(), typed(next(iter(settings.values()))))  # warm-up (JIT)
        for _ in range(args.repeats):  # interleaved: each repeat runs every setting once
            for name, keys in settings.items():
                start, start_cpu = time.perf_counter(), time.process_time()
                run = transfer_sequence(reference, target, Discard(), typed(keys))
                seconds[name].append(time.perf_counter() - start)
                cpu[name].append(time.process_time() - start_cpu)
                transport[name].append(run.timings["transport_s"])
                plans[name] = sum("bins" in frame for frame in run.frames)
                bins[name] = float(np.median([frame["bins"][0] for frame in run.frames if "bins" in frame]))
        frames = len(reference)
    load_after = load_average()
    with tempfile.TemporaryDirectory(prefix="transfer_coherence-") as work:
        accuracies = {name: accuracy(args, name, keys, Path(work)) for name, keys in settings.items()}
    print(f"\n{frames} frames; {args.repeats} interleaved repeats; load average {load_after} (end of the timed runs)\n")
    print("| setting | method_c keys | plans | bins per plan | sequence median [min, max] s | CPU median [min, max] s "
          "| transport median [min, max] s | acceleration ratio | " + " | ".join(head for _, head, _ in MULTIPLES) + " |")
    print("| --- | --- | ---: | ---: | --- | --- | --- | ---: |" + " ---: |" * len(MULTIPLES))
    for name, keys in settings.items():
        t, c, p, a = np.array(seconds[name]), np.array(cpu[name]), np.array(transport[name]), accuracies[name]
        print(f"| {name} | {', '.join(f'{k}={v}' for k, v in keys.items()) or '(config)'} | {plans[name]} "
              f"| {bins[name]:.0f} | {spread(t)} | {spread(c)} | {spread(p)} | {a['acceleration_ratio']:.3f} | "
              + " | ".join(f"{a[column]:.{decimals}f}" for column, _, decimals in MULTIPLES) + " |")


def spread(values: np.ndarray) -> str:
    return f"{np.median(values):.2f} [{values.min():.2f}, {values.max():.2f}]"


if __name__ == "__main__":
    main()
