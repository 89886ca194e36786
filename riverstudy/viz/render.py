"""Off-screen pyvista renders of terrains and water (Figures 6 and 7)."""

from __future__ import annotations

import os

import numpy as np

from riverstudy.io.atomic import atomic_output

TERRAIN_COLOR = "#b8a47e"
WATER_COLOR = "#3a7bd5"


def _plotter(window_size):
    import pyvista as pv

    pv.OFF_SCREEN = True
    plotter = pv.Plotter(off_screen=True, window_size=list(window_size))
    plotter.set_background("white")
    return plotter


def _camera(plotter, bounds: np.ndarray) -> None:
    """Oblique view from downstream-left, the same for every panel so panels compare."""
    center = bounds.mean(axis=0)
    extent = float(np.linalg.norm(bounds[1] - bounds[0]))
    plotter.camera.focal_point = center
    plotter.camera.position = center + extent * np.array([-0.55, -0.75, 0.65])
    plotter.camera.up = (0.0, 0.0, 1.0)


def render_scene(path: str | os.PathLike, terrain_mesh, water=None, title: str = "",
                 window_size=(1200, 800), bounds: np.ndarray | None = None,
                 water_points: np.ndarray | None = None, point_size: float = 3.0) -> None:
    """Render a terrain mesh with an optional water surface mesh or point cloud to PNG."""
    plotter = _plotter(window_size)
    plotter.add_mesh(terrain_mesh, color=TERRAIN_COLOR, smooth_shading=True, ambient=0.25)
    if water is not None and water.n_points > 0:
        plotter.add_mesh(water, color=WATER_COLOR, smooth_shading=True, specular=0.6, opacity=0.92)
    if water_points is not None and len(water_points):
        plotter.add_points(water_points, color=WATER_COLOR, point_size=point_size,
                           render_points_as_spheres=True)
    if title:
        plotter.add_text(title, font_size=12, color="black")
    _camera(plotter, np.asarray(terrain_mesh.bounds).reshape(3, 2).T if bounds is None else bounds)
    with atomic_output(path) as tmp:
        plotter.screenshot(str(tmp))
    plotter.close()
