"""The whole ``deform-field`` stage on a synthetic stored sequence: field build vs apply time.

Usage: python benchmarks/bench_deform_field_stage.py [--config workflows/config/quick.yaml]
       [--deformation bend] [--frames 63] [--particles 50000]

Writes the terrains and a synthetic reference (water in the channel of the base terrain,
``--particles`` per frame, the paper's 63 frames) to a temporary folder, runs the stage
through the CLI and prints its diagnostics' timings next to the paper's (6 s / 3 s in Houdini).
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from riverstudy.cli import main as cli_main
from riverstudy.config import load_config
from riverstudy.io.particles import ParticleSequenceWriter
from riverstudy.terrain.from_config import terrain_from_config
from riverstudy.terrain.generate import save_terrain

WATER_DEPTH = 0.08


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="workflows/config/quick.yaml")
    parser.add_argument("--deformation", default="bend")
    parser.add_argument("--frames", type=int, default=63)
    parser.add_argument("--particles", type=int, default=50_000)
    parser.add_argument("--threads", type=int, default=None, help="Numba threads (default: study.threads)")
    args = parser.parse_args()
    config = load_config(args.config)
    base = terrain_from_config(config, "base")
    rng = np.random.default_rng(0)
    with tempfile.TemporaryDirectory() as folder:
        folder = Path(folder)
        for name in ("base", args.deformation):
            save_terrain(terrain_from_config(config, name), folder / f"{name}.h5", config=config, name=name)
        start = time.perf_counter()
        with ParticleSequenceWriter(folder / "reference.h5", {}, 0.01, 30.0) as writer:
            for index in range(args.frames):
                s = rng.uniform(0.0, base.length, args.particles)
                n = rng.uniform(-0.8, 0.8, args.particles) * base.halfwidth(s)
                positions = base.surface_point(s, n)
                positions[:, 2] += rng.uniform(0.0, WATER_DEPTH, args.particles)
                writer.write_frame(index / 30.0, positions, rng.normal(size=positions.shape),
                                   np.full(args.particles, 1000.0), np.arange(args.particles))
        print(f"synthetic reference: {args.frames} frames x {args.particles} particles "
              f"({time.perf_counter() - start:.1f} s to write)")
        code = cli_main([
            "deform-field", "--config", args.config, "--reference", str(folder / "reference.h5"),
            "--base-terrain", str(folder / "base.h5"), "--deformed-terrain", str(folder / f"{args.deformation}.h5"),
            "--out", str(folder / "deformed.h5"), "--field", str(folder / "field.h5"),
            "--diagnostics", str(folder / "diagnostics.json"),
        ] + (["--threads", str(args.threads)] if args.threads else []))
        if code:
            raise SystemExit(code)
        diagnostics = json.loads((folder / "diagnostics.json").read_text())
    timings = diagnostics["timings"]
    print(f"lattice {diagnostics['lattice']['shape']} ({diagnostics['lattice']['n_nodes']} nodes, "
          f"{diagnostics['lattice']['n_fixed']} fixed), solver {diagnostics['solver']}")
    print(f"{'':>14} {'this run [s]':>12} {'paper [s]':>10}")
    print(f"{'field build':>14} {timings['field_build_s']:>12.2f} {6:>10}")
    print(f"{'apply':>14} {timings['apply_s']:>12.2f} {3:>10}")
    print(f"{'total':>14} {timings['total_s']:>12.2f} {'':>10}")
    print("breakdown:", {k: round(v, 2) for k, v in timings.items()})
    print("volume change det(I+grad v)-1:", {k: round(v, 4) for k, v in diagnostics["volume_change"].items()})


if __name__ == "__main__":
    main()
