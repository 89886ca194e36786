"""Where one metrics job's CPU time goes, by function, and how much of it is the ground truth's alone.

Runs ``compare_sequences`` in process on a finished study's inputs with ``time.process_time``
around the functions that do the work (no profiler overhead on the rest), then repeats, for the
truth alone, the per-frame work that depends on nothing but the truth: what a cache of the truth's
per-frame quantities could save each of the jobs that compare against it.

    PYTHONPATH=. nice -n 19 python benchmarks/metrics_split.py --root /work/main \\
        --config results/quick/configs/<hash>.yaml --candidate results/quick/deform/bend/A.h5 \\
        --truth results/quick/sim/bend/high-seed1.h5 --terrain results/quick/terrain/bend.h5
"""

from __future__ import annotations

import argparse
import collections
import functools
import logging
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

started = time.process_time()
import numpy as np  # noqa: E402

from machine import load_average, machine_line  # noqa: E402
from threadpoolctl import threadpool_limits  # noqa: E402
from riverstudy.config import load_config  # noqa: E402
from riverstudy.io import particles  # noqa: E402
from riverstudy.metrics import density, distribution, mass, motion, shape, temporal, velocity, width  # noqa: E402
from riverstudy.metrics.compare import MetricSettings, occupancy_grid, compare_sequences  # noqa: E402
from riverstudy.terrain.generate import load_terrain  # noqa: E402

IMPORTS = time.process_time() - started
TIMED = [(particles.ParticleSequenceReader, "frame"), (width.ChannelCoordinates, "__call__"), (width, "width_profile"),
         (shape, "volume_and_momentum"), (shape, "volume_outside"), (shape, "shape_distances"),
         (shape.RunningMean, "add"), (motion.RoleFrame, "occupied_cells"), (velocity, "deposit_velocity_error"),
         (temporal, "occupancy_change"), (temporal, "rms_acceleration"), (temporal.History, "push"),
         (motion.MotionComparison, "_flow_profile"), (distribution.SlicedWasserstein, "distance"),
         (density.CandidateDensity, "__call__"), (mass, "volume_profile")]


def timing(spent: dict, owner, name: str) -> None:
    """Wrap ``owner.name`` so its CPU time adds up in ``spent``."""
    function = getattr(owner, name)
    label = f"{owner.__name__.rsplit('.', 1)[-1]}.{name}"

    @functools.wraps(function)
    def timed(*args, **kwargs):
        start = time.process_time()
        try:
            return function(*args, **kwargs)
        finally:
            spent[label] += time.process_time() - start

    setattr(owner, name, timed)


def truth_only(truth, terrain, settings: MetricSettings, support: float) -> dict[str, float]:
    """CPU time of the truth's own per-frame work over its sequence (a warm-up frame first)."""
    grid = occupancy_grid(terrain, settings, support)
    channel = width.ChannelCoordinates(terrain)
    edges = width.s_bin_edges(terrain, settings.s_bins)
    radius = truth.particle_radius
    spent = collections.defaultdict(float)
    previous, history = None, temporal.History()

    def step(name, work):
        start = time.process_time()
        result = work()
        spent[name] += time.process_time() - start
        return result

    first = truth.frame(0)
    shape.volume_and_momentum(grid, first.positions, first.velocities, radius, support)
    width.width_profile(*channel(first.positions), radius, edges, settings.width_percentiles, settings.width_min_particles)
    for index in range(len(truth)):
        frame = step("read", lambda: truth.frame(index))
        s, n, height = step("channel coordinates", lambda: channel(frame.positions))
        step("width profile", lambda: width.width_profile(s, n, height, radius, edges, settings.width_percentiles,
                                                            settings.width_min_particles))
        fraction, _ = step("deposit", lambda: shape.volume_and_momentum(grid, frame.positions, frame.velocities,
                                                                          radius, support))
        step("occupancy mask", lambda: shape.occupancy(fraction, settings.occupancy_threshold))
        if previous is not None:
            step("occupancy change", lambda: temporal.occupancy_change(fraction, previous))
        previous = step("occupancy change", lambda: np.array(fraction))
        step("acceleration", lambda: history.push(frame.ids, frame.positions))
        if history.full:
            step("acceleration", lambda: temporal.rms_acceleration(history.frames, truth.frame_rate))
        step("flow profile", lambda: velocity.binned_mean(
            s, velocity.flow_velocity(frame.velocities, terrain.centerline_frame(s)[1]), edges,
            settings.width_min_particles))
    return spent


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--root", default=".", help="folder the input paths are relative to")
    for option in ("--config", "--candidate", "--truth", "--terrain"):
        parser.add_argument(option, required=True)
    args = parser.parse_args(argv)
    os.chdir(args.root)
    logging.disable(logging.WARNING)
    print(f"# {machine_line()}; NUMBA_NUM_THREADS={os.environ.get('NUMBA_NUM_THREADS', 'unset')}")
    print(f"# load average {load_average()} (start); CPU seconds (time.process_time)")
    spent = collections.defaultdict(float)
    for owner, name in TIMED:
        timing(spent, owner, name)
    config = load_config(args.config)
    settings = MetricSettings.from_config(config)
    start = time.process_time()
    terrain = load_terrain(args.terrain)
    spent["load_terrain"] += time.process_time() - start
    # as the stage runs it: BLAS on one thread (riverstudy.metrics.cli), Numba's from NUMBA_NUM_THREADS
    with threadpool_limits(limits=1, user_api="blas"), particles.ParticleSequenceReader(args.candidate) as candidate, \
            particles.ParticleSequenceReader(args.truth) as truth:
        start = time.process_time()
        candidate_density = density.CandidateDensity.from_config(terrain, candidate.particle_radius, config)
        spent["density boundary samples"] += time.process_time() - start
        start = time.process_time()
        compare_sequences(candidate, truth, terrain, settings, "split", "split", density=candidate_density)
        total = time.process_time() - start
        job = dict(spent)  # before the truth-only pass below adds to the same timers
        support = shape.occupancy_support_radius([candidate.particle_radius, truth.particle_radius],
                                                 settings.voxel_size, settings.occupancy_support_voxels)
        own = truth_only(truth, terrain, settings, support)
    print(f"imports (this script's, in process) {IMPORTS:.2f}; compare_sequences {total:.2f}, of which:")
    for name, value in sorted(job.items(), key=lambda item: -item[1]):
        print(f"  {name:40s} {value:6.3f}")
    print(f"the truth's own per-frame work over {len(truth)} frames (what a truth cache could save per job):")
    for name, value in sorted(own.items(), key=lambda item: -item[1]):
        print(f"  {name:40s} {value:6.3f}")
    print(f"# load average {load_average()} (end)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
