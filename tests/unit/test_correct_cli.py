"""``riverstudy correct``: streamed correction of a deformed sequence, outputs, diagnostics, errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from riverstudy.cli import main
from riverstudy.config import load_config
from riverstudy.io.particles import ParticleSequenceReader, ParticleSequenceWriter, read_sequence
from riverstudy.metrics.synthetic import channel_slab
from riverstudy.sph.boundary import terrain_boundary
from riverstudy.sph.density import sph_density
from riverstudy.terrain.from_config import terrain_from_config
from riverstudy.terrain.generate import save_terrain

TINY = Path(__file__).resolve().parents[2] / "workflows" / "config" / "tiny.yaml"
FRAMES = 3


def squeezed_frames(terrain, radius, rng, frames):
    """Channel water squeezed across the stream (as a too-narrow method B would), drifting downstream."""
    water = channel_slab(terrain, 0.93 * radius, width=0.1, depth=0.05, s_range=(0.3, 0.55))
    s, n = terrain.to_channel(water[:, 0], water[:, 1])
    lift = water[:, 2] - terrain.bed_height(s)
    out = []
    for frame in range(frames):
        s_now = s + 0.02 * frame
        x, y = terrain.from_channel(s_now, 0.8 * n)
        points = np.column_stack([x, y, terrain.bed_height(s_now) + 0.9 * lift])
        points += rng.normal(0.0, 0.02 * radius, points.shape)
        _, tangent, _ = terrain.centerline_frame(s_now)
        out.append((points, 0.5 * np.column_stack([tangent, np.zeros(len(points))])))
    return out


def write_sequence(path, frames, radius, attrs):
    with ParticleSequenceWriter(path, attrs, particle_radius=radius, frame_rate=20.0) as writer:
        for index, (points, velocities) in enumerate(frames):
            count = len(points)
            writer.write_frame(0.05 * index, points, velocities, np.full(count, 1000.0), 100 + np.arange(count))


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    root = tmp_path_factory.mktemp("correct")
    config = load_config(TINY)
    terrain = terrain_from_config(config, "bend")
    save_terrain(terrain, root / "T1.h5", config)
    radius = config["simulation"]["resolutions"]["high"]
    frames = squeezed_frames(terrain, radius, np.random.default_rng(2), FRAMES)
    write_sequence(root / "B.h5", frames, radius, {"seed": 1, "config": "x: 1", "method": "B", "note": "kept"})
    write_sequence(root / "sim.h5", frames, radius, {"seed": 1})
    return root, config, terrain


def run_correct(root, source, name, *extra):
    return main(["correct", "--config", str(TINY), "--threads", "1", "--input", str(root / source),
                 "--terrain", str(root / "T1.h5"), "--out", str(root / f"{name}.h5"),
                 "--diagnostics", str(root / f"{name}.json"), *extra])


def test_correct_writes_the_corrected_sequence_and_diagnostics(study):
    root, config, terrain = study
    assert run_correct(root, "B.h5", "B+") == 0
    before, after = read_sequence(root / "B.h5"), read_sequence(root / "B+.h5")
    radius = config["simulation"]["resolutions"]["high"]
    boundary = terrain_boundary(terrain, radius, config["simulation"]["boundary_margin"])
    assert len(after) == FRAMES
    for old, new in zip(before, after):
        assert new.time == old.time
        np.testing.assert_array_equal(new.ids, old.ids)
        np.testing.assert_array_equal(new.velocities, old.velocities)
        assert np.abs(new.positions - old.positions).max() > 0
        density, _ = sph_density(new.positions, radius, config["simulation"]["rest_density"], *boundary)
        np.testing.assert_allclose(new.density, density, rtol=1e-12)
        assert (new.positions[:, 2] >= terrain.height(new.positions[:, 0], new.positions[:, 1]) + radius - 1e-12).all()
    with ParticleSequenceReader(root / "B+.h5") as reader:
        attrs = reader.attrs
        assert reader.particle_radius == radius and reader.frame_rate == 20.0
    assert attrs["method"] == "B+" and attrs["input_method"] == "B" and attrs["stage"] == "correct"
    assert attrs["note"] == "kept" and attrs["input_config"] == "x: 1"
    assert "correction:" in attrs["config"]
    assert json.loads(attrs["timings"])["correct_s"] > 0

    diagnostics = json.loads((root / "B+.json").read_text())
    assert diagnostics["method"] == "B+" and diagnostics["timings"]["correct_s"] > 0
    assert diagnostics["settings"]["tolerance"] == config["simulation"]["density_tolerance"]
    assert len(diagnostics["frames"]) == FRAMES
    frame = diagnostics["frames"][1]
    for key in ("before_compression_mean", "after_compression_mean", "before_compression_max",
                "after_compression_fraction", "displacement_mean_m", "displacement_p95_spacing",
                "displacement_max_m", "iterations", "evaluations", "pushed_out"):
        assert key in frame
    overall = diagnostics["overall"]
    assert overall["mean"]["before_compression_mean"] > 0.1
    assert overall["mean"]["after_compression_mean"] * 5 < overall["mean"]["before_compression_mean"]
    assert 0 < overall["mean"]["displacement_mean_spacing"] <= overall["mean"]["displacement_p95_spacing"] < 2
    assert overall["max"]["displacement_max_spacing"] >= overall["max"]["displacement_p95_spacing"]
    assert overall["total"]["iterations"] == sum(row["iterations"] for row in diagnostics["frames"])
    assert overall["total"]["particles"] == sum(len(frame) for frame in before)


def test_input_without_method_needs_a_name(study, capsys):
    root, _, _ = study
    assert run_correct(root, "sim.h5", "sim+") == 2
    assert "--method" in capsys.readouterr().err
    assert not (root / "sim+.h5").exists() and not (root / "sim+.json").exists()
    assert run_correct(root, "sim.h5", "sim+", "--method", "GT") == 0
    with ParticleSequenceReader(root / "sim+.h5") as reader:
        assert reader.attrs["method"] == "GT+"


def test_missing_input_is_an_error_and_writes_nothing(study, capsys):
    root, _, _ = study
    assert run_correct(root, "nothing.h5", "none") == 2
    assert "nothing.h5" in capsys.readouterr().err
    assert not list(root.glob("none*"))
