"""Method C's transport plan: the exact network simplex against entropic Sinkhorn (balanced and
semi-relaxed), on the known-answer cases of tests/unit/test_transfer.py, side by side.

Per case and solver: the wall time of one frame's field (binning, plan, Laplace solve; median and
range over interleaved repeats) and its accuracy:
- ``rigid``: a reach of water (reference r = 0.01 m) against the same water rotated by 4 degrees
  and shifted by (0.06, 0.05, 0.01) m, sampled at r = 0.02 m: median and 90th percentile of
  |carried - moved| in target spacings, and the mean error vector's largest component;
- ``reach``: the target lacks the reach 0.5 < x < 0.7 m: the fraction of the reach's water left in
  its inner part, and the mean move of the water at the river's two ends (x < 0.08 or > 1.12 m).
The rivers are 1.2 m long (``--lengths`` scales them along the flow, so the bins grow with it).

    PYTHONPATH=. python benchmarks/transfer_solvers.py [--repeats 3] [--lengths 1.2 2.4]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import time

import numpy as np

from riverstudy.config import validate_config
from riverstudy.deform.transfer.method import TransferSettings, frame_field, transfer_lattice
from riverstudy.deform.field.method import deform_frame
from riverstudy.io.provenance import cpu_model
from riverstudy.sph.kernels import spacing_of
from riverstudy.sph.scenes import block_lattice

HIGH, LOW = 0.01, 0.02
SOLVERS = {"exact": {"solver": "exact"},
           "entropic balanced": {"solver": "entropic", "mass_relaxation": None},
           "entropic semi-relaxed": {"solver": "entropic", "mass_relaxation": 3.0}}


def cases(length: float) -> dict:
    box = np.array([length, 0.24, 0.08])
    reference = block_lattice(np.zeros(3), box, HIGH)
    low = block_lattice(np.zeros(3), box, LOW)
    centre = reference.mean(axis=0)
    c, s = np.cos(np.radians(4.0)), np.sin(np.radians(4.0))
    rotation = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    def rigid(points):
        return (points - centre) @ rotation.T + centre + [0.06, 0.05, 0.01]

    middle = 0.5 * length
    gap = (middle - 0.1, middle + 0.1)
    return {"rigid": (reference, rigid(low), rigid(reference), gap),
            "reach": (reference, low[(low[:, 0] < gap[0]) | (low[:, 0] > gap[1])], None, gap)}


def measure(case: str, reference, target, expected, gap, settings: TransferSettings) -> tuple[float, dict]:
    lattice = transfer_lattice([reference, target], settings.lengths(LOW))
    start = time.perf_counter()
    field, stats = frame_field(lattice, reference, HIGH, target, LOW, settings)
    seconds = time.perf_counter() - start
    carried = deform_frame(field, lattice, reference, np.zeros_like(reference)).positions
    spacing = spacing_of(LOW)
    result = {"bins": stats["bins"]}
    if case == "rigid":
        error = carried - expected
        distance = np.linalg.norm(error, axis=1) / spacing
        result |= {"median": np.median(distance), "p90": np.percentile(distance, 90),
                   "bias": np.abs(error.mean(axis=0)).max() / spacing}
    else:
        in_reach = (reference[:, 0] > gap[0]) & (reference[:, 0] < gap[1])
        landed = carried[in_reach, 0]
        ends = (reference[:, 0] < 0.08) | (reference[:, 0] > reference[:, 0].max() - 0.08)
        result |= {"left": ((landed > gap[0] + 0.02) & (landed < gap[1] - 0.02)).mean(),
                   "ends": np.linalg.norm(carried[ends] - reference[ends], axis=1).mean() / spacing}
    return seconds, result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--lengths", type=float, nargs="+", default=[1.2, 2.4])
    args = parser.parse_args()
    config = validate_config({"study": {"name": "bench"}, "terrain": {}})
    base = TransferSettings.from_config(config["method_c"], config["method_a"])
    print(f"CPU: {cpu_model()}; cores: {os.cpu_count()}; load average before: {os.getloadavg()}")
    print(f"method_c defaults: cell {base.cell}, map_cells {base.map_cells}, blur {base.blur} cells, "
          f"max_iterations {base.max_iterations}, tolerance {base.tolerance}")
    warm = cases(1.2)["rigid"]
    for changes in SOLVERS.values():  # imports and Numba compilation out of the timings
        measure("rigid", *warm, dataclasses.replace(base, **changes))
    for length in args.lengths:
        for case, data in cases(length).items():
            times: dict[str, list[float]] = {name: [] for name in SOLVERS}
            results: dict[str, dict] = {}
            for _ in range(args.repeats):  # interleaved: each repeat runs every solver once
                for name, changes in SOLVERS.items():
                    seconds, results[name] = measure(case, *data, dataclasses.replace(base, **changes))
                    times[name].append(seconds)
            for name in SOLVERS:
                t = np.array(times[name])
                shown = ", ".join(f"{key} {value:.3g}" if not isinstance(value, list) else f"{key} {value}"
                                  for key, value in results[name].items())
                print(f"length {length} m | {case:5s} | {name:21s} | median {np.median(t):7.3f} s "
                      f"[{t.min():.3f}, {t.max():.3f}] | {shown}")
    print(f"load average after: {os.getloadavg()}")


if __name__ == "__main__":
    main()
