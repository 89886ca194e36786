"""``riverstudy deform-field`` end to end on the tiny config with a synthetic stored sequence."""

from __future__ import annotations

import json
import re
from pathlib import Path

import h5py
import numpy as np
import pytest
import pyvista as pv
import yaml

from riverstudy.cli import main
from riverstudy.deform.field.method import interpolate
from riverstudy.deform.field.sequence import read_field
from riverstudy.io.particles import ParticleSequenceReader, ParticleSequenceWriter
from riverstudy.terrain.from_config import terrain_from_config
from riverstudy.terrain.generate import RiverTerrain, save_terrain

TINY = Path(__file__).resolve().parents[2] / "workflows" / "config" / "tiny.yaml"
FRAMES = 3


def write_config(tmp_path: Path, name: str = "config", **method_a) -> Path:
    config = yaml.safe_load(TINY.read_text())
    config["deformations"]["flat"] = {"strength": 0.0, "change": {"meander_amplitude": 0.05},
                                      "add_bends": [{"center": 0.7, "spread": 0.12, "amplitude": 0.06}]}
    config["deformations"]["narrow"] = {"change": {"channel_width": -0.2}}
    config["method_a"].update(method_a)
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(config))
    return path


def water_particles(terrain: RiverTerrain, count: int, rng: np.random.Generator) -> np.ndarray:
    s = rng.uniform(0.1, terrain.length - 0.1, count)
    n = rng.uniform(-0.8, 0.8, count) * terrain.halfwidth(s)
    bed = terrain.surface_point(s, n)
    return bed + np.column_stack([np.zeros((count, 2)), rng.uniform(0.005, 0.05, count)])


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    """Terrains (base, bend, zero-strength) and a 3-frame reference on the base terrain."""
    root = tmp_path_factory.mktemp("study")
    config_path = write_config(root)
    config = yaml.safe_load(config_path.read_text())
    from riverstudy.config import validate_config

    config = validate_config(config)
    paths = {}
    for name in ("base", "bend", "flat", "narrow"):
        paths[name] = root / f"{name}.h5"
        save_terrain(terrain_from_config(config, name), paths[name], config=config, seed=1, name=name)
    base = terrain_from_config(config, "base")
    rng = np.random.default_rng(0)
    reference = root / "reference.h5"
    with ParticleSequenceWriter(reference, {"config": "reference config", "seed": 7, "resolution": "high"},
                                particle_radius=0.008, frame_rate=20.0) as writer:
        for index in range(FRAMES):
            count = 300 + 50 * index
            positions = water_particles(base, count, rng)
            if index == 1:
                positions[:4] += [0.0, 0.0, 0.5]  # splashes well above the terrains: the lattice grows
            writer.write_frame(0.05 * index, positions, rng.normal(size=(count, 3)), rng.uniform(990, 1010, count),
                               np.arange(count) + 10 * index)
    paths.update(root=root, config=config_path, reference=reference)
    return paths


def run_stage(study, tmp_path, deformed="bend", config=None, extra=()):
    outputs = {key: tmp_path / name for key, name in
               (("out", "deformed.h5"), ("field", "field.h5"), ("diagnostics", "diag.json"))}
    argv = ["deform-field", "--config", str(config or study["config"]), "--reference", str(study["reference"]),
            "--base-terrain", str(study["base"]), "--deformed-terrain", str(study[deformed])]
    argv += [f"--{key}={value}" for key, value in outputs.items()] + list(extra)
    return main(argv), outputs


def test_field_export_refuses_a_file_that_is_not_a_field(study, tmp_path, capsys):
    argv = ["export", "--config", str(study["config"]), "--input", str(study["reference"]), "--kind", "field-vti"]
    assert main(argv + ["--out", str(tmp_path / "field.vti")]) == 2
    assert "not a method A field file" in capsys.readouterr().err and not (tmp_path / "field.vti").exists()
    assert main(argv + ["--out", str(tmp_path / "field.vtk")]) == 2
    assert "needs a .vti file name" in capsys.readouterr().err


def test_deform_field_outputs(study, tmp_path):
    code, out = run_stage(study, tmp_path)
    assert code == 0
    # the field for ParaView: an export of the field file (rule export_field)
    assert main(["export", "--config", str(study["config"]), "--input", str(out["field"]), "--kind", "field-vti",
                 "--out", str(tmp_path / "field.vti")]) == 0
    diagnostics = json.loads(out["diagnostics"].read_text())
    lattice, field, fixed = read_field(out["field"])
    assert diagnostics["lattice"]["shape"] == list(lattice.shape) and diagnostics["lattice"]["n_fixed"] == fixed.sum()
    assert set(diagnostics["timings"]) >= {"field_build_s", "apply_s", "total_s"}
    # the lattice encloses every stored particle, so the CLI never needs to clamp
    assert diagnostics["clamped_particles"] == {"total": 0, "per_frame_max": 0, "per_frame": [0, 0, 0]}
    with ParticleSequenceReader(study["reference"]) as reference:
        assert lattice.upper[2] >= reference.frame(1).positions[:, 2].max() + 0.1 - 1e-9
    assert set(diagnostics["volume_change"]) == {"mean", "std", "p1", "p99", "min", "max"}
    assert diagnostics["correspondences"] == {"count": 500, "source": "sampled", "splat": "nearest"}
    assert diagnostics["provenance"]["seed"] == 1 and "numpy" in diagnostics["provenance"]["versions"]
    assert {"code", "machine", "created", "stage", "config"} <= set(diagnostics["provenance"])
    image = pv.read(tmp_path / "field.vti")
    nodes = lattice.node_positions()
    for index in [(0, 0, 0), (3, 5, 2), tuple(np.asarray(lattice.shape) - 1)]:
        point = image.find_closest_point(nodes[index])
        np.testing.assert_allclose(image.points[point], nodes[index], atol=1e-9)
        np.testing.assert_allclose(image.point_data["displacement"][point], field[index])
        assert image.point_data["fixed"][point] == fixed[index]

    with ParticleSequenceReader(study["reference"]) as reference, ParticleSequenceReader(out["out"]) as deformed:
        assert len(deformed) == FRAMES
        assert deformed.attrs["method"] == "A" and deformed.attrs["resolution"] == "high"
        assert deformed.attrs["reference_seed"] == 7 and deformed.attrs["seed"] == 1
        assert deformed.particle_radius == reference.particle_radius and deformed.frame_rate == reference.frame_rate
        volume = []
        for before, after in zip(reference, deformed):
            assert after.time == before.time
            np.testing.assert_array_equal(after.ids, before.ids)
            np.testing.assert_array_equal(after.density, before.density)
            displacement, gradient, _ = interpolate(field, lattice, before.positions)
            np.testing.assert_allclose(after.positions, before.positions + displacement, atol=1e-12)
            np.testing.assert_allclose(after.velocities,
                                       before.velocities + np.einsum("nij,nj->ni", gradient, before.velocities),
                                       atol=1e-12)
            volume.append(np.linalg.det(np.eye(3) + gradient) - 1)
            moved = np.linalg.norm(after.positions - before.positions, axis=1)
            assert moved.max() > 0.01  # the bend really moves the water
    assert diagnostics["volume_change"]["max"] == pytest.approx(np.concatenate(volume).max(), abs=1e-12)
    with h5py.File(out["field"]) as handle:
        assert handle.attrs["method"] == "A" and "config" in handle.attrs
        np.testing.assert_array_equal(handle["correspondences/p0"].shape, (500, 3))


def test_zero_strength_deformation_is_the_identity(study, tmp_path):
    code, out = run_stage(study, tmp_path, deformed="flat")
    assert code == 0
    with ParticleSequenceReader(study["reference"]) as reference, ParticleSequenceReader(out["out"]) as deformed:
        for before, after in zip(reference, deformed):
            np.testing.assert_array_equal(after.positions, before.positions)
            np.testing.assert_array_equal(after.velocities, before.velocities)
    diagnostics = json.loads(out["diagnostics"].read_text())
    assert diagnostics["volume_change"]["min"] == diagnostics["volume_change"]["max"] == 0.0


def test_correspondence_file_without_terrains(study, tmp_path):
    pairs = tmp_path / "pairs.csv"
    p0 = np.random.default_rng(3).uniform([0.1, -0.3, 0.2], [1.1, 0.3, 0.4], (50, 3))
    np.savetxt(pairs, np.hstack([p0, p0 + [0.02, 0.0, -0.01]]), delimiter=",", header="x0,y0,z0,x1,y1,z1",
               comments="")
    config = write_config(tmp_path, correspondence_file=str(pairs), splat="trilinear")
    outputs = [f"--out={tmp_path / 'd.h5'}", f"--field={tmp_path / 'f.h5'}", f"--diagnostics={tmp_path / 'g.json'}"]
    code = main(["deform-field", "--config", str(config), "--reference", str(study["reference"])] + outputs)
    assert code == 0
    with ParticleSequenceReader(study["reference"]) as reference, ParticleSequenceReader(tmp_path / "d.h5") as deformed:
        before, after = reference.frame(0), deformed.frame(0)
        np.testing.assert_allclose(after.positions - before.positions, [[0.02, 0.0, -0.01]] * len(before), atol=1e-9)
    diagnostics = json.loads((tmp_path / "g.json").read_text())
    assert diagnostics["correspondences"]["source"] == f"file:{pairs}"


def test_bad_inputs_fail_clearly_and_write_nothing(study, tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("x0,y0,z0,x1,y1,z1\n0.5,0,0.3,0.5,0,0.3\n0.6,nan,0.3,0.6,0,0.3\n")
    cases = [
        (write_config(tmp_path, "nan", correspondence_file=str(bad)), r"data row\(s\) 2"),
        (write_config(tmp_path, "direct", solver="direct", direct_max_unknowns=10), "direct_max_unknowns"),
        (write_config(tmp_path, "nodes", max_lattice_nodes=100), "max_lattice_nodes"),
    ]
    cases.append((write_config(tmp_path, "coarse", lattice_spacing=0.05), r"too coarse for the terrain .*narrow\.h5"))
    for config, message in cases:
        deformed = "narrow" if "coarse" in config.name else "bend"
        code, out = run_stage(study, tmp_path, deformed=deformed, config=config)
        assert code == 2
        assert re.search(message, capsys.readouterr().err)
        assert not any(path.exists() for path in out.values())
        assert not list(tmp_path.glob("*.tmp-*"))
    # terrains are required when no correspondence file is configured
    code = main(["deform-field", "--config", str(study["config"]), "--reference", str(study["reference"]),
                 "--out", str(tmp_path / "o.h5"), "--field", str(tmp_path / "f.h5"),
                 "--diagnostics", str(tmp_path / "d.json")])
    assert code == 2 and "--base-terrain and --deformed-terrain" in capsys.readouterr().err


def test_correct_in_the_stage_equals_the_correct_stage_on_its_output(study, tmp_path):
    """A+ made in method A's process (--correct) is A corrected by the ``correct`` stage, frame by frame."""
    from riverstudy.io.particles import read_sequence

    code, plain = run_stage(study, tmp_path / "plain")
    assert code == 0
    code, fused = run_stage(study, tmp_path / "fused", extra=["--correct"])
    assert code == 0
    separate = tmp_path / "separate.h5"
    assert main(["correct", "--config", str(study["config"]), "--input", str(plain["out"]),
                 "--terrain", str(study["bend"]), "--out", str(separate),
                 "--diagnostics", str(tmp_path / "separate.json")]) == 0
    for one, other in zip(read_sequence(fused["out"]), read_sequence(separate), strict=True):
        np.testing.assert_array_equal(one.ids, other.ids)
        np.testing.assert_allclose(one.positions, other.positions, rtol=0, atol=1e-12)
    with ParticleSequenceReader(fused["out"]) as reader:
        assert reader.attrs["method"] == "A+"
    diagnostics = json.loads(fused["diagnostics"].read_text())
    assert diagnostics["method"] == "A+" and diagnostics["input_method"] == "A"
    assert diagnostics["method_diagnostics"]["volume_change"]["max"] >= diagnostics["method_diagnostics"]["volume_change"]["min"]
    assert diagnostics["overall"]["frames"] == FRAMES and diagnostics["timings"]["correct_s"] > 0
