"""The public API (riverstudy.methods): plain arrays in and out, the config's defaults, the
stages' code path (the CLI on files gives the same numbers as the call in memory)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy.spatial.transform import Rotation

from riverstudy import methods
from riverstudy.cli import main
from riverstudy.config import ConfigError, load_config, validate_config
from riverstudy.deform.correction.method import correct_positions
from riverstudy.deform.correction.sequence import FrameCorrector
from riverstudy.io.particles import ParticleSequenceReader, ParticleSequenceWriter
from riverstudy.terrain.from_config import terrain_from_config

ROOT = Path(__file__).resolve().parents[2]
TINY = ROOT / "workflows" / "config" / "tiny.yaml"
MINIMAL = validate_config({"study": {"name": "t", "seed": 0}, "terrain": {}})


# ------------------------------------------------------------------------ settings defaults
def test_settings_defaults_are_the_configs():
    assert methods.FieldSettings.defaults() == methods.FieldSettings.from_config(MINIMAL["method_a"], 0)
    assert methods.PcaSettings.defaults() == methods.PcaSettings.from_config(MINIMAL["method_b"])
    assert methods.CorrectionSettings.defaults() == methods.CorrectionSettings.from_config(MINIMAL)
    changed = methods.FieldSettings.defaults(seed=4, splat="trilinear")
    assert changed == dataclasses.replace(methods.FieldSettings.defaults(), splat="trilinear", seed=4)
    with pytest.raises(ConfigError, match=r"method_b.groups': value 0 is out of range; allowed: >= 1"):
        methods.PcaSettings.defaults(groups=0)
    with pytest.raises(ConfigError, match=r"unknown key\(s\) 'splatting'"):
        methods.FieldSettings.defaults(splatting="nearest")


def test_frames_from_arrays_and_mappings():
    positions = np.arange(12.0).reshape(4, 3)
    bare, mapped = methods.as_frames([positions, {"positions": positions, "ids": [7, 8, 9, 10], "time": 0.5}])
    assert np.array_equal(bare.ids, np.arange(4)) and np.all(bare.velocities == 0) and bare.time == 0.0
    assert np.all(bare.density == MINIMAL["simulation"]["rest_density"])
    assert mapped.ids.tolist() == [7, 8, 9, 10] and mapped.time == 0.5
    with pytest.raises(TypeError, match="sequence of frames"):
        methods.as_frames(positions)
    with pytest.raises(ValueError, match=r"frame 0: velocities \(3, 3\)"):
        methods.as_frames([{"positions": positions, "velocities": np.zeros((3, 3))}])
    with pytest.raises(ValueError, match="NaN"):
        methods.as_frames([np.full((2, 3), np.nan)])


# ------------------------------------------------------------------------------ method A
def _cloud(rng, count, low=(0.0, 0.0, 0.0), high=(1.0, 0.3, 0.15)):
    return rng.uniform(low, high, size=(count, 3))


@pytest.mark.parametrize("splat", ["nearest", "trilinear"])
def test_deform_field_moves_particles_by_a_translation_exactly(splat):
    rng = np.random.default_rng(1)
    frames = [{"positions": _cloud(rng, 800), "velocities": rng.normal(size=(800, 3)), "time": t} for t in (0.0, 0.1)]
    p0 = _cloud(rng, 600, (-0.1, -0.1, -0.1), (1.1, 0.4, 0.25))
    shift = np.array([0.02, 0.06, -0.01])
    settings = methods.FieldSettings.defaults(lattice_spacing=0.05, splat=splat, cg_tolerance=1e-12)
    result = methods.deform_field(frames, (p0, p0 + shift), settings)
    assert len(result.frames) == 2
    for before, after in zip(frames, result.frames):
        np.testing.assert_allclose(after.positions, before["positions"] + shift, atol=1e-9)
        np.testing.assert_allclose(after.velocities, before["velocities"], atol=1e-9)  # grad v = 0
        assert after.time == before["time"] and np.array_equal(after.ids, np.arange(800))
    assert result.diagnostics["clamped_per_frame"] == [0, 0]
    image = result.field_image()
    np.testing.assert_allclose(image.point_data["displacement"], np.broadcast_to(shift, (image.n_points, 3)),
                               atol=1e-9)


def test_deform_field_equals_the_deform_field_stage_on_files(tmp_path):
    """One code path: the CLI on an H5Part file + correspondence CSV, and the call on the arrays."""
    rng = np.random.default_rng(2)
    frames = methods.as_frames([_cloud(rng, 500) for _ in range(2)])
    p0 = _cloud(rng, 400, (-0.1, -0.1, -0.1), (1.1, 0.4, 0.25))
    p1 = p0 + 0.03 * np.column_stack([np.sin(3 * p0[:, 0]), np.cos(2 * p0[:, 1]), p0[:, 2]])
    csv = tmp_path / "pairs.csv"
    pd.DataFrame(np.hstack([p0, p1]), columns=["x0", "y0", "z0", "x1", "y1", "z1"]).to_csv(csv, index=False)
    reference = tmp_path / "reference.h5"
    with ParticleSequenceWriter(reference, {}, particle_radius=0.01, frame_rate=10.0) as writer:
        for frame in frames:
            writer.write(frame)
    out = tmp_path / "A.h5"
    code = main(["deform-field", "--config", str(TINY), "--set", f"method_a.correspondence_file={csv}",
                 "--set", "method_a.lattice_spacing=0.05", "--reference", str(reference), "--out", str(out),
                 "--field", str(tmp_path / "field.h5"), "--diagnostics", str(tmp_path / "A.json")])
    assert code == 0
    config = load_config(TINY, [f"method_a.correspondence_file={csv}", "method_a.lattice_spacing=0.05"])
    settings = methods.FieldSettings.from_config(config["method_a"], config["study"]["seed"])
    in_memory = methods.deform_field(frames, csv, settings)
    with ParticleSequenceReader(out) as stage_output:
        for mine, theirs in zip(in_memory.frames, stage_output):
            np.testing.assert_array_equal(mine.positions, theirs.positions)
            np.testing.assert_array_equal(mine.velocities, theirs.velocities)
    assert np.abs(in_memory.frames[0].positions - frames[0].positions).max() > 0.01  # it did move them


# ------------------------------------------------------------------------------ method B
def _tube(rng, count, length=2.0):
    x = rng.uniform(0.0, length, count)
    angle, radius = rng.uniform(0, 2 * np.pi, count), np.sqrt(rng.uniform(0, 1, count))
    return np.column_stack([x, 0.2 * np.sin(x) + 0.15 * radius * np.cos(angle), 0.05 * radius * np.sin(angle)])


def _rigid(points, rotation, shift):
    return points @ rotation.T + shift


def test_deform_pca_recovers_a_rigid_motion_by_distance_and_along_centerlines():
    rng = np.random.default_rng(3)
    reference = [_tube(rng, 20000)]
    velocities = rng.normal(size=reference[0].shape)
    rotation = Rotation.from_euler("z", 30.0, degrees=True).as_matrix()
    shift = np.array([0.4, -0.2, 0.05])
    target = [_rigid(reference[0], rotation, shift)]  # the same particles, moved rigidly
    origin = np.array([-0.1, 0.0, 0.0])
    x = np.linspace(-0.2, 2.2, 400)
    centerline = np.column_stack([x, 0.2 * np.sin(x)])
    moved_centerline = _rigid(np.column_stack([centerline, np.zeros(len(x))]), rotation, shift)[:, :2]
    # equal radii: equal fine bins (method_b.bin_quantum radii), so the borders of the two sets
    # agree exactly and the rigid motion is recovered to rounding
    radii = {"reference_radius": 0.005, "target_radius": 0.005}
    by_distance = methods.deform_pca([{"positions": reference[0], "velocities": velocities}], target,
                                     reference_origin=origin, target_origin=_rigid(origin, rotation, shift),
                                     settings=methods.PcaSettings.defaults(groups=8), **radii)
    along = methods.deform_pca(reference, target, reference_centerline=centerline,
                               target_centerline=moved_centerline, **radii)
    for result in (by_distance, along):
        np.testing.assert_allclose(result.frames[0].positions, target[0], atol=1e-7)
    np.testing.assert_allclose(by_distance.frames[0].velocities, velocities @ rotation.T, atol=1e-7)
    assert len(by_distance.groups) == 8 and len(along.groups) == methods.PcaSettings.defaults().groups
    np.testing.assert_allclose(by_distance.groups["det_S"], 1.0, atol=1e-6)
    with pytest.raises(ValueError, match="origin"):
        methods.deform_pca(reference, target, **radii)


# ------------------------------------------------------------------------------ correction
def test_correct_equals_the_correction_on_the_same_terrain(tiny_config):
    terrain = terrain_from_config(tiny_config, "base")
    rng = np.random.default_rng(4)
    radius = 0.008
    s = rng.uniform(0.4, 0.6, 3000)
    n = rng.uniform(-0.6, 0.6, 3000) * terrain.halfwidth(s)
    bed = terrain.surface_point(s, n)
    squeezed = bed + np.column_stack([np.zeros((3000, 2)), rng.uniform(radius, 0.03, 3000)])
    result = methods.correct([squeezed], terrain, radius)
    corrector = FrameCorrector.for_terrain(validate_config({"study": {"name": "library", "seed": 0}, "terrain": {}}),
                                           terrain, radius)
    direct = correct_positions(squeezed, radius, corrector.settings, floor=corrector.floor,
                               boundary=corrector.boundary)
    np.testing.assert_array_equal(result.frames[0].positions, direct.positions)
    report = result.reports[0]
    assert report["before_compression_mean"] > 5 * report["after_compression_mean"]
    loose = methods.correct([squeezed], terrain, radius, methods.CorrectionSettings.defaults(max_iterations=1))
    assert loose.reports[0]["iterations"] == 1


# ------------------------------------------------------------------------------ method C
def test_transfer_settings_defaults_are_the_configs():
    from riverstudy.deform.transfer.method import TransferSettings

    assert methods.TransferSettings.defaults() == TransferSettings.from_config(MINIMAL["method_c"], MINIMAL["method_a"])
    assert methods.TransferSettings.defaults(plan_stride=1).plan_stride == 1
    with pytest.raises(ConfigError, match="method_c"):
        methods.TransferSettings.defaults(plan_stride=0)


def test_deform_transfer_on_arrays():
    from riverstudy.sph.scenes import block_lattice

    rng = np.random.default_rng(9)
    water = block_lattice(np.zeros(3), np.array([0.6, 0.2, 0.06]), 0.01) + rng.uniform(-0.002, 0.002, (1, 3))
    frames = [{"positions": water, "velocities": np.tile([0.3, 0.0, 0.0], (len(water), 1)), "time": 0.05 * k}
              for k in range(3)]
    settings = methods.TransferSettings.defaults(plan_stride=1)
    same = methods.deform_transfer(frames, frames, reference_radius=0.01, target_radius=0.01, settings=settings)
    assert len(same.frames) == 3 and len(same.per_frame) == 3
    for before, after in zip(frames, same.frames):  # an identical target: the reference, bit for bit
        np.testing.assert_array_equal(after.positions, before["positions"])
    shift = np.array([0.04, 0.0, 0.0])
    moved = [dict(frame, positions=frame["positions"] + shift) for frame in frames]
    carried = methods.deform_transfer(frames, moved, reference_radius=0.01, target_radius=0.01, settings=settings)
    np.testing.assert_allclose(np.median(carried.frames[1].positions - water, axis=0), shift, atol=0.01)
    with pytest.raises(Exception, match="frames"):
        methods.deform_transfer(frames, moved[:2], reference_radius=0.01, target_radius=0.01, settings=settings)
