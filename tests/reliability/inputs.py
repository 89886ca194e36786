"""Small real inputs for the reliability tests, and the command line of every stage that reads them.

Terrains come from ``riverstudy terrain`` (the real CLI); particle sequences are channel water
written with ``ParticleSequenceWriter`` (no SPH run: the stages only need valid files). Each
``*_argv`` builder returns the arguments of one stage and the output paths it would write, so a
test can assert that none of them exists after a failure.
"""

from __future__ import annotations

import fcntl
import os
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from riverstudy.cli import main
from riverstudy.config import load_config
from riverstudy.io.particles import ParticleSequenceWriter
from riverstudy.terrain.from_config import terrain_from_config
from riverstudy.terrain.generate import RiverTerrain
from tests.workflow.helpers import default_interrupt

ROOT = Path(__file__).resolve().parents[2]
TINY = ROOT / "workflows" / "config" / "tiny.yaml"
FRAMES = 3


def write_config(path: Path, base: Path = TINY, **sections) -> Path:
    """``base`` with the given sections updated key by key (e.g. method_b={"groups": 40})."""
    config = yaml.safe_load(base.read_text())
    for name, values in sections.items():
        config[name] = dict(config.get(name) or {}, **values)
    path.write_text(yaml.safe_dump(config, sort_keys=False))
    return path


def channel_water(terrain: RiverTerrain, count: int, rng: np.random.Generator, drift: float = 0.0) -> np.ndarray:
    """``count`` particles in the channel a few centimetres above the bed, shifted downstream by ``drift``."""
    s = rng.uniform(terrain.emitter.s, 0.8 * terrain.outlet_s, count) + drift
    n = rng.uniform(-0.7, 0.7, count) * terrain.halfwidth(s)
    points = terrain.surface_point(s, n)
    points[:, 2] += rng.uniform(0.004, 0.04, count)
    return points


def write_water(path: Path, terrain: RiverTerrain, radius: float, count: int = 1200, frames: int = FRAMES,
                seed: int = 0, attrs: dict | None = None, frame_rate: float = 20.0, t0: float = 0.2,
                edit=None) -> Path:
    """A sequence of channel water drifting downstream; ``edit(index, positions)`` may spoil a frame."""
    rng = np.random.default_rng(seed)
    with ParticleSequenceWriter(path, attrs or {"seed": seed, "config": "synthetic: true\n"},
                                particle_radius=radius, frame_rate=frame_rate) as writer:
        for index in range(frames):
            positions = channel_water(terrain, count, rng, drift=0.02 * index)
            velocities = np.tile([0.3, 0.0, 0.0], (count, 1))
            if edit is not None:
                positions = edit(index, positions)
            ids = np.arange(len(positions), dtype=np.int64) + 1000 * index
            writer.write_frame(t0 + index / frame_rate, positions, velocities[:len(positions)],
                               np.full(len(positions), 1000.0), ids)
    return path


@dataclass
class Inputs:
    """Valid inputs of every stage: config, terrains and particle sequences."""

    root: Path
    config: Path
    base: Path
    bend: Path
    reference: Path  # high-res water on the base terrain
    target: Path  # low-res water on the bent terrain
    truth: Path  # high-res water on the bent terrain
    deformed: Path  # a "method B result" on the bent terrain (has a 'method' attribute)


def build_inputs(root: Path) -> Inputs:
    root.mkdir(parents=True, exist_ok=True)
    config_path = write_config(root / "tiny.yaml")
    config = load_config(config_path)
    for name in ("base", "bend"):
        code = main(["terrain", "--config", str(config_path), "--name", name, "--out", str(root / f"{name}.h5")])
        assert code == 0, name
    base = terrain_from_config(config, "base")
    bend = terrain_from_config(config, "bend")
    radii = config["simulation"]["resolutions"]
    return Inputs(
        root=root,
        config=config_path,
        base=root / "base.h5",
        bend=root / "bend.h5",
        reference=write_water(root / "reference.h5", base, radii["high"], seed=1),
        target=write_water(root / "target.h5", bend, radii["low"], count=400, seed=2),
        truth=write_water(root / "truth.h5", bend, radii["high"], seed=3),
        deformed=write_water(root / "deformed.h5", bend, radii["high"], seed=4,
                             attrs={"seed": 4, "config": "synthetic: true\n", "method": "B"}),
    )


# ------------------------------------------------------------------ stage command lines
def terrain_argv(inputs: Inputs, out: Path, config: Path | None = None) -> tuple[list[str], list[Path]]:
    outputs = [out / "terrain.h5", out / "terrain.vtp"]
    return ["terrain", "--config", str(config or inputs.config), "--name", "bend", "--out", str(outputs[0]),
            "--mesh", str(outputs[1])], outputs


def simulate_argv(inputs: Inputs, out: Path, config: Path | None = None, terrain: Path | None = None,
                  resolution: str = "low") -> tuple[list[str], list[Path]]:
    outputs = [out / "sim.h5", out / "sim.csv"]
    return ["simulate", "--config", str(config or inputs.config), "--terrain", str(terrain or inputs.base),
            "--resolution", resolution, "--out", str(outputs[0]), "--diagnostics", str(outputs[1])], outputs


def field_argv(inputs: Inputs, out: Path, config: Path | None = None, reference: Path | None = None,
               base: Path | None = None, deformed: Path | None = None) -> tuple[list[str], list[Path]]:
    outputs = [out / "A.h5", out / "A-field.h5", out / "A.json"]
    return ["deform-field", "--config", str(config or inputs.config), "--reference", str(reference or inputs.reference),
            "--base-terrain", str(base or inputs.base), "--deformed-terrain", str(deformed or inputs.bend),
            "--out", str(outputs[0]), "--field", str(outputs[1]), "--diagnostics", str(outputs[2])], outputs


def pca_argv(inputs: Inputs, out: Path, config: Path | None = None, reference: Path | None = None,
             target: Path | None = None, base: Path | None = None, deformed: Path | None = None,
             variant: str = "standard") -> tuple[list[str], list[Path]]:
    outputs = [out / "B.h5", out / "B-groups.csv", out / "B.json"]
    return ["deform-pca", "--config", str(config or inputs.config), "--reference", str(reference or inputs.reference),
            "--target", str(target or inputs.target), "--base-terrain", str(base or inputs.base),
            "--deformed-terrain", str(deformed or inputs.bend), "--variant", variant,
            "--out", str(outputs[0]), "--groups", str(outputs[1]), "--diagnostics", str(outputs[2])], outputs


def correct_argv(inputs: Inputs, out: Path, config: Path | None = None, source: Path | None = None,
                 terrain: Path | None = None) -> tuple[list[str], list[Path]]:
    outputs = [out / "B-plus.h5", out / "B-plus.json"]
    return ["correct", "--config", str(config or inputs.config), "--threads", "1", "--input",
            str(source or inputs.deformed), "--terrain", str(terrain or inputs.bend), "--out", str(outputs[0]),
            "--diagnostics", str(outputs[1])], outputs


def metrics_argv(inputs: Inputs, out: Path, config: Path | None = None, candidate: Path | None = None,
                 truth: Path | None = None, terrain: Path | None = None) -> tuple[list[str], list[Path]]:
    outputs = [out / "B.csv", out / "B_profile.csv"]
    return ["metrics", "--config", str(config or inputs.config), "--candidate", str(candidate or inputs.deformed),
            "--truth", str(truth or inputs.truth), "--terrain", str(terrain or inputs.bend), "--label", "bend/B",
            "--out", str(outputs[0])], outputs


STAGE_ARGV = {
    "terrain": terrain_argv,
    "simulate": simulate_argv,
    "deform-field": field_argv,
    "deform-pca": pca_argv,
    "correct": correct_argv,
    "metrics": metrics_argv,
}


def assert_nothing_written(outputs: list[Path]) -> None:
    written = [path for path in outputs if path.exists()]
    assert not written, f"outputs written despite the error: {written}"
    folders = {path.parent for path in outputs}
    leftovers = [p for folder in folders if folder.exists() for p in folder.iterdir() if ".tmp-" in p.name]
    assert not leftovers, f"temporary files left behind: {leftovers}"


def run_cli(argv: list[str], timeout: float = 300) -> subprocess.CompletedProcess:
    """``python -m riverstudy.cli ARGV`` in a real process (this worktree first on the path)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    return subprocess.run([sys.executable, "-m", "riverstudy.cli", *argv], capture_output=True, text=True,
                          env=env, timeout=timeout, cwd=ROOT)


LOG_PIPE_BYTES = 4096  # the smallest pipe Linux allows (one page)
LOG_READ_BYTES = 512


def start_stage(argv: list[str]) -> subprocess.Popen:
    """``python -m riverstudy.cli -v ARGV`` started in a real process, its log on ``stderr`` (a pipe).

    The pipe holds one page: a stage can log at most ``LOG_PIPE_BYTES`` that the test has not read
    before its next log line blocks it. A test that stops reading at a marker therefore finds the
    stage still running, however late the test gets the processor (with the default 64 kB pipe, a
    starved test read "frame 1" after the stage had finished all its frames, and the signal missed).
    """
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    process = subprocess.Popen([sys.executable, "-m", "riverstudy.cli", "-v", *argv], stderr=subprocess.PIPE,
                               stdout=subprocess.DEVNULL, text=True, env=env, cwd=ROOT, preexec_fn=default_interrupt)
    fcntl.fcntl(process.stderr.fileno(), fcntl.F_SETPIPE_SZ, LOG_PIPE_BYTES)
    return process


def lines_until(process: subprocess.Popen, marker: str, wait: float = 300) -> list[str]:
    """The lines ``process`` logs up to the first containing ``marker`` (within ``wait`` seconds).

    Reads the pipe in small pieces, not through the file object's 8 kB buffer, so that what the
    stage has logged beyond the marker stays bounded (``start_stage``); ``process.stderr`` can be
    read on afterwards (its buffer is still empty)."""
    descriptor = process.stderr.fileno()
    deadline = time.monotonic() + wait
    received, wanted = b"", marker.encode()
    # until the marker's own line is whole, not until a read happens to end at a line end: a full pipe
    # gives pieces that end mid-line, and waiting for one that ends at a newline kept draining the pipe
    # (letting the stage run on) until the stage had finished (exit 0 instead of the signal's, once)
    while (found := received.find(wanted)) < 0 or b"\n" not in received[found:]:
        assert time.monotonic() < deadline, received.decode(errors="replace")[-3000:]
        piece = os.read(descriptor, LOG_READ_BYTES)
        if not piece:
            break
        received += piece
    text = received.decode(errors="replace")
    assert marker in text, text[-3000:]
    return text.splitlines(keepends=True)


def copy(path: Path, destination: Path) -> Path:
    shutil.copyfile(path, destination)
    return destination
