"""A user's scene: terrains from height-map files (.npy, 16-bit PNG) and centerline CSVs,
correspondences through equal channel coordinates, and the methods run on them from Python."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from PIL import Image

from riverstudy import methods
from riverstudy.sph.boundary import terrain_boundary
from riverstudy.terrain.deform import sample_correspondences
from riverstudy.terrain.heightmap import HeightMapTerrain, read_centerline, read_height_map

SPACING = 0.01
TINY = Path(__file__).resolve().parents[2] / "workflows" / "config" / "tiny.yaml"
HALFWIDTH = 0.12
DEPTH = 0.06


def valley(shift: float, x, y):
    """A channel along y = shift + 0.05 sin(2x) in a floodplain falling along x."""
    centre = shift + 0.05 * np.sin(2.0 * x)
    return -DEPTH * np.clip(1.0 - ((y - centre) / HALFWIDTH) ** 2, 0.0, None) + 0.05 * (2.0 - x)


def scene_files(folder, name: str, shift: float, as_png: bool):
    xs, ys = np.arange(0.0, 2.0 + 1e-9, SPACING), np.arange(-0.5, 0.5 + 1e-9, SPACING)
    heights = valley(shift, *np.meshgrid(xs, ys))
    if as_png:  # 16-bit: millimetres above -0.1 m
        Image.fromarray(np.round((heights + 0.1) * 1000).astype(np.uint16)).save(folder / f"{name}.png")
        height_path = folder / f"{name}.png"
    else:
        np.save(folder / f"{name}.npy", heights)
        height_path = folder / f"{name}.npy"
    x = np.linspace(0.0, 2.0, 400)
    pd.DataFrame({"x": x, "y": shift + 0.05 * np.sin(2.0 * x)}).to_csv(folder / f"{name}_centerline.csv", index=False)
    return height_path, folder / f"{name}_centerline.csv", heights


def load(folder, name, shift, as_png=False):
    height_path, centerline_path, heights = scene_files(folder, name, shift, as_png)
    scale, offset = (1e-3, -0.1) if as_png else (1.0, 0.0)
    terrain = HeightMapTerrain.from_files(height_path, SPACING, (0.0, -0.5), centerline_path, HALFWIDTH, scale, offset)
    return terrain, heights


@pytest.mark.parametrize("as_png", [False, True])
def test_height_maps_read_back_and_interpolate_bilinearly(tmp_path, as_png):
    terrain, heights = load(tmp_path, "base", 0.0, as_png)
    np.testing.assert_allclose(terrain.heights, heights, atol=0.5e-3 if as_png else 0.0)
    xs, ys, grid = terrain.grid()
    np.testing.assert_allclose(terrain.height(xs[[3, 17]], ys[[5, 40]]), grid[[5, 40], [3, 17]])
    # a bilinear function is reproduced exactly between the nodes, with its gradient
    plane = HeightMapTerrain(0.3 + 0.2 * xs[None, :] - 0.1 * ys[:, None] + 0.5 * xs[None, :] * ys[:, None],
                             SPACING, (0.0, -0.5))
    x, y = np.array([0.123, 1.777]), np.array([-0.311, 0.0456])
    np.testing.assert_allclose(plane.height(x, y), 0.3 + 0.2 * x - 0.1 * y + 0.5 * x * y, atol=1e-12)
    dx, dy = plane.gradient(x, y)
    np.testing.assert_allclose(dx, 0.2 + 0.5 * y, atol=1e-12)
    np.testing.assert_allclose(dy, -0.1 + 0.5 * x, atol=1e-12)


def test_bad_height_map_files_are_named(tmp_path):
    (tmp_path / "h.tif").write_bytes(b"")
    with pytest.raises(ValueError, match=r"format '.tif' is not allowed; allowed: .npy, .png"):
        read_height_map(tmp_path / "h.tif")
    np.save(tmp_path / "line.npy", np.zeros(5))
    with pytest.raises(ValueError, match="2D array"):
        read_height_map(tmp_path / "line.npy")
    pd.DataFrame({"x": [0.0, 1.0]}).to_csv(tmp_path / "c.csv", index=False)
    with pytest.raises(ValueError, match="columns x,y"):
        read_centerline(tmp_path / "c.csv")


def water_in_channel(terrain, rng, count):
    s = rng.uniform(0.3, 1.7, count)
    n = rng.uniform(-0.5, 0.5, count) * HALFWIDTH
    bed = terrain.surface_point(s, n)
    return bed + np.column_stack([np.zeros((count, 2)), rng.uniform(0.005, 0.03, count)])


def test_own_terrain_pair_through_methods_a_b_and_the_correction(tmp_path):
    base, _ = load(tmp_path, "base", 0.0)
    moved, _ = load(tmp_path, "moved", 0.08)  # the channel moved 8 cm sideways
    rng = np.random.default_rng(7)
    p0, p1 = sample_correspondences(base, moved, 3000, 0.05, rng)
    np.testing.assert_allclose(p1[:, 1] - p0[:, 1], 0.08, atol=1e-6)  # equal (s, n): the shift itself
    np.testing.assert_allclose(p1[:, 2], moved.height(p1[:, 0], p1[:, 1]))
    water = water_in_channel(base, rng, 1500)
    a = methods.deform_field([water], (p0, p1), methods.FieldSettings.defaults(lattice_spacing=0.03))
    # the terrain pair itself: the same pairs, sampled with the settings' count and seed
    settings = methods.FieldSettings.defaults(lattice_spacing=0.03, correspondences=3000, seed=11)
    from_terrains = methods.deform_field([water], (base, moved), settings)
    sampled = sample_correspondences(base, moved, 3000, settings.correspondence_band, np.random.default_rng(11))
    for mine, expected in zip(from_terrains.correspondences, sampled):
        np.testing.assert_array_equal(mine, expected)
    assert abs(np.median(from_terrains.frames[0].positions[:, 1] - water[:, 1]) - 0.08) < 0.01
    shift = a.frames[0].positions - water
    assert abs(np.median(shift[:, 1]) - 0.08) < 0.01 and np.abs(np.median(shift[:, [0, 2]], axis=0)).max() < 0.01
    target = [water_in_channel(moved, rng, 600)]
    b = methods.deform_pca([water], target, reference_radius=0.005, target_radius=0.008,
                           reference_centerline=base.centerline, target_centerline=moved.centerline,
                           settings=methods.PcaSettings.defaults(groups=6))
    assert abs(np.median(b.frames[0].positions[:, 1] - water[:, 1]) - 0.08) < 0.01
    corrected = methods.correct(a.frames, moved, 0.005)
    positions = corrected.frames[0].positions
    floor = moved.height(positions[:, 0], positions[:, 1])
    assert (positions[:, 2] >= floor + 0.005 - 1e-9).all()  # terrain clearance: one radius
    report = corrected.reports[0]
    assert report["after_compression_mean"] <= report["before_compression_mean"]
    samples, volumes = terrain_boundary(moved, 0.005, 0.02)
    assert len(samples) > 1000 and (volumes > 0).all()


def test_own_scene_from_the_command_line(tmp_path):
    """Height maps and centerlines imported as terrain files, a PLY cache converted in, methods
    A (correspondences sampled on the two terrains), B-flow and the correction run as stages,
    and the result converted back to PLY."""
    from riverstudy.cli import main
    from riverstudy.io.formats import read_frames, write_frames
    from riverstudy.io.particles import Frame
    from riverstudy.terrain.generate import load_terrain

    config = ["--config", str(TINY)]
    files = {}
    for name, shift in (("base", 0.0), ("moved", 0.08)):
        height_path, centerline_path, _ = scene_files(tmp_path, name, shift, as_png=(name == "moved"))
        scale = ["--scale", "0.001", "--offset", "-0.1"] if name == "moved" else []
        files[name] = tmp_path / f"{name}.h5"
        assert main(["terrain-import", *config, "--heights", str(height_path), "--spacing", str(SPACING),
                     "--origin", "0", "-0.5", *scale, "--centerline", str(centerline_path),
                     "--halfwidth", str(HALFWIDTH), "--emitter-s", "0.2", "--out", str(files[name]),
                     "--mesh", str(tmp_path / f"{name}.vtp")]) == 0
    base, moved = load_terrain(files["base"]), load_terrain(files["moved"])
    assert isinstance(moved, HeightMapTerrain) and moved.emitter.s == 0.2
    np.testing.assert_allclose(moved.height(1.0, 0.08 + 0.05 * np.sin(2.0)), valley(0.08, 1.0, 0.08 + 0.05 * np.sin(2.0)),
                               atol=1e-3)
    rng = np.random.default_rng(8)
    cache = [Frame(0.1 * k, water_in_channel(base, rng, 800), np.zeros((800, 3)), np.full(800, 1000.0),
                   np.arange(800)) for k in range(2)]
    write_frames(tmp_path / "cache", cache, "ply", 0.005)
    target = [Frame(0.1 * k, water_in_channel(moved, rng, 300), np.zeros((300, 3)), np.full(300, 1000.0),
                    np.arange(300)) for k in range(2)]
    write_frames(tmp_path / "target.h5", target, "h5part", 0.008)
    assert main(["convert", *config, "--input", str(tmp_path / "cache"), "--out", str(tmp_path / "cache.h5")]) == 0
    common = [*config, "--reference", str(tmp_path / "cache.h5"), "--base-terrain", str(files["base"]),
              "--deformed-terrain", str(files["moved"])]
    assert main(["deform-field", *common, "--set", "method_a.lattice_spacing=0.03", "--out", str(tmp_path / "A.h5"),
                 "--field", str(tmp_path / "A-field.h5"), "--diagnostics", str(tmp_path / "A.json")]) == 0
    assert main(["deform-pca", *common, "--target", str(tmp_path / "target.h5"), "--variant", "flow",
                 "--set", "method_b.groups=6", "--out", str(tmp_path / "B.h5"), "--groups", str(tmp_path / "B.csv"),
                 "--diagnostics", str(tmp_path / "B.json")]) == 0
    assert main(["correct", *config, "--input", str(tmp_path / "A.h5"), "--terrain", str(files["moved"]),
                 "--out", str(tmp_path / "A-plus.h5"), "--diagnostics", str(tmp_path / "A-plus.json")]) == 0
    for result in ("A", "B", "A-plus"):
        assert main(["convert", *config, "--input", str(tmp_path / f"{result}.h5"), "--out", str(tmp_path / result),
                     "--like", str(tmp_path / "cache")]) == 0
        back = read_frames(tmp_path / result)
        assert back.format == "ply" and len(back.frames) == 2
        shift = np.median(back.frames[0].positions[:, 1] - cache[0].positions[:, 1])
        assert abs(shift - 0.08) < 0.015, (result, shift)


def test_config_section_replaces_the_procedural_terrain(tmp_path):
    from riverstudy.config import ConfigError, validate_config
    from riverstudy.terrain.from_config import terrain_from_config

    paths = {name: scene_files(tmp_path, name, shift, as_png=False)[:2] for name, shift in (("base", 0.0),
                                                                                            ("moved", 0.08))}
    section = {"heights": str(paths["base"][0]), "centerline": str(paths["base"][1]), "spacing": SPACING,
               "origin": [0.0, -0.5], "halfwidth": HALFWIDTH, "emitter_s": 0.3}
    config = validate_config({"study": {"name": "scene"}, "terrain": {"height_map": section},
                              "deformations": {"moved": {"height_map": {"heights": str(paths["moved"][0]),
                                                                         "centerline": str(paths["moved"][1])}}}})
    assert config["terrain"]["height_map"]["scale"] == 1.0  # schema defaults inside the section
    base, moved = terrain_from_config(config, "base"), terrain_from_config(config, "moved")
    assert isinstance(moved, HeightMapTerrain) and moved.emitter.s == 0.3  # inherited from the base's section
    np.testing.assert_allclose(moved.emitter.center[1] - base.emitter.center[1], 0.08, atol=1e-9)
    assert base.params["channel_depth"] == pytest.approx(DEPTH, rel=0.05)
    with pytest.raises(ConfigError, match="deformations.other.height_map"):
        terrain_from_config(dict(config, deformations={"other": {}}), "other")
    with pytest.raises(ConfigError, match=r"terrain.height_map.*'halfwidth' is a dependency of 'heights'"):
        no_width = {key: value for key, value in section.items() if key != "halfwidth"}
        validate_config({"study": {"name": "s"}, "terrain": {"height_map": no_width}})
