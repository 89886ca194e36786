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
    config["study"]["name"] = "scene"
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
    assert {"moved/A", "moved/B", "moved/noise floor"} <= labels
    method_a = summary.set_index("label").loc["moved/A"]
    assert np.isfinite(method_a["chamfer_spacing"]) and 0.0 < method_a["iou"] <= 1.0
    assert (results / "figures" / "fig6_moved.png").stat().st_size > 10_000
    assert "moved" in (results / "report" / "study.html").read_text()
