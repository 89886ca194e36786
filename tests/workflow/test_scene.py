"""The whole study on a user's scene: the tiny study with its procedural terrains replaced by
height-map files and centerline CSVs (terrain.height_map, deformations.<name>.height_map),
files the test writes itself, not through the study's generator."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

from riverstudy.terrain.generate import load_terrain
from riverstudy.terrain.heightmap import HeightMapTerrain
from tests.workflow.helpers import run_workflow_api

ROOT = Path(__file__).resolve().parents[2]
SPACING = 0.02
SHIFT = 0.06  # the deformed channel runs this far to the side


def write_scene(folder: Path) -> Path:
    xs, ys = np.arange(0.0, 1.2 + 1e-9, SPACING), np.arange(-0.4, 0.4 + 1e-9, SPACING)
    x, y = np.meshgrid(xs, ys)
    for name, shift in (("base", 0.0), ("moved", SHIFT)):
        centre = shift + 0.04 * np.sin(2.5 * x)
        np.save(folder / f"{name}.npy", 0.4 - 0.03 * x - 0.1 * np.clip(1 - ((y - centre) / 0.12) ** 2, 0, None))
        line = np.linspace(0.0, 1.2, 300)
        pd.DataFrame({"x": line, "y": shift + 0.04 * np.sin(2.5 * line)}).to_csv(folder / f"{name}.csv", index=False)
    config = yaml.safe_load((ROOT / "workflows" / "config" / "tiny.yaml").read_text())
    # the paper's two methods and C, against the low-res baseline: every stage kind runs, for half the jobs
    config["study"].update(name="scene", methods=["A", "B", "C"], baselines=["low"])
    config["terrain"] = {"height_map": {"heights": "base.npy", "centerline": "base.csv", "spacing": SPACING,
                                        "origin": [0.0, -0.4], "halfwidth": 0.12, "emitter_s": 0.1,
                                        "emitter_height": 0.06, "outlet_margin": 0.1}}
    config["deformations"] = {"moved": {"height_map": {"heights": "moved.npy", "centerline": "moved.csv"}}}
    config.pop("sweeps", None)
    path = folder / "scene.yaml"
    path.write_text(yaml.safe_dump(config))
    return path


@pytest.mark.slow
def test_study_runs_on_height_map_terrains(tmp_path):
    config = write_scene(tmp_path)
    results = tmp_path / "results" / "scene"
    # targets relative to the working folder, as the rules name their outputs
    run_workflow_api(tmp_path, config, ["results/scene/tables/summary.csv", "results/scene/report/study.html"])
    moved = load_terrain(results / "terrain" / "moved.h5")
    assert isinstance(moved, HeightMapTerrain)
    np.testing.assert_array_equal(moved.heights, np.load(tmp_path / "moved.npy"))
    summary = pd.read_csv(results / "tables" / "summary.csv", comment="#")
    labels = set(summary["label"])
    assert {"moved/A", "moved/B", "moved/C", "moved/low-res", "moved/noise floor"} <= labels
    method_a = summary.set_index("label").loc["moved/A"]
    assert np.isfinite(method_a["chamfer_spacing"]) and 0.0 < method_a["iou"] <= 1.0
    assert (results / "figures" / "fig6_moved.png").stat().st_size > 10_000
    assert "moved" in (results / "report" / "study.html").read_text()


def test_terrain_rule_reads_height_field_meshes(tmp_path):
    """The terrain rule on an OBJ base and a PLY deformed terrain with a hole (filled by the
    config's rule): the study's terrain files are the meshes resampled on the configured grid."""
    from tests.unit.test_height_sources import grid_triangles, write_obj, write_ply

    xs, ys = np.arange(0.0, 1.2 + 1e-9, 0.05), np.arange(-0.4, 0.4 + 1e-9, 0.05)
    x, y = np.meshgrid(xs, ys)
    triangles = grid_triangles(len(xs), len(ys))
    for name, shift, write in (("base", 0.0, write_obj), ("moved", SHIFT, write_ply)):
        z = 0.4 - 0.03 * x + 0.2 * (y - shift)  # planes: the resampling is exact
        kept = triangles if name == "base" else triangles[np.abs(x.ravel()[triangles].mean(axis=1) - 0.6) > 0.05]
        write(tmp_path / f"{name}{'.obj' if name == 'base' else '.ply'}",
              np.column_stack([x.ravel(), y.ravel(), z.ravel()]), kept)
        pd.DataFrame({"x": [0.0, 1.2], "y": [shift, shift]}).to_csv(tmp_path / f"{name}.csv", index=False)
    config = yaml.safe_load((ROOT / "workflows" / "config" / "tiny.yaml").read_text())
    config["study"]["name"] = "scene"
    config["terrain"] = {"height_map": {"heights": "base.obj", "centerline": "base.csv", "spacing": 0.02,
                                        "halfwidth": 0.12, "emitter_s": 0.1}}
    config["deformations"] = {"moved": {"height_map": {"heights": "moved.ply", "centerline": "moved.csv",
                                                       "fill": "nearest"}}}
    config.pop("sweeps", None)
    (tmp_path / "scene.yaml").write_text(yaml.safe_dump(config))
    run_workflow_api(tmp_path, tmp_path / "scene.yaml", ["results/scene/terrain/base.h5",
                                                         "results/scene/terrain/moved.h5"])
    for name, shift in (("base", 0.0), ("moved", SHIFT)):
        terrain = load_terrain(tmp_path / "results" / "scene" / "terrain" / f"{name}.h5")
        assert isinstance(terrain, HeightMapTerrain) and terrain.spacing == (0.02, 0.02)
        assert tuple(terrain.origin) == (0.0, -0.4) and terrain.heights.shape == (41, 61)
        gx, gy = np.meshgrid(terrain.xs, terrain.ys)
        error = np.abs(terrain.heights - (0.4 - 0.03 * gx + 0.2 * (gy - shift)))
        hole = np.abs(gx - 0.6) < 0.05 - 1e-9
        assert error[~hole].max() < 1e-9
        if name == "moved":  # a filled node holds the nearest covered node's height (at most 5 cm, the
            # hole's half width, plus one 2 cm step away along x): off by the plane's x slope times that
            assert 0 < error[hole].max() <= 0.03 * (0.05 + 0.02) + 1e-9
