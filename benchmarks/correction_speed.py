"""Incompressibility correction cost per frame against particle count, on river-like water.

    PYTHONPATH=. python benchmarks/correction_speed.py [--config workflows/config/quick.yaml]
        [--lengths 0.5 1 2 4] [--squeeze 0.85] [--threads 2] [--repeats 3] [--grid-cell 2]

For each channel length, water fills the base terrain's channel (bank to bank, to a level 60 %
of the channel depth, on the rest lattice of spacing 2r at the high resolution), is squeezed
across the stream by ``--squeeze`` (the too-narrow flow the paper reports for method B, about
1/squeeze - 1 compression) and corrected. Prints particles, iterations, density evaluations per particle,
milliseconds per frame (best of ``--repeats``), microseconds per particle and iteration, and the
mean interior compression before and after. ``--grid-cell`` turns on the grid pressure-Poisson
first stage (``correction.grid_cell``) for comparison. One-off setup costs (terrain boundary samples and
floor table, paid once per run, not per frame) are printed first.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from riverstudy.config import load_config
from riverstudy.deform.correction.sequence import FrameCorrector
from riverstudy.sph.kernels import spacing_of
from riverstudy.stage import set_threads
from riverstudy.terrain.from_config import terrain_from_config
from riverstudy.terrain.generate import RiverTerrain


def channel_water(terrain: RiverTerrain, radius: float, level: float, s_range: tuple[float, float]) -> np.ndarray:
    """Rest lattice (spacing 2r) filling the channel between the banks up to ``level`` above the bed."""
    spacing = spacing_of(radius)
    xs = np.arange(*terrain.x_range, spacing) + radius
    ys = np.arange(*terrain.y_range, spacing) + radius
    x, y = (grid.ravel() for grid in np.meshgrid(xs, ys))
    s, n = terrain.to_channel(x, y)
    keep = (s >= s_range[0]) & (s <= s_range[1]) & (np.abs(n) < terrain.halfwidth(s))
    x, y, s = x[keep], y[keep], s[keep]
    ground = terrain.height(x, y) + 1.5 * radius
    layers = np.maximum(np.floor((terrain.bed_height(s) + level - ground) / spacing).astype(int) + 1, 0)
    column = np.repeat(np.arange(len(x)), layers)
    height = np.concatenate([np.arange(count) for count in layers]) * spacing
    return np.column_stack([x[column], y[column], ground[column] + height])


def squeezed(terrain: RiverTerrain, points: np.ndarray, factor: float) -> np.ndarray:
    s, n = terrain.to_channel(points[:, 0], points[:, 1])
    x, y = terrain.from_channel(s, factor * n)
    return np.column_stack([x, y, points[:, 2]])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="workflows/config/quick.yaml")
    parser.add_argument("--lengths", type=float, nargs="+", default=[0.5, 1.0, 2.0],
                        help="channel lengths (m) of water, from s = 0.3")
    parser.add_argument("--squeeze", type=float, default=0.85, help="lateral scale of the water (1 = no compression)")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--grid-cell", type=float, default=None, help="correction.grid_cell (default: the config's)")
    args = parser.parse_args()
    set_threads(args.threads)
    config = load_config(args.config)
    if args.grid_cell is not None:
        config["correction"]["grid_cell"] = args.grid_cell
    terrain = terrain_from_config(config, "base")
    radius = config["simulation"]["resolutions"]["high"]

    start = time.perf_counter()
    corrector = FrameCorrector.for_terrain(config, terrain, radius)
    setup = time.perf_counter() - start
    print(f"{args.config}: r = {radius} m, {args.threads} threads, grid stage cell {config['correction']['grid_cell']} "
          f"spacings; setup (boundary {len(corrector.boundary.positions)} "
          f"samples + floor table) {setup:.2f} s once per run")
    level = 0.6 * config["terrain"]["channel_depth"]
    corrector.correct(squeezed(terrain, channel_water(terrain, radius, level, (0.3, 0.4)), args.squeeze))  # compile
    print(f"{'particles':>9} {'iters':>5} {'evals':>6} {'ms/frame':>9} {'us/(particle*iter)':>19} "
          f"{'compression before':>18} {'after':>8}")
    for length in args.lengths:
        points = squeezed(terrain, channel_water(terrain, radius, level, (0.3, 0.3 + length)), args.squeeze)
        best = np.inf
        for _ in range(args.repeats):
            begin = time.perf_counter()
            result = corrector.correct(points)
            best = min(best, time.perf_counter() - begin)
        history = result.compression_history
        per = best / (len(points) * max(result.iterations, 1)) * 1e6
        print(f"{len(points):9d} {result.iterations:5d} {result.evaluations:6.2f} {best * 1e3:9.1f} {per:19.2f} "
              f"{history[0]:18.4f} {history[-1]:8.5f}")


if __name__ == "__main__":
    main()
