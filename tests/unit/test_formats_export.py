"""User particle caches (H5Part, per-frame VTP and PLY) read and written back in their format;
the export stage's PLY points, USD point cache and surface meshes, read by independent readers."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import pyvista as pv
from plyfile import PlyData

from riverstudy import methods
from riverstudy.cli import main
from riverstudy.io.formats import FileSequence, format_of, read_frames, sequence_files, write_frames
from riverstudy.io.particles import Frame, ParticleSequenceWriter, read_sequence

TINY = Path(__file__).resolve().parents[2] / "workflows" / "config" / "tiny.yaml"
RADIUS = 0.01


def frames(count=3, particles=400, seed=0):
    rng = np.random.default_rng(seed)
    out = []
    for index in range(count):
        n = particles + index
        out.append(Frame(0.2 * index + 0.1, rng.uniform([0, 0, 0], [0.4, 0.2, 0.1], (n, 3)), rng.normal(size=(n, 3)),
                         rng.uniform(990, 1010, n), rng.permutation(10 * n)[:n].astype(np.int64)))
    return out


def assert_same(read, written):
    assert len(read) == len(written)
    for a, b in zip(read, written):
        assert a.time == b.time
        for name in ("positions", "velocities", "density", "ids"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name))


@pytest.mark.parametrize("file_format", ["vtp", "ply", "h5part"])
def test_sequences_round_trip_in_their_format(tmp_path, file_format):
    target = tmp_path / ("seq.h5" if file_format == "h5part" else "frames")
    written = frames()
    write_frames(target, written, file_format, RADIUS, frame_rate=5.0)
    sequence = read_frames(target)
    assert sequence.format == file_format and format_of(target) == file_format
    assert sequence.particle_radius == RADIUS
    assert_same(sequence.frames, written)


def test_frame_files_in_natural_order_from_a_pattern_and_by_independent_readers(tmp_path):
    written = frames(count=12, particles=50)
    write_frames(tmp_path / "ply", written, "ply", RADIUS)
    for index in (2, 10):  # names as a simulator writes them: frame_2 before frame_10
        (tmp_path / "ply" / f"frame_{index:05d}.ply").rename(tmp_path / "ply" / f"cache_{index}.ply")
    files = sequence_files(tmp_path / "ply" / "cache_*.ply")
    assert [f.name for f in files] == ["cache_2.ply", "cache_10.ply"]
    ply = PlyData.read(str(tmp_path / "ply" / "frame_00000.ply"))["vertex"].data
    np.testing.assert_array_equal(np.column_stack([ply["vx"], ply["vy"], ply["vz"]]), written[0].velocities)
    write_frames(tmp_path / "vtp", written[:1], "vtp", RADIUS)
    cloud = pv.read(tmp_path / "vtp" / "frame_00000.vtp")
    np.testing.assert_array_equal(cloud.point_data["velocity"], written[0].velocities)


def test_a_foreign_ply_without_metadata_needs_the_radius_and_gets_defaults(tmp_path):
    from plyfile import PlyElement

    vertex = np.zeros(5, dtype=[("x", "f4"), ("y", "f4"), ("z", "f4")])
    vertex["x"] = np.arange(5)
    folder = tmp_path / "houdini"
    folder.mkdir()
    PlyData([PlyElement.describe(vertex, "vertex")]).write(str(folder / "f1.ply"))
    with pytest.raises(ValueError, match="particle_radius"):
        FileSequence(folder)
    frame = FileSequence(folder, particle_radius=0.02, frame_rate=24.0, rest_density=997.0).frame(0)
    assert frame.time == 0.0 and np.all(frame.velocities == 0) and np.all(frame.density == 997.0)
    assert frame.ids.tolist() == list(range(5))


def test_method_a_on_a_ply_cache_written_back_as_ply(tmp_path):
    written = frames(count=2)
    write_frames(tmp_path / "cache", written, "ply", RADIUS)
    cache = read_frames(tmp_path / "cache")
    rng = np.random.default_rng(5)
    p0 = rng.uniform([-0.1, -0.1, -0.1], [0.5, 0.3, 0.2], (300, 3))
    result = methods.deform_field(cache.frames, (p0, p0 + [0.0, 0.04, 0.0]),
                                  methods.FieldSettings.defaults(lattice_spacing=0.05))
    write_frames(tmp_path / "deformed", result.frames, cache.format, cache.particle_radius)
    back = read_frames(tmp_path / "deformed")
    for before, after in zip(written, back.frames):
        np.testing.assert_allclose(after.positions, before.positions + [0.0, 0.04, 0.0], atol=1e-9)
        np.testing.assert_array_equal(after.ids, before.ids)


# --------------------------------------------------------------------------------- export
@pytest.fixture(scope="module")
def h5_sequence(tmp_path_factory):
    path = tmp_path_factory.mktemp("export") / "sim.h5"
    with ParticleSequenceWriter(path, {}, RADIUS, 20.0) as writer:
        for frame in frames():
            writer.write(frame)
    return path


def test_export_points_ply_and_usd(h5_sequence, tmp_path):
    from pxr import Usd, UsdGeom

    written = read_sequence(h5_sequence)
    assert main(["export", "--config", str(TINY), "--input", str(h5_sequence), "--kind", "points-ply",
                 "--out", str(tmp_path / "ply")]) == 0
    assert_same(read_frames(tmp_path / "ply").frames, written)
    assert main(["export", "--config", str(TINY), "--input", str(h5_sequence), "--kind", "points-usd",
                 "--out", str(tmp_path / "cache.usdc")]) == 0
    stage = Usd.Stage.Open(str(tmp_path / "cache.usdc"))
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode(), stage.GetTimeCodesPerSecond()) == (0, 2, 20.0)
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z
    points = UsdGeom.Points(stage.GetPrimAtPath("/particles"))
    for index, frame in enumerate(written):
        positions = np.asarray(points.GetPointsAttr().Get(index))
        np.testing.assert_allclose(positions, frame.positions, rtol=1e-6)  # single precision, as USD stores them
        np.testing.assert_array_equal(np.asarray(points.GetIdsAttr().Get(index)), frame.ids)
        np.testing.assert_allclose(np.asarray(points.GetWidthsAttr().Get(index)), 2 * RADIUS)
    assert main(["export", "--config", str(TINY), "--input", str(h5_sequence), "--kind", "points-usd",
                 "--out", str(tmp_path / "cache.abc")]) == 2


def test_export_surface_meshes(h5_sequence, tmp_path):
    from riverstudy.config import load_config
    from riverstudy.viz.surface import particle_surface, surface_settings

    written = read_sequence(h5_sequence)
    for kind in ("surface-obj", "surface-ply"):
        out = tmp_path / kind
        assert main(["export", "--config", str(TINY), "--input", str(h5_sequence), "--kind", kind,
                     "--out", str(out)]) == 0
        files = sorted(out.iterdir())
        assert len(files) == len(written)
        mesh = pv.read(files[-1])
        config = load_config(TINY)
        expected = particle_surface(written[-1].positions, RADIUS, **surface_settings(config["render"], RADIUS))
        assert mesh.n_cells == expected.n_cells and mesh.n_cells > 100
        np.testing.assert_allclose(mesh.bounds, expected.bounds, atol=1e-5)


def test_a_ply_cache_through_the_method_a_stage_and_back_to_ply(tmp_path):
    """From the CLI: convert the cache in, deform it, convert the result back like the cache."""
    import pandas as pd

    written = frames(count=2)
    write_frames(tmp_path / "cache", written, "ply", RADIUS)
    rng = np.random.default_rng(6)
    p0 = rng.uniform([-0.1, -0.1, -0.1], [0.5, 0.3, 0.2], (300, 3))
    csv = tmp_path / "pairs.csv"
    pd.DataFrame(np.hstack([p0, p0 + [0.03, 0.0, 0.0]]), columns=["x0", "y0", "z0", "x1", "y1", "z1"]).to_csv(
        csv, index=False)
    common = ["--config", str(TINY)]
    assert main(["convert", *common, "--input", str(tmp_path / "cache"), "--out", str(tmp_path / "cache.h5")]) == 0
    assert main(["deform-field", *common, "--set", f"method_a.correspondence_file={csv}",
                 "--set", "method_a.lattice_spacing=0.05", "--reference", str(tmp_path / "cache.h5"),
                 "--out", str(tmp_path / "A.h5"), "--field", str(tmp_path / "A-field.h5"),
                 "--diagnostics", str(tmp_path / "A.json")]) == 0
    assert main(["convert", *common, "--input", str(tmp_path / "A.h5"), "--out", str(tmp_path / "A-ply"),
                 "--like", str(tmp_path / "cache")]) == 0
    back = read_frames(tmp_path / "A-ply")
    assert back.format == "ply"
    for before, after in zip(written, back.frames):
        np.testing.assert_allclose(after.positions, before.positions + [0.03, 0.0, 0.0], atol=1e-9)
        np.testing.assert_array_equal(after.ids, before.ids)
    # a second run replaces the folder (not refused, not merged)
    assert main(["convert", *common, "--input", str(tmp_path / "cache.h5"), "--out", str(tmp_path / "A-ply"),
                 "--format", "ply"]) == 0
    np.testing.assert_array_equal(read_frames(tmp_path / "A-ply").frames[0].positions, written[0].positions)
