"""Where method C's flicker comes from: the RMS second difference of the carried particles' positions
(times the frame rate squared: the flicker metric's acceleration, before its ratio to the truth's)
split into the reference's own, the map's change in time at a fixed position, and the map's change
along the particle's path at a fixed time, for ways of making each frame's map from the plans.

A plan is solved on every frame once (``frame_field``, the config's method_c); the variants are
made from those fields: ``stride S linear``: the plans of every S-th frame interpolated linearly
(``TimeKernel`` with sigma 0), ``box 3``: then the old centred mean over 3 frames, ``fit sigma``:
the local-linear Gaussian fit in time (``TimeKernel``), ``static``: the mean of all fields.
``amplified``: the reference's own second difference mapped by the map's Jacobian (I + grad d).

    PYTHONPATH=. NUMBA_NUM_THREADS=1 python benchmarks/transfer_flicker_parts.py --config CONFIG \\
        --reference REF.h5 --target LOW.h5 [--fields fields.npz]
"""

from __future__ import annotations

import argparse
import os

import numpy as np

from riverstudy.config import load_config
from riverstudy.deform.field.lattice import Lattice
from riverstudy.deform.field.method import interpolate
from riverstudy.deform.transfer.method import TimeKernel, TransferSettings, frame_field
from riverstudy.deform.transfer.sequence import sequence_lattice
from riverstudy.io.particles import ParticleSequenceReader
from riverstudy.io.provenance import cpu_model
from riverstudy.io.ids import IdIndex, common_rows


def plan_fields(args, settings) -> tuple[np.ndarray, Lattice]:
    """Every frame's own plan's field, stored in ``args.fields`` (reused when it exists)."""
    if args.fields and os.path.exists(args.fields):
        data = np.load(args.fields)
        return data["fields"], Lattice(data["origin"], float(data["spacing"]), tuple(data["shape"]))
    with ParticleSequenceReader(args.reference) as reference, ParticleSequenceReader(args.target) as target:
        lattice = sequence_lattice(reference, target, settings, None)
        fields = np.array([frame_field(lattice, r.positions, reference.particle_radius, t.positions,
                                       target.particle_radius, settings)[0] for r, t in zip(reference, target)])
    if args.fields:
        np.savez(args.fields, fields=fields, origin=lattice.origin, spacing=lattice.spacing, shape=lattice.shape)
    return fields, lattice


def fitted(fields: np.ndarray, stride: int, sigma: float) -> np.ndarray:
    kernel = TimeKernel(len(fields), stride, sigma)
    return np.array([np.tensordot(w, fields[kernel.keys[k]], axes=1) for k, w in map(kernel.weights, range(len(fields)))])


def box(fields: np.ndarray, window: int) -> np.ndarray:
    before, after = (window - 1) // 2, window // 2
    return np.array([fields[max(t - before, 0): t + after + 1].mean(axis=0) for t in range(len(fields))])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", required=True)
    parser.add_argument("--reference", required=True)
    parser.add_argument("--target", required=True)
    parser.add_argument("--fields", help="npz file to store (or reuse) the per-frame plans' fields")
    args = parser.parse_args()
    config = load_config(args.config)
    settings = TransferSettings.from_config(config["method_c"], config["method_a"])
    print(f"CPU: {cpu_model()}; load average: {os.getloadavg()}")
    raw, lattice = plan_fields(args, settings)
    with ParticleSequenceReader(args.reference) as reference:
        frames = [(f.ids, f.positions) for f in reference]
        rate = reference.frame_rate
    indexes = [IdIndex(ids) for ids, _ in frames]
    triples = [(t, common_rows(indexes[t - 1:t + 2])) for t in range(1, len(frames) - 1)]

    def rms(steps: np.ndarray) -> float:
        return float(np.sqrt(np.mean(np.sum(steps * steps, axis=1)))) * rate**2

    def parts(fields: np.ndarray) -> dict[str, float]:
        out = {"total": [], "own": [], "in time": [], "along path": [], "amplified": []}
        for t, rows in triples:
            x = [frames[t - 1 + k][1][rows[k]] for k in range(3)]
            at = [interpolate(fields[t - 1 + k], lattice, x[k]) for k in range(3)]
            y = [x[k] + at[k][0] for k in range(3)]
            own = x[2] - 2 * x[1] + x[0]
            out["total"].append(rms(y[2] - 2 * y[1] + y[0]))
            out["own"].append(rms(own))
            middle = [interpolate(fields[t + k], lattice, x[1])[0] for k in (-1, 0, 1)]
            out["in time"].append(rms(middle[2] - 2 * middle[1] + middle[0]))
            path = [interpolate(fields[t], lattice, x[k])[0] for k in range(3)]
            out["along path"].append(rms(path[2] - 2 * path[1] + path[0]))
            out["amplified"].append(rms(own + np.einsum("pca,pa->pc", at[1][1], own)))
        return {key: float(np.mean(values)) for key, values in out.items()}

    variants = {
        "plan per frame": raw,
        "stride 6 linear + box 3 (before)": box(fitted(raw, 6, 0.0), 3),
        "stride 6 linear": fitted(raw, 6, 0.0),
        "stride 6 fit sigma 3": fitted(raw, 6, 3.0),
        "stride 6 fit sigma 6": fitted(raw, 6, 6.0),
        "static (mean of all plans)": np.repeat(raw.mean(axis=0)[None], len(raw), axis=0),
    }
    print("| maps | total | reference's own | map in time | map along path | own x (I + grad d) |")
    print("| --- | ---: | ---: | ---: | ---: | ---: |")
    for name, fields in variants.items():
        p = parts(fields)
        print(f"| {name} | {p['total']:.2f} | {p['own']:.2f} | {p['in time']:.2f} | {p['along path']:.2f} "
              f"| {p['amplified']:.2f} |", flush=True)


if __name__ == "__main__":
    main()
