"""Method C's cost against ``method_c.plan_stride``: the whole sequence layer on a stored reference and
target pair, strides side by side, interleaved repeats, medians and ranges.

    PYTHONPATH=. python benchmarks/transfer_stride.py --config CONFIG --reference REF.h5 --target LOW.h5 \\
        [--strides 1 3] [--repeats 3]

(e.g. a study's ``results/<study>/configs/<digest>.yaml``, ``sim/base/high-seed1.h5`` and
``sim/<deformation>/low-seed1.h5``). Frames are carried but not written.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import time

import numpy as np

from riverstudy.config import load_config
from riverstudy.deform.transfer.method import TransferSettings
from riverstudy.deform.transfer.sequence import transfer_sequence
from riverstudy.io.particles import ParticleSequenceReader
from riverstudy.io.provenance import cpu_model


class Discard:
    def write(self, frame) -> None:
        pass


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", required=True)
    parser.add_argument("--reference", required=True)
    parser.add_argument("--target", required=True)
    parser.add_argument("--strides", type=int, nargs="+", default=[1, 3])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    config = load_config(args.config)
    base = TransferSettings.from_config(config["method_c"], config["method_a"])
    print(f"CPU: {cpu_model()}; cores: {os.cpu_count()}; load average before: {os.getloadavg()}")
    seconds: dict[int, list[float]] = {stride: [] for stride in args.strides}
    plans: dict[int, int] = {}
    with ParticleSequenceReader(args.reference) as reference, ParticleSequenceReader(args.target) as target:
        transfer_sequence(reference, target, Discard(), dataclasses.replace(base, plan_stride=max(args.strides)))
        for _ in range(args.repeats):  # interleaved: each repeat runs every stride once
            for stride in args.strides:
                start = time.perf_counter()
                run = transfer_sequence(reference, target, Discard(), dataclasses.replace(base, plan_stride=stride))
                seconds[stride].append(time.perf_counter() - start)
                plans[stride] = sum("bins" in frame for frame in run.frames)
        frames = len(reference)
    for stride in args.strides:
        t = np.array(seconds[stride])
        print(f"plan_stride {stride}: {plans[stride]} plans for {frames} frames, sequence {np.median(t):.2f} s "
              f"[{t.min():.2f}, {t.max():.2f}]")
    print(f"load average after: {os.getloadavg()}")


if __name__ == "__main__":
    main()
