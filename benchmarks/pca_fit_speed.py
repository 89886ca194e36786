"""Method B throughput: streamed statistics and blended application, per high-res frame.

    PYTHONPATH=. python benchmarks/pca_fit_speed.py [--particles 200000] [--frames 5] [--threads 2]

Prints seconds per frame for (1) fine-bin accumulation, (2) the Numba blend kernel and
(3) the same blend written as vectorised NumPy (gathered 4x4 matrices), and checks that the
two blends agree.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from riverstudy.deform.pca.method import BinnedSums, FitOptions, blend_transform, blend_weights, fit_transforms
from riverstudy.stage import set_threads


def numpy_blend(points, q, nodes, matrices):
    lower, weight = blend_weights(q, nodes)
    blended = (1 - weight)[:, None, None] * matrices[lower] + weight[:, None, None] * matrices[lower + 1]
    return np.einsum("nij,nj->ni", blended[:, :3, :3], points) + blended[:, :3, 3]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--particles", type=int, default=200_000)
    parser.add_argument("--frames", type=int, default=5)
    parser.add_argument("--groups", type=int, default=16)
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    set_threads(args.threads)
    rng = np.random.default_rng(0)
    x = rng.uniform(0.0, 3.0, args.particles)
    points = np.column_stack([x, 0.2 * np.sin(x) + rng.normal(0, 0.1, len(x)), rng.normal(0, 0.03, len(x))])
    q = np.linalg.norm(points, axis=1)

    def accumulate(scale):
        sums = BinnedSums(0.00125, np.zeros(3))
        for _ in range(args.frames):
            sums.add(points * scale, q * scale)
        return sums.groups(args.groups, "equal_width")

    start = time.perf_counter()
    ref = accumulate(1.0)
    accumulate_s = (time.perf_counter() - start) / args.frames
    fit = fit_transforms(ref, accumulate(1.1), FitOptions(min_std=1e-4))
    blend_transform(points[:10], q[:10], fit.node_coordinate, fit.node_matrices)  # compile
    start = time.perf_counter()
    for _ in range(args.frames):
        moved, _ = blend_transform(points, q, fit.node_coordinate, fit.node_matrices, points)
    numba_s = (time.perf_counter() - start) / args.frames
    start = time.perf_counter()
    for _ in range(args.frames):
        reference = numpy_blend(points, q, fit.node_coordinate, fit.node_matrices)
    numpy_s = (time.perf_counter() - start) / args.frames
    assert np.abs(moved - reference).max() < 1e-9
    print(f"{args.particles} particles, {args.groups} groups, {args.threads} threads, per frame:")
    print(f"  accumulate statistics  {accumulate_s:8.4f} s")
    print(f"  blend (Numba)          {numba_s:8.4f} s  (positions + velocities)")
    print(f"  blend (NumPy)          {numpy_s:8.4f} s  (positions only)")


if __name__ == "__main__":
    main()
