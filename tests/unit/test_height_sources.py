"""A user's terrain from a triangle mesh (OBJ, PLY) or a GeoTIFF: analytic height fields written in
those formats by the test itself (not through the study's generator) are read back on the
regular grid within stated tolerances, non-height-field meshes, holes and nodata are refused or
filled by the documented rule, and a mesh terrain pair goes through terrain-import and through
methods A and B."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from riverstudy import methods
from riverstudy.config import ConfigError, load_schema, validate_config
from riverstudy.terrain.deform import sample_correspondences
from riverstudy.terrain.heightmap import FILL_RULES, HeightMapTerrain, read_height_grid
from tests.unit.test_heightmap import DEPTH, HALFWIDTH, TINY, valley, water_in_channel

NO_RASTERIO = "GeoTIFF height maps need rasterio, the optional extra geo: pip install -e '.[geo]'"
PLANE = (0.3, 0.2, -0.1)  # z = a + b x + c y


def plane(x, y):
    return PLANE[0] + PLANE[1] * x + PLANE[2] * y


BUMP_HEIGHT, BUMP_WIDTH = 0.05, 0.15  # z = A exp(-|p - c|^2 / (2 s^2)): Hessian norm at most A / s^2


def bump(x, y):
    return BUMP_HEIGHT * np.exp(-((x - 0.5) ** 2 + (y - 0.3) ** 2) / (2 * BUMP_WIDTH ** 2))


# ------------------------------------------------------------------------------ writers
def grid_triangles(nx: int, ny: int) -> np.ndarray:
    """Two triangles per cell of an (ny, nx) node grid numbered row by row, counter-clockwise
    seen from above; the diagonal alternates so no direction is favoured."""
    node = np.arange(nx * ny).reshape(ny, nx)
    a, b, c, d = node[:-1, :-1], node[:-1, 1:], node[1:, 1:], node[1:, :-1]
    flip = (np.add.outer(np.arange(ny - 1), np.arange(nx - 1)) % 2).astype(bool)
    first = np.where(flip[..., None], np.stack([a, b, d], -1), np.stack([a, b, c], -1))
    second = np.where(flip[..., None], np.stack([b, c, d], -1), np.stack([a, c, d], -1))
    return np.concatenate([first.reshape(-1, 3), second.reshape(-1, 3)])


def surface_mesh(field, x_range, y_range, step, rng=None):
    """Vertices on ``field`` over a grid of ``step`` (interior vertices jittered in x and y by up to
    a quarter step when ``rng`` is given, so triangles do not line up with the resampling grid)
    and their triangles; the longest triangle edge is returned for error bounds."""
    xs = np.arange(x_range[0], x_range[1] + 1e-9, step)
    ys = np.arange(y_range[0], y_range[1] + 1e-9, step)
    x, y = np.meshgrid(xs, ys)
    if rng is not None:
        inner = (slice(1, -1), slice(1, -1))
        x[inner] += rng.uniform(-0.25, 0.25, x[inner].shape) * step
        y[inner] += rng.uniform(-0.25, 0.25, y[inner].shape) * step
    points = np.column_stack([x.ravel(), y.ravel(), field(x, y).ravel()])
    triangles = grid_triangles(len(xs), len(ys))
    corners = points[triangles]
    longest = max(np.linalg.norm(corners[:, k, :2] - corners[:, (k + 1) % 3, :2], axis=1).max() for k in range(3))
    return points, triangles, longest


def write_obj(path: Path, points, triangles) -> Path:  # triangles, or any faces of one size
    lines = [f"v {x!r} {y!r} {z!r}" for x, y, z in points.tolist()]
    lines += ["f " + " ".join(str(corner + 1) for corner in face) for face in triangles.tolist()]
    path.write_text("# height field written by the test\n" + "\n".join(lines) + "\n")
    return path


def write_ply(path: Path, points, triangles) -> Path:
    from plyfile import PlyData, PlyElement

    vertex = np.array([tuple(p) for p in points], dtype=[("x", "f8"), ("y", "f8"), ("z", "f8")])
    face = np.array([(list(t),) for t in triangles.tolist()], dtype=[("vertex_indices", "i4", (triangles.shape[1],))])
    PlyData([PlyElement.describe(vertex, "vertex"), PlyElement.describe(face, "face")]).write(str(path))
    return path


def write_mesh(path: Path, points, triangles) -> Path:
    return (write_obj if path.suffix == ".obj" else write_ply)(path, points, triangles)


def write_geotiff(path: Path, heights_north_down, west, north, pixel, nodata=None, crs="EPSG:32633", transform=None):
    rasterio = pytest.importorskip("rasterio", reason=NO_RASTERIO)
    from rasterio.transform import Affine

    rows, columns = heights_north_down.shape
    north_up = Affine(pixel, 0.0, west, 0.0, -pixel, north)  # row 0 at the northern edge, pixels square
    with rasterio.open(path, "w", driver="GTiff", width=columns, height=rows, count=1, dtype="float64", crs=crs,
                       transform=transform or north_up, nodata=nodata) as target:
        target.write(heights_north_down, 1)
    return path


# --------------------------------------------------------------------- meshes read back
@pytest.mark.parametrize("suffix", [".obj", ".ply"])
def test_a_planar_mesh_is_resampled_exactly(tmp_path, suffix):
    points, triangles, _ = surface_mesh(plane, (0.0, 1.0), (-0.4, 0.4), 0.1, np.random.default_rng(1))
    path = write_mesh(tmp_path / f"plane{suffix}", points, triangles)
    heights, spacing, origin = read_height_grid(path, 0.03)
    assert spacing == (0.03, 0.03) and origin == (0.0, -0.4)  # the origin: the mesh's lower x, y bounds
    assert heights.shape == (27, 34)  # every node of spacing 0.03 within x 0..1, y -0.4..0.4
    xs, ys = origin[0] + 0.03 * np.arange(34), origin[1] + 0.03 * np.arange(27)
    np.testing.assert_allclose(heights, plane(*np.meshgrid(xs, ys)), rtol=0, atol=1e-9)
    # the config's origin and an anisotropic spacing, scale and offset on the heights
    heights, spacing, origin = read_height_grid(path, (0.05, 0.04), (0.1, -0.3), scale=2.0, offset=-0.1)
    xs, ys = 0.1 + 0.05 * np.arange(heights.shape[1]), -0.3 + 0.04 * np.arange(heights.shape[0])
    assert xs[-1] <= 1.0 < xs[-1] + 0.05 and ys[-1] <= 0.4 < ys[-1] + 0.04
    np.testing.assert_allclose(heights, -0.1 + 2.0 * plane(*np.meshgrid(xs, ys)), rtol=0, atol=2e-9)
    # quads (split into triangles on reading)
    node = np.arange(11 * 9).reshape(9, 11)
    quads = np.stack([node[:-1, :-1], node[:-1, 1:], node[1:, 1:], node[1:, :-1]], -1).reshape(-1, 4)
    x, y = np.meshgrid(np.linspace(0.0, 1.0, 11), np.linspace(-0.4, 0.4, 9))
    path = write_mesh(tmp_path / f"quads{suffix}", np.column_stack([x.ravel(), y.ravel(), plane(x, y).ravel()]), quads)
    heights, spacing, origin = read_height_grid(path, 0.03)
    xs, ys = origin[0] + 0.03 * np.arange(heights.shape[1]), origin[1] + 0.03 * np.arange(heights.shape[0])
    np.testing.assert_allclose(heights, plane(*np.meshgrid(xs, ys)), rtol=0, atol=1e-9)


@pytest.mark.parametrize("suffix", [".obj", ".ply"])
def test_a_smooth_bump_is_resampled_within_the_linear_interpolation_bound(tmp_path, suffix):
    """Linear interpolation in a triangle of longest edge d errs by at most M d^2 / 2 (M the
    Hessian's largest norm, A / s^2 for the bump); halving the mesh step quarters the error."""
    errors = []
    for step in (0.04, 0.02):
        points, triangles, longest = surface_mesh(bump, (0.0, 1.0), (0.0, 0.6), step, np.random.default_rng(2))
        path = write_mesh(tmp_path / f"bump{step}{suffix}", points, triangles)
        heights, spacing, origin = read_height_grid(path, 0.013)
        xs = origin[0] + spacing[0] * np.arange(heights.shape[1])
        ys = origin[1] + spacing[1] * np.arange(heights.shape[0])
        error = np.abs(heights - bump(*np.meshgrid(xs, ys))).max()
        assert error <= BUMP_HEIGHT / BUMP_WIDTH ** 2 * longest ** 2 / 2, (step, error)
        errors.append(error)
    assert 2.5 < errors[0] / errors[1] < 6.0, errors  # second order: the heights are the triangles' planes


def fold(u, v):
    """A surface that folds back over itself: x(u) runs backwards for u in about 0.45..0.55,
    z(u) climbs through the fold, an overhanging ledge."""
    x = u - 0.12 * np.sin(np.pi * np.clip((u - 0.3) / 0.4, 0.0, 1.0)) ** 2 * np.sign(u - 0.5) * 2.0
    return x, v, 0.5 * np.clip((u - 0.3) / 0.4, 0.0, 1.0)


@pytest.mark.parametrize("suffix", [".obj", ".ply"])
def test_overhangs_and_holes_are_refused_naming_the_file(tmp_path, suffix):
    u, v = np.meshgrid(np.linspace(0.0, 1.0, 81), np.linspace(0.0, 0.5, 11))
    x, y, z = fold(u, v)
    assert (np.diff(x, axis=1) < 0).any()  # the surface does run back over itself
    path = write_mesh(tmp_path / f"ledge{suffix}", np.column_stack([x.ravel(), y.ravel(), z.ravel()]),
                      grid_triangles(81, 11))
    with pytest.raises(ValueError, match=rf"ledge{suffix}: the mesh is not a height field: at \d+ of \d+ grid nodes"):
        read_height_grid(path, 0.02)
    # a closed solid (the top and the bottom of a slab) is no height field either
    points, triangles, _ = surface_mesh(plane, (0.0, 1.0), (0.0, 0.5), 0.1)
    bottom = points - [0.0, 0.0, 0.2]
    slab = write_mesh(tmp_path / f"slab{suffix}", np.concatenate([points, bottom]),
                      np.concatenate([triangles, triangles[:, ::-1] + len(points)]))
    with pytest.raises(ValueError, match=r"not a height field.*closed solid"):
        read_height_grid(slab, 0.05)
    # a hole: the triangles over 0.3 < x < 0.6, 0.2 < y < 0.3 left out
    centres = points[triangles].mean(axis=1)
    inside = (np.abs(centres[:, 0] - 0.45) < 0.15) & (np.abs(centres[:, 1] - 0.25) < 0.05)
    holed = write_mesh(tmp_path / f"holed{suffix}", points, triangles[~inside])
    with pytest.raises(ValueError, match=rf"holed{suffix}: 33 of 861 grid nodes have no height \(the mesh does not "
                                         r"cover them\), e.g. row 9, column 13 at \(x, y\) \(0.325, 0.225\).*'nearest'"):
        read_height_grid(holed, 0.025)
    # the fill rule: each uncovered node takes the height of the nearest covered one (brute force)
    heights, spacing, origin = read_height_grid(holed, 0.025, fill="nearest")
    xs, ys = np.meshgrid(origin[0] + 0.025 * np.arange(heights.shape[1]), origin[1] + 0.025 * np.arange(heights.shape[0]))
    exact = plane(xs, ys)
    covered = np.abs(heights - exact) < 1e-9
    filled = ~covered
    assert 4 <= filled.sum() < 40
    nodes = np.column_stack([xs.ravel(), ys.ravel()])
    distance = np.linalg.norm(nodes[filled.ravel()][:, None] - nodes[covered.ravel()][None], axis=2)
    nearest = distance.min(axis=1)
    ties = np.abs(distance - nearest[:, None]) < 1e-9  # equally near nodes: any of their heights is right
    candidates = [exact.ravel()[covered.ravel()][tie] for tie in ties]
    assert all(np.isclose(height, c).any() for height, c in zip(heights[filled], candidates))


def test_nan_in_an_array_follows_the_same_fill_rule(tmp_path):
    heights = np.arange(12.0).reshape(3, 4)
    heights[0, 3] = np.nan
    np.save(tmp_path / "gap.npy", heights)
    with pytest.raises(ValueError, match=r"gap.npy: 1 of 12 grid nodes have no height \(NaN in the array\)"):
        read_height_grid(tmp_path / "gap.npy", 0.1)
    filled, spacing, origin = read_height_grid(tmp_path / "gap.npy", (0.1, 0.5), fill="nearest")
    assert filled[0, 3] == 2.0 and spacing == (0.1, 0.5) and origin == (0.0, 0.0)  # x neighbour: 0.1 m, y: 0.5 m
    np.save(tmp_path / "inf.npy", np.where(np.isnan(heights), np.inf, heights))
    with pytest.raises(ValueError, match="inf.npy: the height map holds inf"):
        read_height_grid(tmp_path / "inf.npy", 0.1, fill="nearest")


def test_a_mesh_grid_above_the_memory_budget_is_refused_before_it_is_allocated(tmp_path):
    from riverstudy.budget import MemoryBudgetError

    points, triangles, _ = surface_mesh(plane, (0.0, 1.0), (0.0, 1.0), 0.5)
    path = write_obj(tmp_path / "plane.obj", points, triangles)
    with pytest.raises(MemoryBudgetError, match=r"plane.obj: the grid of 100,001 x 100,001 nodes.*above the memory "
                                                r"budget study.memory_budget_mb = 100 MB; lower the node count \(raise terrain.height_map.spacing"):
        read_height_grid(path, 1e-5, memory_budget=100.0)
    assert read_height_grid(path, 0.01, memory_budget=100.0)[0].shape == (101, 101)


def test_mesh_files_that_are_no_surface_are_named(tmp_path):
    (tmp_path / "heights.xyz").write_text("0 0 0\n")
    with pytest.raises(ValueError, match=r"heights.xyz: height map format '.xyz' is not allowed; allowed: .npy, .png, "
                                         r"\.obj, \.ply, \.tif, \.tiff"):
        read_height_grid(tmp_path / "heights.xyz", 0.1)
    (tmp_path / "points.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\n")
    with pytest.raises(ValueError, match="points.obj: the mesh has no"):
        read_height_grid(tmp_path / "points.obj", 0.1)
    points, triangles, _ = surface_mesh(plane, (0.0, 1.0), (0.0, 1.0), 0.5)
    path = write_obj(tmp_path / "plane.obj", points, triangles)
    with pytest.raises(ValueError, match=r"plane.obj: a mesh terrain needs the grid spacing"):
        read_height_grid(path)
    write_ply(tmp_path / "bad.ply", points, np.where(triangles == 8, 9, triangles))
    with pytest.raises(ValueError, match=r"bad.ply: a face names vertex 9, outside the 9 vertices"):
        read_height_grid(tmp_path / "bad.ply", 0.1)


# ------------------------------------------------------------------------------- GeoTIFF
def test_geotiff_heights_and_georeferencing(tmp_path):
    pixel, west, north = 0.02, 500_100.0, 4_200_040.0
    rows, columns = 30, 50
    centres_x = west + pixel * (np.arange(columns) + 0.5)
    centres_y = north - pixel * (np.arange(rows) + 0.5)  # row 0 is the northern edge
    local = lambda x, y: bump(x - west, y - (north - 0.6))  # noqa: E731 (the bump in the raster's corner)
    values = local(*np.meshgrid(centres_x, centres_y))
    path = write_geotiff(tmp_path / "dem.tif", values, west, north, pixel)
    heights, spacing, origin = read_height_grid(path)
    assert spacing == (pixel, pixel)
    assert origin == pytest.approx((west + pixel / 2, north - pixel * (rows - 0.5)), abs=1e-9)  # south-west centre
    xs, ys = origin[0] + pixel * np.arange(columns), origin[1] + pixel * np.arange(rows)
    np.testing.assert_allclose(xs, centres_x, rtol=0, atol=1e-9)  # metres in UTM: rounding at 1e-10
    np.testing.assert_allclose(ys, centres_y[::-1], rtol=0, atol=1e-9)
    np.testing.assert_array_equal(heights, values[::-1])  # the pixels themselves, rows along +y
    # the config's spacing and origin win over the georeferencing
    _, spacing, origin = read_height_grid(path, 0.5, (1.0, 2.0))
    assert spacing == (0.5, 0.5) and origin == (1.0, 2.0)
    # a terrain through from_files, as the config section builds it
    terrain = HeightMapTerrain.from_files(path)
    np.testing.assert_array_equal(terrain.heights, heights)
    assert terrain.spacing == (pixel, pixel) and tuple(terrain.origin) == read_height_grid(path)[2]
    # and through the stage, without --spacing: the georeferencing is the grid
    from riverstudy.cli import main
    from riverstudy.terrain.generate import load_terrain

    pd.DataFrame({"x": [west + 0.1, west + 0.9], "y": [north - 0.3, north - 0.3]}).to_csv(tmp_path / "c.csv",
                                                                                         index=False)
    assert main(["terrain-import", "--config", str(TINY), "--heights", str(path), "--centerline",
                 str(tmp_path / "c.csv"), "--halfwidth", "0.1", "--out", str(tmp_path / "dem.h5")]) == 0
    stored = load_terrain(tmp_path / "dem.h5")
    np.testing.assert_array_equal(stored.heights, heights)
    assert stored.spacing == (pixel, pixel) and tuple(stored.origin) == tuple(terrain.origin)


def test_geotiff_nodata_rotation_and_degrees_are_refused(tmp_path):
    pytest.importorskip("rasterio", reason=NO_RASTERIO)
    from rasterio.transform import Affine

    values = np.arange(20.0).reshape(4, 5)
    values[1, 2] = -9999.0
    path = write_geotiff(tmp_path / "gaps.tif", values, 0.0, 4.0, 1.0, nodata=-9999.0)
    with pytest.raises(ValueError, match=r"gaps.tif: 1 of 20 grid nodes have no height \(the raster's nodata\)"):
        read_height_grid(path)
    heights, _, _ = read_height_grid(path, fill="nearest")
    flipped = values[::-1]  # rows south to north; the gap is row 2, column 2; four neighbours at 1 pixel
    assert heights[2, 2] in {flipped[1, 2], flipped[3, 2], flipped[2, 1], flipped[2, 3]}
    np.testing.assert_array_equal(np.delete(heights.ravel(), 12), np.delete(flipped.ravel(), 12))
    rotated = write_geotiff(tmp_path / "rotated.tif", values, 0, 0, 1, transform=Affine(1.0, 0.2, 0.0, 0.1, -1.0, 4.0))
    with pytest.raises(ValueError, match=r"rotated.tif: the raster is not north-up"):
        read_height_grid(rotated)
    degrees = write_geotiff(tmp_path / "degrees.tif", values, 10.0, 45.0, 0.001, crs="EPSG:4326")
    with pytest.raises(ValueError, match=r"degrees.tif: the raster is in geographic coordinates"):
        read_height_grid(degrees)


# --------------------------------------------------------------------- config and stage
def test_the_config_section_takes_meshes_and_geotiffs(tmp_path):
    from riverstudy.terrain.from_config import terrain_from_config

    section = load_schema()["properties"]["terrain"]["properties"]["height_map"]["properties"]["fill"]
    assert tuple(section["enum"]) == FILL_RULES and section["default"] == FILL_RULES[0]  # the CLI's choices
    pd.DataFrame({"x": [0.0, 1.0], "y": [0.0, 0.0]}).to_csv(tmp_path / "line.csv", index=False)
    points, triangles, _ = surface_mesh(plane, (0.0, 1.0), (-0.5, 0.5), 0.05)
    write_obj(tmp_path / "base.obj", points, triangles)
    write_ply(tmp_path / "carved.ply", points + [0.0, 0.0, 0.01], triangles)
    xs, ys = np.arange(0.0, 1.0 + 1e-9, 0.1), np.arange(0.5, -0.5 - 1e-9, -0.1)  # pixel centres, north first
    write_geotiff(tmp_path / "surveyed.tif", plane(*np.meshgrid(xs, ys)), -0.05, 0.55, 0.1)
    line = str(tmp_path / "line.csv")
    config = validate_config({"study": {"name": "scene"},
                              "terrain": {"height_map": {"heights": str(tmp_path / "base.obj"), "spacing": 0.04,
                                                         "origin": [0.0, -0.5], "centerline": line, "halfwidth": 0.1}},
                              "deformations": {"carved": {"height_map": {"heights": str(tmp_path / "carved.ply"),
                                                                         "centerline": line}},
                                               "surveyed": {"height_map": {"heights": str(tmp_path / "surveyed.tif"),
                                                                           "centerline": line}}}})
    base, carved = terrain_from_config(config, "base"), terrain_from_config(config, "carved")
    for terrain, lift in ((base, 0.0), (carved, 0.01)):  # the mesh deformation takes the base's grid
        assert terrain.spacing == (0.04, 0.04) and tuple(terrain.origin) == (0.0, -0.5)
        assert terrain.heights.shape == (26, 26)
        np.testing.assert_allclose(terrain.heights - lift, plane(*np.meshgrid(terrain.xs, terrain.ys)), atol=1e-9)
    surveyed = terrain_from_config(config, "surveyed")  # spacing and origin from its georeferencing
    assert surveyed.spacing == pytest.approx((0.1, 0.1)) and tuple(surveyed.origin) == pytest.approx((0.0, -0.5))
    np.testing.assert_allclose(surveyed.height(0.33, 0.21), plane(0.33, 0.21), atol=1e-9)  # bilinear on a plane
    # its own section's spacing wins over the georeferencing
    config["deformations"]["surveyed"]["height_map"]["spacing"] = 0.05
    assert terrain_from_config(config, "surveyed").spacing == (0.05, 0.05)
    with pytest.raises(ConfigError, match="fill"):
        validate_config({"study": {"name": "s"}, "terrain": {"height_map": dict(
            config["terrain"]["height_map"], fill="zero")}})


def mesh_scene(folder: Path, name: str, shift: float, suffix: str):
    """The valley of test_heightmap as a jittered triangle mesh, and its centerline."""
    points, triangles, longest = surface_mesh(lambda x, y: valley(shift, x, y), (0.0, 2.0), (-0.5, 0.5), 0.02,
                                              np.random.default_rng(5))
    mesh = write_mesh(folder / f"{name}{suffix}", points, triangles)
    x = np.linspace(0.0, 2.0, 400)
    pd.DataFrame({"x": x, "y": shift + 0.05 * np.sin(2.0 * x)}).to_csv(folder / f"{name}.csv", index=False)
    return mesh, folder / f"{name}.csv", longest


def test_mesh_terrain_pair_and_ply_cache_through_terrain_import_and_methods_a_b_c(tmp_path):
    """An OBJ base and a PLY deformed terrain imported by the stage, a PLY particle cache read in,
    methods A, B, C and the correction (A+) run on them from Python, the result written back."""
    from riverstudy.cli import main
    from riverstudy.io.formats import read_frames, write_frames
    from riverstudy.io.particles import Frame
    from riverstudy.terrain.generate import load_terrain

    terrains = {}
    for name, shift, suffix in (("base", 0.0, ".obj"), ("moved", 0.08, ".ply")):
        mesh, centerline, longest = mesh_scene(tmp_path, name, shift, suffix)
        assert main(["terrain-import", "--config", str(TINY), "--heights", str(mesh), "--spacing", "0.025",
                     "--centerline", str(centerline), "--halfwidth", str(HALFWIDTH), "--emitter-s", "0.2",
                     "--out", str(tmp_path / f"{name}.h5")]) == 0
        terrains[name] = load_terrain(tmp_path / f"{name}.h5")
    base, moved = terrains["base"], terrains["moved"]
    assert isinstance(moved, HeightMapTerrain) and moved.spacing == (0.025, 0.025) and moved.emitter.s == 0.2
    xs, ys, heights = moved.grid()
    assert tuple(moved.origin) == (0.0, -0.5) and xs[-1] == pytest.approx(2.0) and ys[-1] == pytest.approx(0.5)
    # linear in triangles of longest edge d: within the channel and on the plain the error is at most
    # M d^2 / 2 (M about 2 D / W^2, the parabola's curvature, plus 2 % for the meander); at the banks,
    # where the slope jumps by 2 D / W, at most that jump times d / 2
    x, y = np.meshgrid(xs, ys)
    error = np.abs(heights - valley(0.08, x, y))
    at_banks = np.abs(np.abs(y - 0.08 - 0.05 * np.sin(2.0 * x)) - HALFWIDTH) < longest
    assert error[~at_banks].max() <= 1.02 * 2 * DEPTH / HALFWIDTH ** 2 * longest ** 2 / 2
    assert error[at_banks].max() <= 2 * DEPTH / HALFWIDTH * longest / 2
    # a particle cache of two frames as per-frame PLY files, as a user's simulator writes them
    rng = np.random.default_rng(9)
    cache = [Frame(0.1 * k, water_in_channel(base, rng, 1200), np.tile([0.2, 0.0, 0.0], (1200, 1)),
                   np.full(1200, 1000.0), np.arange(1200)) for k in range(2)]
    write_frames(tmp_path / "cache", cache, "ply", 0.005)
    frames = read_frames(tmp_path / "cache").frames
    water = frames[0].positions
    a = methods.deform_field(frames, (base, moved), methods.FieldSettings.defaults(lattice_spacing=0.03,
                                                                                   correspondences=3000))
    p0, p1 = a.correspondences
    np.testing.assert_allclose(p1[:, 1] - p0[:, 1], 0.08, atol=1e-6)  # equal (s, n): the channel's shift
    np.testing.assert_allclose(p1[:, 2], moved.height(p1[:, 0], p1[:, 1]))  # on the resampled mesh
    shift = a.frames[0].positions - water
    assert abs(np.median(shift[:, 1]) - 0.08) < 0.01 and np.abs(np.median(shift[:, [0, 2]], axis=0)).max() < 0.01
    target = [water_in_channel(moved, rng, 500) for _ in frames]
    b = methods.deform_pca(frames, target, reference_radius=0.005, target_radius=0.008,
                           reference_centerline=base.centerline, target_centerline=moved.centerline,
                           settings=methods.PcaSettings.defaults(groups=6))
    c = methods.deform_transfer(frames, [{"positions": t, "time": f.time} for t, f in zip(target, frames)],
                                reference_radius=0.005, target_radius=0.008,
                                settings=methods.TransferSettings.defaults(plan_stride=1))
    for result in (b, c):
        assert abs(np.median(result.frames[0].positions[:, 1] - water[:, 1]) - 0.08) < 0.01
    corrected = methods.correct(a.frames, moved, 0.005)  # A+ on the mesh terrain
    positions = corrected.frames[0].positions
    assert (positions[:, 2] >= moved.height(positions[:, 0], positions[:, 1]) + 0.005 - 1e-9).all()
    write_frames(tmp_path / "A", corrected.frames, "ply", 0.005)  # back in the cache's format
    back = read_frames(tmp_path / "A")
    assert back.format == "ply" and len(back.frames) == 2
    np.testing.assert_allclose(back.frames[1].positions, corrected.frames[1].positions, atol=1e-6)


def test_geotiff_without_rasterio_names_the_extra(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "rasterio", None)  # import rasterio fails as where it is not installed
    (tmp_path / "dem.tif").write_bytes(b"II*\x00")
    with pytest.raises(ImportError, match=r"dem.tif: GeoTIFF height maps need rasterio: pip install -e \"\.\[geo\]\""):
        read_height_grid(tmp_path / "dem.tif")
