"""Are two river runs physically equal? Particle counts, density error, flow depth and speed, run by run.

Reads ``riverstudy simulate`` outputs (the particle file and its diagnostics CSV, the CSV
named as the particle file with ``.csv``) of one terrain and prints, per run: frames and
steps, particles at the last frame and the largest per-frame difference in particle count
from the first run given, the mean over the frames of the diagnostics' ``density_error_avg``
(the pressure solve's mean compression, averaged over a frame's steps) and of
``frame_density_error_avg`` (the stored frame's mean compression), pressure iterations per
step, and over the second half of the frames (the flow established): the flow depth (per
0.1 m bin of arc length along the channel, the 95th percentile of the particles' height
above the bed, plus one particle radius; the median over the bins, then the mean over the
frames) and the mean particle speed. Runs of one tree with the same seed should agree
exactly; runs that sum in another order (other code) differ by the chaos of the flow only.

    python benchmarks/river_run_compare.py --terrain base.h5 high-1-solver-baseline.h5 high-1-solver-fast.h5
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pandas as pd

BIN = 0.1  # m of arc length per flow-depth bin


def flow_depth(terrain, positions: np.ndarray, radius: float) -> float:
    s, _ = terrain.to_channel(positions[:, 0], positions[:, 1])
    above = positions[:, 2] - terrain.height(positions[:, 0], positions[:, 1])
    bins = np.floor(s / BIN).astype(int)
    depths = [np.percentile(above[bins == b], 95) for b in np.unique(bins) if np.count_nonzero(bins == b) >= 20]
    return float(np.median(depths)) + radius if depths else float("nan")


def summarise(path: Path, terrain) -> dict:
    from riverstudy.io.particles import ParticleSequenceReader

    table = pd.read_csv(path.with_suffix(".csv"), comment="#")
    with ParticleSequenceReader(path) as reader:
        frames = len(reader)
        radius = reader.particle_radius
        counts = [len(reader.frame(i).positions) for i in range(frames)]
        late = range(frames // 2, frames)
        depths, speeds = [], []
        for i in late:
            frame = reader.frame(i)
            depths.append(flow_depth(terrain, frame.positions, radius))
            speeds.append(float(np.linalg.norm(frame.velocities, axis=1).mean()))
    return {"frames": frames, "steps": int(table["steps"].sum()), "counts": np.array(counts),
            "density_error": float(table["density_error_avg"].iloc[1:].mean()),
            "frame_density_error": float(table["frame_density_error_avg"].mean()),
            "pressure_iterations": float(np.average(table["pressure_iterations"].iloc[1:],
                                                    weights=table["steps"].iloc[1:])),
            "depth": float(np.mean(depths)), "speed": float(np.mean(speeds))}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--terrain", required=True, help="the terrain file the runs simulated")
    parser.add_argument("runs", nargs="+", help="particle files (each with its diagnostics .csv beside it)")
    args = parser.parse_args()
    from riverstudy.terrain.generate import load_terrain

    terrain = load_terrain(args.terrain)
    results = {run: summarise(Path(run), terrain) for run in args.runs}
    first = results[args.runs[0]]["counts"]
    print(f"{'run':<36} {'frames':>6} {'steps':>6} {'particles':>9} {'max |dN|':>8} {'dens.err %':>10} "
          f"{'frame err %':>11} {'p-iter':>6} {'depth mm':>8} {'speed m/s':>9}")
    for run, r in results.items():
        difference = np.abs(r["counts"][:len(first)] - first[:len(r["counts"])]).max()
        print(f"{Path(run).name:<36} {r['frames']:>6} {r['steps']:>6} {r['counts'][-1]:>9} {difference:>8} "
              f"{100 * r['density_error']:>10.4f} {100 * r['frame_density_error']:>11.4f} "
              f"{r['pressure_iterations']:>6.2f} {1000 * r['depth']:>8.2f} {r['speed']:>9.4f}")


if __name__ == "__main__":
    main()
