"""Issue 9, item 4: scale.

- The deformation stages (A, B, correction) and the metrics stream frames: their peak memory
  (Python and NumPy allocations, ``tracemalloc``) for a sequence four times as long is the
  same up to a small fraction of one frame; holding the sequence would add 12 frames' worth.
- A sweep of 50 points dry-runs in well under a minute, locally and with the SLURM profile
  (the workflow runs there unchanged: only the profile differs), with one ``sweep_point``
  job per point.

Measured peak memory of the full paper study is in benchmarks/README.md (benchmarks/peak_memory.py).
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from riverstudy.cli import main
from riverstudy.io.particles import ParticleSequenceWriter
from riverstudy.metrics.synthetic import channel_slab
from riverstudy.terrain.generate import load_terrain
from tests.reliability.inputs import ROOT, correct_argv, field_argv, metrics_argv, pca_argv, write_config
from tests.workflow.helpers import run_snakemake_cli

SHORT, LONG = 4, 16
BYTES_PER_PARTICLE = 8 * 8  # x y z vx vy vz density (float64) + id (int64)
FINE = 0.004  # particle radius of the high-resolution sequences: about 18k particles per frame


def write_slab_sequence(path, terrain, radius, frames, attrs=None):
    """Water at rest spacing along the channel, drifting 1 mm per frame."""
    slab = channel_slab(terrain, radius, width=0.2, depth=0.05, s_range=(terrain.emitter.s, 0.95 * terrain.outlet_s))
    with ParticleSequenceWriter(path, attrs or {"seed": 1}, radius, 20.0) as writer:
        for index in range(frames):
            count = len(slab)
            writer.write_frame(0.2 + index / 20.0, slab + [0.001 * index, 0.0, 0.0], np.tile([0.3, 0, 0], (count, 1)),
                               np.full(count, 1000.0), np.arange(count))
    return len(slab)


@pytest.fixture(scope="module")
def sequences(inputs, tmp_path_factory):
    root = tmp_path_factory.mktemp("scale")
    base, bend = load_terrain(inputs.base), load_terrain(inputs.bend)
    paths = {}
    for frames in (SHORT, LONG):
        paths[frames] = {
            "reference": root / f"reference-{frames}.h5",
            "target": root / f"target-{frames}.h5",
            "truth": root / f"truth-{frames}.h5",
            "deformed": root / f"B-{frames}.h5",
        }
        count = write_slab_sequence(paths[frames]["reference"], base, FINE, frames)
        write_slab_sequence(paths[frames]["target"], bend, 2 * FINE, frames)
        write_slab_sequence(paths[frames]["truth"], bend, FINE, frames)
        write_slab_sequence(paths[frames]["deformed"], bend, FINE, frames, {"seed": 1, "method": "B"})
    return paths, count


def peak_bytes(argv) -> int:
    tracemalloc.start()
    try:
        tracemalloc.reset_peak()
        assert main(argv) == 0
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


STAGES = {
    "deform-field": lambda inputs, out, config, files: field_argv(inputs, out, config, reference=files["reference"]),
    "deform-pca": lambda inputs, out, config, files: pca_argv(inputs, out, config, reference=files["reference"],
                                                              target=files["target"]),
    "correct": lambda inputs, out, config, files: correct_argv(inputs, out, config, source=files["deformed"]),
    "metrics": lambda inputs, out, config, files: metrics_argv(inputs, out, config, candidate=files["deformed"],
                                                               truth=files["truth"]),
}


@pytest.mark.slow
@pytest.mark.parametrize("stage", sorted(STAGES))
def test_peak_memory_does_not_grow_with_the_number_of_frames(inputs, sequences, tmp_path, stage):
    paths, count = sequences
    # a coarse lattice and few correction iterations: the per-frame work, not the setup, sets the peak;
    # the sliced Wasserstein distance on every frame, so both runs do the same per-frame work (with a
    # stride, the longer run alone reaches a frame of the stride whose transient is the higher peak)
    config = write_config(tmp_path / "config.yaml", correction={"max_iterations": 5},
                          method_a={"lattice_spacing": 0.1, "correspondences": 200}, metrics={"wasserstein_frame_stride": 1})
    argv = {frames: STAGES[stage](inputs, tmp_path / f"out-{frames}", config, paths[frames])[0]
            for frames in (SHORT, LONG)}
    assert main(argv[SHORT]) == 0  # warm-up: Numba compilation and import caches are not the stage's data
    short, long = peak_bytes(argv[SHORT]), peak_bytes(argv[LONG])
    frame_bytes = count * BYTES_PER_PARTICLE
    held = (LONG - SHORT) * frame_bytes  # what holding the longer sequence would add
    print(f"{stage}: peak {short / 1e6:.2f} MB ({SHORT} frames), {long / 1e6:.2f} MB ({LONG} frames); "
          f"{count} particles, {frame_bytes / 1e6:.2f} MB per frame")
    assert long - short < 0.1 * held, (
        f"{stage}: peak {short / 1e6:.1f} MB for {SHORT} frames, {long / 1e6:.1f} MB for {LONG} "
        f"({count} particles, {frame_bytes / 1e6:.2f} MB per frame)")


READ_ALL = """
import ctypes, sys
import psutil
from riverstudy.io.particles import ParticleSequenceReader
trim = ctypes.CDLL("libc.so.6").malloc_trim
process = psutil.Process()
with ParticleSequenceReader(sys.argv[1]) as reader:
    for index, frame in enumerate(reader):
        if index % 50 == 49:
            trim(0)
            print(process.memory_info().rss)
"""


@pytest.mark.skipif(not Path("/lib/x86_64-linux-gnu/libc.so.6").exists() and not Path("/usr/lib/libc.so.6").exists(),
                    reason="needs glibc's malloc_trim")
def test_reading_a_long_sequence_keeps_the_library_memory_flat(tmp_path):
    """What tracemalloc cannot see: memory HDF5 keeps per object read while a file is open (its
    adaptive metadata cache; the bookkeeping of chunked, checksummed datasets). Reading 400 frames
    must not grow the process (after returning freed memory) by more than a few MB."""
    path = tmp_path / "long.h5"
    rng = np.random.default_rng(0)
    points = rng.random((5000, 3))
    with ParticleSequenceWriter(path, {}, 0.01, 20.0) as writer:
        for index in range(400):
            count = 5000 - int(rng.integers(0, 500))  # frame sizes vary, as in a simulation
            writer.write_frame(index / 20.0, points[:count], points[:count], np.ones(count), np.arange(count))
    result = subprocess.run([sys.executable, "-c", READ_ALL, str(path)], capture_output=True, text=True,
                            env=dict(os.environ, PYTHONPATH=str(ROOT)), check=True)
    rss = np.array([int(line) for line in result.stdout.split()]) / 1e6
    assert len(rss) == 8
    assert rss[-1] - rss[0] < 4.0, f"RSS after every 50 frames [MB]: {np.round(rss, 1).tolist()}"


# ---------------------------------------------------------------------------- sweeps
@pytest.fixture(scope="module")
def sweep_of_50(tmp_path_factory):
    root = tmp_path_factory.mktemp("sweep50")
    table = root / "sweep50.tsv"
    rows = [f"{strength:g}\t{groups}" for strength in np.round(np.linspace(0.2, 2.0, 10), 2)
            for groups in (2, 3, 4, 5, 8)]
    table.write_text("strength\tgroups\n" + "\n".join(rows) + "\n")
    config = write_config(root / "sweep50.yaml", sweeps={"table": str(table)})
    return root, config


@pytest.mark.parametrize("profile", [None, "slurm"])
def test_sweep_of_50_points_dry_runs_quickly(sweep_of_50, profile):
    root, config = sweep_of_50
    workdir = root / f"run-{profile or 'local'}"
    workdir.mkdir()
    extra = ["--workflow-profile", str(ROOT / "workflows" / "profiles" / profile)] if profile else ["--cores", "2"]
    start = time.perf_counter()
    result = run_snakemake_cli(*extra, "--configfile", str(config), "-n", "--directory", str(workdir))
    seconds = time.perf_counter() - start
    out = result.stdout + result.stderr
    assert "This was a dry-run" in out
    counts = dict(re.findall(r"^(\w+)\s+(\d+)\s*$", out, flags=re.MULTILINE))
    assert counts.get("sweep_point") == "50", out[-3000:]
    assert counts.get("sweep_table") == "1"
    assert seconds < 45, f"dry run of 50 sweep points took {seconds:.1f} s"
    assert not (workdir / "results" / "tiny" / "sim").exists()  # a dry run computes nothing
