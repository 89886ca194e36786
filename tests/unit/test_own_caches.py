"""A user's own particle cache through the method stages from the CLI, written back in its format.

The caches are files this test writes itself with pyvista (VTP) and plyfile (PLY), as a
simulator's exporter would (float32 points, Houdini-style names, the time and radius as VTP
field data / PLY comments), and the same numbers as an H5Part file. Methods A, B and C and the
correction run on each; a per-frame input comes back as per-frame files of its format (read here
with pyvista / plyfile, not riverstudy's readers) whose particles are, id for id, where the same
stage puts them from the H5Part file.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import pyvista as pv
from plyfile import PlyData, PlyElement

from riverstudy.cli import main
from riverstudy.config import load_config
from riverstudy.io.particles import ParticleSequenceWriter, read_sequence
from tests.unit.test_pca_cli import saved_terrains, water_frames

TINY = Path(__file__).resolve().parents[2] / "workflows" / "config" / "tiny.yaml"
FRAMES = 3
FRAME_RATE = 20.0
FORMATS = ("vtp", "ply")


def cache_frames(terrain, rng, count):
    """(time, positions, velocities, density, ids) per frame, rounded to float32 as exporters store them."""
    out = []
    ids = rng.permutation(5 * count)[:count]
    for index, (points, velocities) in enumerate(water_frames(terrain, rng, count, FRAMES)):
        density = rng.uniform(980.0, 1020.0, count)
        out.append((index / FRAME_RATE, points.astype(np.float32), velocities.astype(np.float32),
                    density.astype(np.float32), ids))
    return out


def write_h5part(path, frames, radius):
    with ParticleSequenceWriter(path, {"seed": 3}, particle_radius=radius, frame_rate=FRAME_RATE) as writer:
        for time, points, velocities, density, ids in frames:
            writer.write_frame(time, points, velocities, density, ids)


def write_vtp_cache(folder, frames, radius):
    folder.mkdir()
    for index, (time, points, velocities, density, ids) in enumerate(frames):
        cloud = pv.PolyData(points)
        cloud.point_data["velocity"] = velocities
        cloud.point_data["density"] = density
        cloud.point_data["id"] = ids.astype(np.int32)
        cloud.field_data["time"] = np.array([time])
        cloud.field_data["particle_radius"] = np.array([radius])
        cloud.save(folder / f"water.{index + 1:04d}.vtp")


def write_ply_cache(folder, frames, radius):
    """``radius`` None: a cache without the radius comment, as most exporters write it."""
    folder.mkdir()
    for index, (time, points, velocities, density, ids) in enumerate(frames):
        vertex = np.empty(len(ids), dtype=[("x", "f4"), ("y", "f4"), ("z", "f4"), ("vx", "f4"), ("vy", "f4"),
                                           ("vz", "f4"), ("density", "f4"), ("id", "i4")])
        for axis, name in enumerate("xyz"):
            vertex[name] = points[:, axis]
            vertex["v" + name] = velocities[:, axis]
        vertex["density"], vertex["id"] = density, ids
        comments = [f"time {time!r}"] + ([] if radius is None else [f"particle_radius {radius!r}"])
        PlyData([PlyElement.describe(vertex, "vertex")], comments=comments).write(str(folder / f"water_{index + 1}.ply"))


WRITERS = {"h5part": write_h5part, "vtp": write_vtp_cache, "ply": write_ply_cache}


def source(root, name, file_format):
    return root / (f"{name}.h5" if file_format == "h5part" else f"{name}-{file_format}")


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    root = tmp_path_factory.mktemp("own_caches")
    config = load_config(TINY)
    base, deformed = saved_terrains(root, config)
    radii = config["simulation"]["resolutions"]
    rng = np.random.default_rng(21)
    reference, target = cache_frames(base, rng, 400), cache_frames(deformed, rng, 150)
    for file_format, write in WRITERS.items():
        write(source(root, "ref", file_format), reference, radii["high"])
        write(source(root, "target", file_format), target, radii["low"])
    write_ply_cache(root / "ref-bare", reference, None)
    # method A's correspondences: a smooth, non-uniform displacement of the terrain
    p0 = rng.uniform([-0.05, -0.05, -0.05], [1.25, 0.85, 0.5], (300, 3))
    p1 = p0 + np.column_stack([0.02 * np.sin(3 * p0[:, 1]), 0.03 * np.cos(2 * p0[:, 0]), np.zeros(len(p0))])
    pd.DataFrame(np.hstack([p0, p1]), columns=["x0", "y0", "z0", "x1", "y1", "z1"]).to_csv(root / "pairs.csv",
                                                                                         index=False)
    return root


def method_argv(root, method, file_format, out):
    """The stage's command line on the inputs in ``file_format``, writing ``out``."""
    common = ["--config", str(TINY), "--threads", "1"]
    ref, tgt = str(source(root, "ref", file_format)), str(source(root, "target", file_format))
    tag = f"{method}-{file_format}"
    if method == "A":
        return ["deform-field", *common, "--set", f"method_a.correspondence_file={root / 'pairs.csv'}",
                "--reference", ref, "--out", str(out), "--field", str(root / f"{tag}-field.h5"),
                "--diagnostics", str(root / f"{tag}.json")]
    if method == "B":
        return ["deform-pca", *common, "--reference", ref, "--target", tgt, "--base-terrain", str(root / "T0.h5"),
                "--deformed-terrain", str(root / "T1.h5"), "--out", str(out), "--groups", str(root / f"{tag}.csv"),
                "--diagnostics", str(root / f"{tag}.json")]
    if method == "C":
        return ["deform-transfer", *common, "--reference", ref, "--target", tgt, "--out", str(out),
                "--diagnostics", str(root / f"{tag}.json")]
    # the correction of method A's output, in the format A wrote it
    return ["correct", *common, "--input", str(root / f"A-{file_format}-out{'.h5' if file_format == 'h5part' else ''}"),
            "--method", "A", "--terrain", str(root / "T1.h5"), "--out", str(out),
            "--diagnostics", str(root / f"{tag}.json")]


def per_frame_out(root, method, file_format):
    """A folder (written in the input's format) for VTP, a pattern naming the format for PLY."""
    folder = root / f"{method}-{file_format}-out"
    return folder if file_format == "vtp" else folder / "water_*.ply"


def read_independently(folder, file_format):
    """(time, positions, ids) per file, read with pyvista / plyfile, in name order."""
    frames = []
    for path in sorted(folder.iterdir()):
        if file_format == "vtp":
            cloud = pv.read(path)
            frames.append((float(cloud.field_data["time"][0]), np.asarray(cloud.points), np.asarray(cloud["id"])))
        else:
            data = PlyData.read(str(path))
            vertex = data["vertex"].data
            time = float(next(c for c in data.comments if c.startswith("time ")).split()[1])
            frames.append((time, np.column_stack([vertex["x"], vertex["y"], vertex["z"]]), vertex["id"]))
    return frames


@pytest.fixture(scope="module")
def from_h5part(scene):
    """Each stage's output on the H5Part inputs (the correction on A's)."""
    out = {}
    for method in ("A", "B", "C", "correct"):
        path = scene / f"{method}-h5part-out.h5"
        assert main(method_argv(scene, method, "h5part", path)) == 0
        out[method] = read_sequence(path)
    return out


@pytest.mark.parametrize("file_format", FORMATS)
@pytest.mark.parametrize("method", ["A", "B", "C", "correct"])
def test_a_per_frame_cache_comes_back_in_its_format_where_h5part_puts_it(scene, from_h5part, method, file_format):
    if method == "correct":  # corrects A's output in this format (the test of A writes it)
        if not (scene / f"A-{file_format}-out").exists():
            assert main(method_argv(scene, "A", file_format, per_frame_out(scene, "A", file_format))) == 0
    out = per_frame_out(scene, method, file_format)
    assert main(method_argv(scene, method, file_format, out)) == 0
    folder = scene / f"{method}-{file_format}-out"
    names = sorted(path.name for path in folder.iterdir())
    assert len(names) == FRAMES and all(name.endswith("." + file_format) for name in names), names
    if file_format == "ply":  # the pattern's names, * the frame index
        assert names == [f"water_{index:05d}.ply" for index in range(FRAMES)]
    expected = from_h5part[method]
    for (time, positions, ids), frame in zip(read_independently(folder, file_format), expected):
        assert time == pytest.approx(frame.time)
        np.testing.assert_array_equal(ids, frame.ids)
        np.testing.assert_allclose(positions, frame.positions, rtol=0, atol=1e-9)
    # the method moved the water (the equality above is not of two unchanged copies)
    reference = read_sequence(scene / ("A-h5part-out.h5" if method == "correct" else "ref.h5"))
    assert max(float(np.abs(a.positions - b.positions).max()) for a, b in zip(expected, reference)) > 1e-3


def test_an_output_name_without_a_format_is_in_the_input_s(scene, from_h5part, capsys):
    """A bare name is the input's format (H5Part here, as the rules have it); one .ply file is refused."""
    assert main(method_argv(scene, "A", "h5part", scene / "A-bare")) == 0
    assert read_sequence(scene / "A-bare")[-1].positions.tolist() == from_h5part["A"][-1].positions.tolist()
    assert main(method_argv(scene, "A", "ply", scene / "A-one.ply")) == 2
    assert "names one .ply file" in capsys.readouterr().err
    assert not (scene / "A-one.ply").exists()


def test_a_folder_output_replaces_only_a_folder_of_its_own_frames(scene, capsys):
    """A folder of frames is replaced whole: one holding a user's other files, or the stage's own
    input, is refused before any work; one of earlier frames is replaced, not merged."""
    keep = scene / "notes"
    keep.mkdir()
    (keep / "todo.txt").write_text("mine")
    assert main(method_argv(scene, "A", "ply", keep)) == 2
    assert "holds 1 entry other than .ply frames" in capsys.readouterr().err
    assert (keep / "todo.txt").read_text() == "mine"
    cache = source(scene, "ref", "ply")
    before = sorted(path.name for path in cache.iterdir())
    assert main(method_argv(scene, "A", "ply", cache)) == 2
    assert "holds the input" in capsys.readouterr().err
    assert sorted(path.name for path in cache.iterdir()) == before
    again = scene / "again"
    again.mkdir()
    (again / "frame_00007.ply").write_text("an earlier run's frame")
    assert main(method_argv(scene, "A", "ply", again)) == 0
    assert sorted(path.name for path in again.iterdir()) == [f"frame_{index:05d}.ply" for index in range(FRAMES)]


def test_a_cache_without_its_radius_given_as_a_pattern_needs_the_radius_option(scene, from_h5part, capsys):
    argv = method_argv(scene, "A", "ply", scene / "A-bare-out")
    argv[argv.index("--reference") + 1] = str(scene / "ref-bare" / "water_*.ply")
    assert main(argv) == 2
    assert "do not record their particle radius" in capsys.readouterr().err
    radius = load_config(TINY)["simulation"]["resolutions"]["high"]
    assert main([*argv, "--reference-radius", str(radius)]) == 0
    for (time, positions, ids), frame in zip(read_independently(scene / "A-bare-out", "ply"), from_h5part["A"]):
        np.testing.assert_array_equal(ids, frame.ids)
        np.testing.assert_allclose(positions, frame.positions, rtol=0, atol=1e-9)
