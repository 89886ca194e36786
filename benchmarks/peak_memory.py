"""Peak memory (max RSS) of the streaming stages at the size of ``paper.yaml``.

    PYTHONPATH=. python benchmarks/peak_memory.py [--config workflows/config/paper.yaml] [--frames 63 8]
                                                  [--workdir DIR] [--threads 2] [--stages ...]

Builds the config's base and first deformed terrain with ``riverstudy terrain`` and, instead of
simulating (hours at this resolution), channel water filling the emitter's cross-section
(``emitter.width_fraction`` of the channel, ``emitter.height`` deep) from the emitter to the
outlet at the rest spacing of each resolution: about the high-resolution particle count of a
run in steady state. Then each stage (methods A and B, B+ (B corrected in its own process), the metrics of B)
runs as ``riverstudy <stage>`` in its own process, for each ``--frames`` count, and the process's
peak RSS (``getrusage``, interpreter, Numba and libraries included) is printed as a table.
Equal peaks for 8 and 63 frames show that the stages stream (tests/reliability/test_scale.py
asserts the same with tracemalloc on small sequences).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from riverstudy.cli import main
from riverstudy.config import load_config
from riverstudy.io.particles import ParticleSequenceWriter
from riverstudy.metrics.synthetic import channel_slab
from riverstudy.terrain.generate import load_terrain

MEASURE = """
import resource, sys
from riverstudy.cli import main
code = main(sys.argv[1:])
print(f"PEAK_RSS_MB {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.1f}", file=sys.stderr)
sys.exit(code)
"""


def write_water(path: Path, terrain, radius: float, frames: int, frame_rate: float, start: float, attrs: dict) -> int:
    emitter = terrain.emitter
    water = channel_slab(terrain, radius, width=emitter.width, depth=emitter.height,
                         s_range=(emitter.s, terrain.outlet_s))
    velocities = np.tile([1.0, 0.0, 0.0], (len(water), 1))
    with ParticleSequenceWriter(path, attrs, radius, frame_rate) as writer:
        for index in range(frames):
            writer.write_frame(start + index / frame_rate, water + [0.002 * index, 0.0, 0.0], velocities,
                               np.full(len(water), 1000.0), np.arange(len(water)))
    return len(water)


def measure(argv: list[str]) -> tuple[float, float]:
    start = time.perf_counter()
    result = subprocess.run([sys.executable, "-c", MEASURE, *argv], capture_output=True, text=True)
    if result.returncode != 0:
        raise RuntimeError(f"{' '.join(argv[:1])} failed:\n{result.stderr[-3000:]}")
    peak = [line for line in result.stderr.splitlines() if line.startswith("PEAK_RSS_MB")][-1]
    return float(peak.split()[1]), time.perf_counter() - start


def main_(args: argparse.Namespace) -> None:
    config_path = str(Path(args.config).resolve())
    config = load_config(config_path)
    deformation = sorted(config["deformations"])[0]
    root = Path(args.workdir or tempfile.mkdtemp(prefix="peak_memory_"))
    root.mkdir(parents=True, exist_ok=True)
    for name in ("base", deformation):
        assert main(["terrain", "--config", config_path, "--name", name, "--out", str(root / f"{name}.h5")]) == 0
    base, deformed = load_terrain(root / "base.h5"), load_terrain(root / f"{deformation}.h5")
    radii = config["simulation"]["resolutions"]
    rate, start = config["simulation"]["frame_rate"], config["simulation"]["spinup"]
    common = ["--config", config_path, "--threads", str(args.threads)]
    rows = []
    for frames in args.frames:
        folder = root / f"frames{frames}"
        folder.mkdir(exist_ok=True)
        counts = {
            "reference": write_water(folder / "reference.h5", base, radii["high"], frames, rate, start, {"seed": 1}),
            "target": write_water(folder / "target.h5", deformed, radii["low"], frames, rate, start, {"seed": 1}),
            "truth": write_water(folder / "truth.h5", deformed, radii["high"], frames, rate, start, {"seed": 2}),
        }
        terrains = ["--base-terrain", str(root / "base.h5"), "--deformed-terrain", str(root / f"{deformation}.h5")]
        stages = {
            "deform-field (A)": ["deform-field", *common, "--reference", str(folder / "reference.h5"), *terrains,
                                 "--out", str(folder / "A.h5"), "--field", str(folder / "A-field.h5"),
                                 "--diagnostics", str(folder / "A.json")],
            "deform-pca (B)": ["deform-pca", *common, "--reference", str(folder / "reference.h5"),
                               "--target", str(folder / "target.h5"), *terrains, "--out", str(folder / "B.h5"),
                               "--groups", str(folder / "B-groups.csv"), "--diagnostics", str(folder / "B.json")],
            "deform-pca --correct (B+)": ["deform-pca", *common, "--reference", str(folder / "reference.h5"),
                                          "--target", str(folder / "target.h5"), *terrains,
                                          "--out", str(folder / "B-plus.h5"), "--groups", str(folder / "B-plus-groups.csv"),
                                          "--diagnostics", str(folder / "B-plus.json"), "--correct"],
            "metrics (B)": ["metrics", *common, "--candidate", str(folder / "B.h5"), "--truth", str(folder / "truth.h5"),
                            "--terrain", str(root / f"{deformation}.h5"), "--label", f"{deformation}/B",
                            "--out", str(folder / "B.csv")],
        }
        for stage, argv in stages.items():
            if args.stages and argv[0] not in args.stages:
                continue
            peak, seconds = measure(argv)
            rows.append((stage, frames, counts["reference"], peak, seconds))
            print(f"{stage:18s} {frames:4d} frames x {counts['reference']:7d} particles: "
                  f"peak RSS {peak:8.1f} MB, {seconds:7.1f} s", flush=True)
    print("\n| stage | frames | particles per frame | peak RSS [MB] | wall [s] |\n| --- | --- | --- | --- | --- |")
    for stage, frames, count, peak, seconds in rows:
        print(f"| {stage} | {frames} | {count} | {peak:.0f} | {seconds:.0f} |")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="workflows/config/paper.yaml")
    parser.add_argument("--frames", type=int, nargs="+", default=[8, 63])
    parser.add_argument("--workdir", help="keep the inputs and outputs here (default: a new temporary folder)")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--stages", nargs="+", help="only these stages (deform-field deform-pca metrics; deform-pca "
                                                    "runs B and B+); metrics reads deform-pca's output")
    main_(parser.parse_args())
