"""Why method C's water is narrower than its target's, and what iterating the transport does to it.

Method C moves each reference bin by the barycentre of where the transport plan sends its water.
Where the plan splits a bin's water between several target bins, that mean lies inside the spread
of the target bins (a conditional mean is narrower than what it averages), so the carried water is
narrower than the target's at its edges, where the wetted width is measured. This script carries
single frames of a finished study's reference onto its target with ``riverstudy.deform.transfer``'s
``transfer`` (the study's ``method_c`` settings, no smoothing in time), then carries the result onto
the same target again, ``--iterations`` times in all, and prints per frame and pass the carried
water's width against the target's (median over s-bins), the width error against the ground truth
(mean |ratio - 1| over s-bins, the metric of the study's width rows) and the Chamfer distance,
beside the target's own, with each pass's time.

    python benchmarks/transfer_width.py --results results/scaling --deformation bend --frames 12 30 60 --iterations 4
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.machine import load_average, machine_line  # noqa: E402
from riverstudy.config import load_config  # noqa: E402
from riverstudy.deform.transfer.method import TransferSettings, transfer  # noqa: E402
from riverstudy.io.particles import ParticleSequenceReader  # noqa: E402
from riverstudy.metrics import width  # noqa: E402
from riverstudy.metrics.shape import shape_distances  # noqa: E402
from riverstudy.terrain.generate import load_terrain  # noqa: E402


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--results", default="results/scaling", help="a finished study's results folder")
    parser.add_argument("--config", help="its effective config (default: the newest in <results>/configs)")
    parser.add_argument("--deformation", default="bend")
    parser.add_argument("--frames", type=int, nargs="+", default=[12, 30, 60])
    parser.add_argument("--iterations", type=int, default=4)
    args = parser.parse_args(argv)
    results = Path(args.results)
    config_path = Path(args.config) if args.config else max((results / "configs").glob("*.yaml"),
                                                            key=lambda p: p.stat().st_mtime)
    config = load_config(config_path)
    metrics = config["metrics"]
    settings = TransferSettings.from_config(config["method_c"], config["method_a"])
    terrain = load_terrain(results / "terrain" / f"{args.deformation}.h5")
    channel = width.ChannelCoordinates(terrain)
    edges = width.s_bin_edges(terrain, metrics["s_bins"])

    def profile(positions, radius):
        s, n, height = channel(positions)
        return width.width_profile(s, n, height, radius, edges, metrics["width_percentiles"],
                                   metrics["width_min_particles"]).width

    print(f"# {machine_line()}; load average {load_average()} (start)")
    print(f"# {results}, config {config_path.name}, deformation {args.deformation}; one frame at a time, no smoothing in time")
    seed = config["simulation"]["seeds"]
    with ParticleSequenceReader(results / "sim" / "base" / f"high-seed{seed['reference']}.h5") as reference, \
            ParticleSequenceReader(results / "sim" / args.deformation / f"low-seed{seed['target']}.h5") as target, \
            ParticleSequenceReader(results / "sim" / args.deformation / f"high-seed{seed['ground_truth'][0]}.h5") as truth:
        print(f"# particle radius: reference {reference.particle_radius:g} m, target {target.particle_radius:g} m")
        print(f"{'frame':>5s} {'pass':>4s} {'width/target':>12s} {'width err':>9s} {'target':>7s} "
              f"{'chamfer mm':>10s} {'target':>7s} {'s':>5s}")
        for index in args.frames:
            ref, tgt, tru = reference.frame(index), target.frame(index), truth.frame(index)
            target_width, truth_width = profile(tgt.positions, target.particle_radius), profile(tru.positions, truth.particle_radius)
            target_chamfer = shape_distances(tgt.positions, tru.positions, metrics["hausdorff_percentile"]).chamfer
            positions, velocities = ref.positions, ref.velocities
            for step in range(1, args.iterations + 1):
                started = time.perf_counter()
                carried, _, _ = transfer(positions, velocities, reference.particle_radius, tgt.positions,
                                         tgt.velocities, target.particle_radius, settings)
                seconds = time.perf_counter() - started
                positions, velocities = carried.positions, carried.velocities
                carried_width = profile(positions, reference.particle_radius)
                ok = np.isfinite(carried_width) & np.isfinite(target_width) & np.isfinite(truth_width)
                chamfer = shape_distances(positions, tru.positions, metrics["hausdorff_percentile"]).chamfer
                print(f"{index:5d} {step:4d} {np.median(carried_width[ok] / target_width[ok]):12.3f} "
                      f"{np.mean(np.abs(carried_width[ok] / truth_width[ok] - 1)):9.4f} "
                      f"{np.mean(np.abs(target_width[ok] / truth_width[ok] - 1)):7.4f} "
                      f"{1000 * chamfer:10.2f} {1000 * target_chamfer:7.2f} {seconds:5.2f}")
    print(f"# load average {load_average()} (end)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
