"""Time the metrics of one ~10^5-particle frame pair (the issue asks for about a second).

    PYTHONPATH=. python benchmarks/metrics_frame_pair.py [--config workflows/config/quick.yaml] [--threads 2]

Builds a slab of ~10^5 particles (radius --radius) on the config's first deformed terrain and a perturbed copy, writes them as
one-frame sequences, and times ``compare_sequences`` per stage (shape, occupancy, width, the motion
metrics' deposit and sliced Wasserstein distances, density).
"""

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from riverstudy.config import load_config
from riverstudy.io.particles import ParticleSequenceReader, ParticleSequenceWriter
from riverstudy.metrics import distribution, shape, width
from riverstudy.metrics.compare import MetricSettings, compare_sequences
from riverstudy.metrics.synthetic import channel_slab
from riverstudy.stage import set_threads
from riverstudy.terrain.from_config import terrain_from_config


def frame_pair(terrain, radius, target=100_000, seed=0):
    channel_width = 2.0 * float(terrain.halfwidth(np.array([0.0]))[0])
    slab_width, depth = 0.7 * channel_width, 0.06
    s_range = (terrain.emitter.s, terrain.outlet_s)
    truth = channel_slab(terrain, radius, slab_width, depth, s_range)
    truth = truth[np.random.default_rng(seed).permutation(len(truth))[:target]]
    candidate = truth + np.random.default_rng(seed + 1).normal(scale=0.3 * radius, size=truth.shape)
    return candidate, truth


def write(path, positions, radius):
    with ParticleSequenceWriter(path, {}, radius, 30.0) as writer:
        writer.write_frame(1.0, positions, np.zeros_like(positions), np.full(len(positions), 1000.0),
                           np.arange(len(positions)))


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--config", default="workflows/config/quick.yaml")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--no-density", action="store_true")
    parser.add_argument("--radius", type=float, default=0.004,
                        help="particle radius of the synthetic frames (small enough for ~10^5 particles)")
    args = parser.parse_args()
    set_threads(args.threads)
    config = load_config(args.config)
    terrain = terrain_from_config(config, next(iter(config["deformations"])))
    radius = args.radius
    candidate, truth = frame_pair(terrain, radius)
    print(f"{len(candidate)} vs {len(truth)} particles, r = {radius} m")
    settings = MetricSettings.from_config(config, workers=args.threads)
    density = None
    if not args.no_density:
        from riverstudy.metrics.density import CandidateDensity

        density = CandidateDensity.from_config(terrain, radius, config)

    # per-stage timings (second call: Numba compiled, caches warm)
    support = shape.occupancy_support_radius([radius], settings.voxel_size, settings.occupancy_support_voxels)
    bounds = terrain.bounds()
    grid = shape.VoxelGrid.spanning(bounds[0], bounds[1], settings.voxel_size, support + settings.voxel_size)
    channel = width.ChannelCoordinates(terrain)
    edges = width.s_bin_edges(terrain, settings.s_bins)
    stages = {
        "shape distances": lambda: shape.shape_distances(candidate, truth, 95.0, args.threads),
        "occupancy (2 sets)": lambda: [shape.volume_fraction(grid, p, radius, support) for p in (candidate, truth)],
        "channel coords + width (2 sets)": lambda: [
            width.width_profile(*channel(p), radius, edges, settings.width_percentiles, 20) for p in (candidate, truth)],
    }
    velocities = {id(p): np.random.default_rng(2).normal(size=p.shape) for p in (candidate, truth)}
    stages["occupancy + momentum (2 sets)"] = lambda: [
        shape.volume_and_momentum(grid, p, velocities[id(p)], radius, support) for p in (candidate, truth)]
    sw = settings.motion.wasserstein
    stages["sliced Wasserstein, positions"] = lambda: sw.distance(candidate, truth)
    stages["sliced Wasserstein, phase space"] = lambda: sw.distance(
        distribution.phase_space(candidate, velocities[id(candidate)], settings.motion.velocity_time),
        distribution.phase_space(truth, velocities[id(truth)], settings.motion.velocity_time))
    if density is not None:
        stages["density (candidate)"] = lambda: density(candidate)
    for name, stage in stages.items():
        stage()
        start = time.perf_counter()
        stage()
        print(f"  {name:34s} {time.perf_counter() - start:6.3f} s")

    with tempfile.TemporaryDirectory() as folder:
        paths = [Path(folder) / "candidate.h5", Path(folder) / "truth.h5"]
        write(paths[0], candidate, radius)
        write(paths[1], truth, radius)
        for attempt in ("first (compiles)", "second"):
            with ParticleSequenceReader(paths[0]) as c, ParticleSequenceReader(paths[1]) as t:
                start = time.perf_counter()
                compare_sequences(c, t, terrain, settings, "bench", "bench", density=density)
                print(f"compare_sequences, one frame pair, {attempt}: {time.perf_counter() - start:.3f} s")


if __name__ == "__main__":
    main()
