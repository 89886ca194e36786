"""Off-screen pyvista renders of terrains and water (Figures 6 and 7)."""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from riverstudy.io.atomic import atomic_output

TERRAIN_COLOR = "#b8a47e"
WATER_COLOR = "#3a7bd5"


@dataclass
class Panel:
    """One view: a terrain mesh, optionally a water surface mesh or water points, a title."""

    title: str
    terrain: object  # pyvista.PolyData
    water: object | None = None  # pyvista.PolyData surface
    points: np.ndarray | None = None  # (N, 3) particle centres, drawn as spheres
    point_size: float = 3.0


def _camera(plotter, bounds: np.ndarray) -> None:
    """Oblique view from downstream-left, the same for every panel so panels compare."""
    center = bounds.mean(axis=0)
    extent = float(np.linalg.norm(bounds[1] - bounds[0]))
    plotter.camera.focal_point = center
    plotter.camera.position = center + extent * np.array([0.55, -0.75, 0.6])
    plotter.camera.up = (0.0, 0.0, 1.0)


def _draw(plotter, panel: Panel, bounds: np.ndarray) -> None:
    plotter.add_mesh(panel.terrain, color=TERRAIN_COLOR, smooth_shading=True, ambient=0.25)
    if panel.water is not None and panel.water.n_points > 0:
        plotter.add_mesh(panel.water, color=WATER_COLOR, smooth_shading=True, specular=0.6, opacity=0.92)
    if panel.points is not None and len(panel.points):
        plotter.add_points(np.asarray(panel.points), color=WATER_COLOR, point_size=panel.point_size,
                           render_points_as_spheres=True)
    if panel.title:
        plotter.add_text(panel.title, font_size=11, color="black")
    _camera(plotter, bounds)


def render_panels(path: str | os.PathLike, panels: list[Panel], shape: tuple[int, int],
                  panel_size=(800, 560)) -> None:
    """Render panels side by side (rows x columns) into one PNG, all with the same camera."""
    import pyvista as pv

    pv.OFF_SCREEN = True
    rows, columns = shape
    plotter = pv.Plotter(off_screen=True, shape=shape,
                         window_size=[panel_size[0] * columns, panel_size[1] * rows], border=False)
    plotter.set_background("white")
    bounds = np.array([np.asarray(p.terrain.bounds).reshape(3, 2).T for p in panels])
    common = np.array([bounds[:, 0].min(axis=0), bounds[:, 1].max(axis=0)])
    for index, panel in enumerate(panels):
        plotter.subplot(index // columns, index % columns)
        _draw(plotter, panel, common)
    with atomic_output(path) as tmp:
        plotter.screenshot(str(tmp))
    plotter.close()


def render_scene(path: str | os.PathLike, terrain_mesh, title: str = "", window_size=(1200, 800)) -> None:
    """A single panel (terrain renders)."""
    render_panels(path, [Panel(title, terrain_mesh)], (1, 1), panel_size=tuple(window_size))
