"""Figures 6 and 7: frame choice, camera framing, water visible, outputs and errors of the CLI."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from PIL import Image

from riverstudy.cli import main
from riverstudy.config import load_config
from riverstudy.io.particles import ParticleSequenceReader
from riverstudy.terrain.from_config import terrain_from_config
from riverstudy.terrain.generate import save_terrain
from riverstudy.viz import scenes
from riverstudy.viz.render import TITLE_BAND, _camera
from tests.unit.figure_data import channel_water, write_sequence

TINY = Path(__file__).resolve().parents[2] / "workflows" / "config" / "tiny.yaml"
PANEL = (160, 112)


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    root = tmp_path_factory.mktemp("scenes")
    raw = yaml.safe_load(TINY.read_text())
    raw["render"] = {"window_size": list(PANEL), "surface_resolution": 1.0}
    (root / "config.yaml").write_text(yaml.safe_dump(raw))
    config = load_config(root / "config.yaml")
    base = terrain_from_config(config, "base")
    bend = terrain_from_config(config, "bend")
    save_terrain(base, root / "T0.h5", config)
    save_terrain(bend, root / "T1.h5", config)
    high, low = config["simulation"]["resolutions"]["high"], config["simulation"]["resolutions"]["low"]
    depth = 0.06
    for name, terrain, radius in (("ref", base, high), ("target", bend, low), ("A", bend, high), ("B", bend, high),
                                  ("truth", bend, high), ("Bflow", bend, high)):
        water = channel_water(terrain, radius, depth)
        write_sequence(root / f"{name}.h5", [water[::2], water], radius)  # frame 1 (the last) is full
    return root, config


def _arguments(root: Path, **override) -> list[str]:
    files = {"--base-terrain": "T0.h5", "--deformed-terrain": "T1.h5", "--reference": "ref.h5",
             "--target": "target.h5", "--method-a": "A.h5", "--method-b": "B.h5", "--truth": "truth.h5",
             "--fig6": "fig6.png", "--fig7": "fig7.png"} | override
    arguments = ["figure-scenes", "--config", str(root / "config.yaml")]
    for key, value in files.items():
        arguments += [key, str(root / value)]
    return arguments


def _water_fraction(image: np.ndarray) -> float:
    """Share of pixels in the water's blue (terrain colours are browns and greens)."""
    r, g, b = (image[..., k].astype(int) for k in range(3))
    return float(np.mean((b > r + 60) & (b > g + 15)))


def _panels(path, rows, columns) -> list[np.ndarray]:
    image = np.asarray(Image.open(path).convert("RGB"))
    height, width = image.shape[0] // rows, image.shape[1] // columns
    return [image[i * height:(i + 1) * height, j * width:(j + 1) * width] for i in range(rows) for j in range(columns)]


def test_frame_index_counts_from_the_end_and_checks_the_range():
    assert scenes.frame_index(-1, 5) == 4
    assert scenes.frame_index(0, 5) == 0
    assert scenes.frame_index(-5, 5) == 0
    with pytest.raises(ValueError, match="render.frame = 5 .*run.h5"):
        scenes.frame_index(5, 5, "run.h5")
    with pytest.raises(ValueError, match="render.frame = -6"):
        scenes.frame_index(-6, 5)


def test_grid_shape():
    assert [scenes.grid_shape(n) for n in (1, 3, 4, 5, 6, 7, 9)] == [(1, 1), (1, 3), (2, 2), (2, 3), (2, 3), (3, 3),
                                                                  (3, 3)]


def test_camera_frames_the_points_below_the_title_band():
    import pyvista as pv

    rng = np.random.default_rng(3)
    points = rng.uniform([0, -0.4, 0], [3.0, 0.4, 0.2], (500, 3))
    width, height = 300, 200
    plotter = pv.Plotter(off_screen=True, window_size=[width, height])
    plotter.add_points(points)
    _camera(plotter, points, width / height)
    plotter.render()
    renderer = plotter.renderer
    display = []
    for point in points:
        renderer.SetWorldPoint(*point, 1.0)
        renderer.WorldToDisplay()
        display.append(renderer.GetDisplayPoint()[:2])
    plotter.close()
    display = np.array(display)
    top = height * (1.0 - TITLE_BAND)
    assert display[:, 0].min() >= -1 and display[:, 0].max() <= width + 1
    assert display[:, 1].min() >= -1 and display[:, 1].max() <= top + 1
    # tight: the points fill the free area in at least one direction (up to the margin)
    fill = max(np.ptp(display[:, 0]) / width, np.ptp(display[:, 1]) / top)
    assert fill > 0.9


def test_figures_are_written_with_water_visible(study, monkeypatch):
    root, _ = study
    reads = []
    original = ParticleSequenceReader.frame

    def counting(self, index):
        reads.append((self.path.name, index))
        return original(self, index)

    monkeypatch.setattr(ParticleSequenceReader, "frame", counting)
    assert main(_arguments(root) + ["--extra", f"B-flow={root / 'Bflow.h5'}"]) == 0
    # one frame of each file, the last (render.frame = -1)
    assert sorted(reads) == sorted((name, 1) for name in ("ref.h5", "target.h5", "A.h5", "B.h5", "truth.h5",
                                                          "Bflow.h5"))
    fig6, fig7 = Image.open(root / "fig6.png"), Image.open(root / "fig7.png")
    assert fig6.size == (2 * PANEL[0], 2 * PANEL[1])
    assert fig7.size == (2 * PANEL[0], 2 * PANEL[1])  # four panels: 2 x 2
    assert fig7.text["stage"] == "figure-scenes" and "tiny" in fig7.text["config"]
    terrain_a, reference, terrain_c, target = (_water_fraction(p) for p in _panels(root / "fig6.png", 2, 2))
    assert terrain_a < 1e-3 and terrain_c < 1e-3
    assert reference > 0.01 and target > 0.01
    for panel in _panels(root / "fig7.png", 2, 2):
        assert _water_fraction(panel) > 0.01


def test_bad_inputs_write_nothing(study, tmp_path):
    root, _ = study
    outputs = {"--fig6": str(tmp_path / "f6.png"), "--fig7": str(tmp_path / "f7.png")}
    assert main(_arguments(root, **outputs) + ["--extra", "no-path"]) == 2
    assert main(_arguments(root, **outputs, **{"--truth": "missing.h5"})) == 2
    raw = yaml.safe_load((root / "config.yaml").read_text())
    raw["render"]["frame"] = 7
    (tmp_path / "late.yaml").write_text(yaml.safe_dump(raw))
    late = _arguments(root, **outputs)
    late[late.index("--config") + 1] = str(tmp_path / "late.yaml")
    assert main(late) == 2
    assert not list(tmp_path.glob("*.png"))
