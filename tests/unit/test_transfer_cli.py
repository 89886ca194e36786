"""``riverstudy deform-transfer``: the stage over H5Part files, its outputs, C+ and errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from riverstudy.cli import main
from riverstudy.config import load_config
from riverstudy.deform.transfer.method import (PathSmoother, SmoothedFields, TimeKernel, TransferSettings, carry,
                                               frame_field, is_key_frame)
from riverstudy.deform.transfer.sequence import sequence_lattice
from riverstudy.io.particles import ParticleSequenceReader, read_sequence
from riverstudy.terrain.from_config import terrain_from_config
from riverstudy.terrain.generate import save_terrain
from tests.unit.test_pca_cli import write_sequence

TINY = Path(__file__).resolve().parents[2] / "workflows" / "config" / "tiny.yaml"
FRAMES = 4


def channel_water(terrain, rng, count, frames, drift):
    """Channel water moving downstream by ``drift`` (m of arc length) per frame."""
    s = rng.uniform(terrain.emitter.s, 0.7 * terrain.outlet_s, count)
    n = rng.uniform(-0.7, 0.7, count) * terrain.halfwidth(s)
    lift = rng.uniform(0.005, 0.05, count)
    out = []
    for frame in range(frames):
        points = terrain.surface_point(s + drift * frame, n)
        points[:, 2] += lift
        velocities = np.tile([0.3, 0.0, 0.0], (count, 1)) + rng.normal(0.0, 0.02, (count, 3))
        out.append((points, velocities))
    return out


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    root = tmp_path_factory.mktemp("deform_transfer")
    config = load_config(TINY)
    base, deformed = terrain_from_config(config, "base"), terrain_from_config(config, "bend")
    save_terrain(deformed, root / "T1.h5", config)
    rng = np.random.default_rng(20)
    radii = config["simulation"]["resolutions"]
    write_sequence(root / "ref.h5", channel_water(base, rng, 1500, FRAMES, 0.02), radii["high"])
    write_sequence(root / "target.h5", channel_water(deformed, rng, 200, FRAMES, 0.02), radii["low"])
    write_sequence(root / "short.h5", channel_water(deformed, rng, 200, FRAMES - 1, 0.02), radii["low"])
    (root / "config.yaml").write_text(yaml.safe_dump(config))
    return root, config


def run_stage(root, name, target="target.h5", *extra):
    return main(["deform-transfer", "--config", str(root / "config.yaml"), "--threads", "1",
                 "--reference", str(root / "ref.h5"), "--target", str(root / target),
                 "--deformed-terrain", str(root / "T1.h5"), "--out", str(root / f"{name}.h5"),
                 "--diagnostics", str(root / f"{name}.json"), *extra])


def test_the_stage_writes_what_the_plain_array_api_computes(study):
    root, config = study
    assert run_stage(root, "C") == 0
    written = read_sequence(root / "C.h5")
    reference, target = read_sequence(root / "ref.h5"), read_sequence(root / "target.h5")
    assert len(written) == FRAMES
    settings = TransferSettings.from_config(config["method_c"], config["method_a"])
    with ParticleSequenceReader(root / "ref.h5") as ref_reader, ParticleSequenceReader(root / "target.h5") as tgt_reader:
        lattice = sequence_lattice(ref_reader, tgt_reader, settings, None)
        radii = ref_reader.particle_radius, tgt_reader.particle_radius
        split = settings.lengths(radii[1]).velocity_split
    # the stage's frames are the plain-array API's, frame by frame: plans on the key frames, every
    # frame's field fitted in time to theirs, the particles carried, their paths smoothed
    smoothed = SmoothedFields(TimeKernel(FRAMES, settings.plan_stride, settings.time_sigma))
    fields = [out for index, (ref, tgt) in enumerate(zip(reference, target))
              if is_key_frame(index, FRAMES, settings.plan_stride)
              for out in smoothed.add(frame_field(lattice, ref.positions, radii[0], tgt.positions, radii[1],
                                                  settings)[0])] + smoothed.finish()
    assert settings.plan_stride > 1  # the default: the test sees fitted frames between the plans
    paths = PathSmoother(settings.path_sigma)
    expected = []
    for ref, tgt, field in zip(reference, target, fields, strict=True):
        carried = carry(field, lattice, ref.positions, ref.velocities, tgt.positions, tgt.velocities, split)
        expected += paths.push(ref.ids, carried.positions - ref.positions, carried.velocities)
    expected += paths.finish()
    assert paths.reach > 0  # the default: the test sees smoothed paths
    for frame, ref, (velocities, displacement) in zip(written, reference, expected, strict=True):
        np.testing.assert_allclose(frame.positions, ref.positions + displacement, rtol=0, atol=1e-12)
        np.testing.assert_allclose(frame.velocities, velocities, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(frame.ids, ref.ids)
        assert frame.time == ref.time
    diagnostics = json.loads((root / "C.json").read_text())
    assert diagnostics["method"] == "C" and diagnostics["stage"] == "deform-transfer"
    assert len(diagnostics["frames"]) == FRAMES and diagnostics["particles_total"] == 1500 * FRAMES
    assert diagnostics["timings"]["transport_s"] > 0
    assert diagnostics["provenance"]["method"] == "C"


def test_correct_gives_c_plus_with_the_correction_diagnostics(study):
    root, _ = study
    assert run_stage(root, "C-plus", "target.h5", "--correct") == 0
    diagnostics = json.loads((root / "C-plus.json").read_text())
    assert diagnostics["method_diagnostics"]["method"] == "C"
    with ParticleSequenceReader(root / "C-plus.h5") as reader:
        assert reader.attrs["method"] == "C+" and len(reader) == FRAMES


def test_c_plus_of_the_workflow_is_the_in_process_c_plus(study):
    """The workflow makes C+ by correcting C's stored output with the ``correct`` stage (C's transport is
    paid once for C and C+): the same frames as ``--correct`` in C's own process, and the same
    diagnostics layout (C's under 'method_diagnostics')."""
    root, _ = study
    assert run_stage(root, "C-fused", "target.h5", "--correct") == 0
    assert run_stage(root, "C-plain") == 0
    assert main(["correct", "--config", str(root / "config.yaml"), "--threads", "1", "--input", str(root / "C-plain.h5"),
                 "--method-diagnostics", str(root / "C-plain.json"), "--terrain", str(root / "T1.h5"),
                 "--out", str(root / "C-separate.h5"), "--diagnostics", str(root / "C-separate.json")]) == 0
    for one, other in zip(read_sequence(root / "C-fused.h5"), read_sequence(root / "C-separate.h5"), strict=True):
        np.testing.assert_array_equal(one.ids, other.ids)
        np.testing.assert_allclose(one.positions, other.positions, rtol=0, atol=1e-12)
        np.testing.assert_allclose(one.velocities, other.velocities, rtol=0, atol=1e-12)
    separate = json.loads((root / "C-separate.json").read_text())
    plain = json.loads((root / "C-plain.json").read_text())
    assert separate["method"] == "C+" and separate["input_method"] == "C"
    assert separate["method_diagnostics"]["volume_change"] == plain["volume_change"]
    with ParticleSequenceReader(root / "C-separate.h5") as reader:
        assert reader.attrs["method"] == "C+"


def test_correct_refuses_method_diagnostics_that_are_not_an_object(study, capsys):
    root, _ = study
    (root / "list.json").write_text("[1, 2]")
    assert run_stage(root, "C-for-list") == 0
    assert main(["correct", "--config", str(root / "config.yaml"), "--threads", "1", "--input", str(root / "C-for-list.h5"),
                 "--method-diagnostics", str(root / "list.json"), "--terrain", str(root / "T1.h5"),
                 "--out", str(root / "C-list.h5"), "--diagnostics", str(root / "C-list.json")]) != 0
    assert "must hold a JSON object" in capsys.readouterr().err
    assert not (root / "C-list.h5").exists() and not (root / "C-list.json").exists()


def test_sequences_of_different_lengths_are_refused_and_nothing_is_written(study, capsys):
    root, _ = study
    assert run_stage(root, "bad", "short.h5") != 0
    assert "frames" in capsys.readouterr().err
    assert not (root / "bad.h5").exists() and not (root / "bad.json").exists()


def test_a_plan_stride_solves_plans_on_the_key_frames_only(study):
    root, config = study
    stride_config = dict(config, method_c=dict(config["method_c"], plan_stride=FRAMES - 1))
    (root / "stride.yaml").write_text(yaml.safe_dump(stride_config))
    assert main(["deform-transfer", "--config", str(root / "stride.yaml"), "--threads", "1",
                 "--reference", str(root / "ref.h5"), "--target", str(root / "target.h5"),
                 "--out", str(root / "stride.h5"), "--diagnostics", str(root / "stride.json")]) == 0
    frames = json.loads((root / "stride.json").read_text())["frames"]
    assert [frame["frame"] for frame in frames if "bins" in frame] == [0, FRAMES - 1]
    assert len(read_sequence(root / "stride.h5")) == FRAMES
