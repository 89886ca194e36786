"""Off-screen pyvista renders of terrains and water (Figures 6 and 7)."""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from riverstudy.io.atomic import atomic_output
from riverstudy.viz.metadata import write_png_metadata

TERRAIN_COLOR = "#b8a47e"
WATER_COLOR = "#3a80dc"
# Terrain shaded by relief (height above the floodplain): dark wet sand in the channel bed,
# light sand up the banks, grass on the floodplain. (position in [0, 1], colour); the relief
# range is [-deepest, RELIEF_TOP * deepest], so the floodplain (relief 0) sits at 1 / (1 + RELIEF_TOP).
RELIEF_TOP = 0.1
TERRAIN_COLORS = [(0.0, "#5a4732"), (0.45, "#8f7752"), (0.82, "#cdb98d"), (0.885, "#b7bd83"),
                  (0.91, "#9bb06c"), (1.0, "#86a05c")]
TITLE_BAND = 0.12  # top fraction of a panel kept free of the scene for its title
RELIEF = "relief"  # optional terrain point data; "height" is used otherwise
CAMERA_DIRECTION = np.array([0.3, -1.0, 0.85])  # from the right bank, a little downstream, above
SPHERE_RESOLUTION = 10  # glyph sphere facets for drawn particles: round enough at figure scale


@dataclass
class Panel:
    """One view: a terrain mesh, optionally a water surface mesh or water points, a title.

    ``point_radius`` draws the points as spheres of that world radius (the particles' own size,
    so low- and high-resolution water look like what they are); otherwise as screen-space
    spheres of ``point_size`` pixels.
    """

    title: str
    terrain: object  # pyvista.PolyData
    water: object | None = None  # pyvista.PolyData surface
    points: np.ndarray | None = None  # (N, 3) particle centres, drawn as spheres
    point_size: float = 3.0
    point_radius: float | None = None


def _terrain_colormap():
    from matplotlib.colors import LinearSegmentedColormap

    return LinearSegmentedColormap.from_list("riverbank", TERRAIN_COLORS)


def fit_view(points: np.ndarray, direction: np.ndarray, up: np.ndarray, view_angle: float, aspect: float,
             margin: float = 1.03) -> tuple[np.ndarray, float]:
    """Focal point and camera distance along ``direction`` at which ``points`` just fill the view.

    A perspective camera at distance D from the focal point sees a point at depth D - z (z its
    offset towards the camera) within half-widths (D - z) tan(fov / 2): D is the largest such
    bound over the points (vertical field ``view_angle`` degrees, horizontal by ``aspect`` =
    width / height). The focal point centres the points' extents on screen (to first order).
    """
    direction = direction / np.linalg.norm(direction)
    right = np.cross(-direction, up)
    right /= np.linalg.norm(right)
    screen_up = np.cross(right, -direction)
    center = 0.5 * (points.min(axis=0) + points.max(axis=0))
    offsets = points - center
    x, y = offsets @ right, offsets @ screen_up
    center = center + right * 0.5 * (x.max() + x.min()) + screen_up * 0.5 * (y.max() + y.min())
    offsets = points - center
    x, y, z = offsets @ right, offsets @ screen_up, offsets @ direction
    tan_v = np.tan(np.radians(view_angle) / 2.0)
    distance = np.max(np.maximum(z + np.abs(x) / (aspect * tan_v), z + np.abs(y) / tan_v))
    return center, float(margin * distance)


def _camera(plotter, points: np.ndarray, aspect: float) -> None:
    """Oblique view fitted to ``points`` (the terrains) below the title band, the same for every panel."""
    up = np.array([0.0, 0.0, 1.0])
    view_angle = 24.0
    # fit into the panel below the title band, then move the view up so the band stays free
    scene_tan = np.tan(np.radians(view_angle) / 2.0) * (1.0 - TITLE_BAND)
    scene_angle = float(np.degrees(2.0 * np.arctan(scene_tan)))
    center, distance = fit_view(points, CAMERA_DIRECTION, up, scene_angle, aspect / (1.0 - TITLE_BAND))
    direction = CAMERA_DIRECTION / np.linalg.norm(CAMERA_DIRECTION)
    right = np.cross(-direction, up)
    screen_up = np.cross(right / np.linalg.norm(right), -direction)
    center = center + screen_up * distance * np.tan(np.radians(view_angle) / 2.0) * TITLE_BAND
    plotter.camera.focal_point = center
    plotter.camera.position = center + distance * direction
    plotter.camera.up = tuple(up)
    plotter.camera.view_angle = view_angle
    plotter.reset_camera_clipping_range()


def _sphere_glyphs(points: np.ndarray, radius: float):
    import pyvista as pv

    sphere = pv.Sphere(radius=radius, theta_resolution=SPHERE_RESOLUTION, phi_resolution=SPHERE_RESOLUTION // 2 + 1)
    return pv.PolyData(np.asarray(points, dtype=np.float64)).glyph(geom=sphere, scale=False, orient=False)


def _relief_range(panels: list[Panel], bounds: np.ndarray) -> tuple[str, tuple[float, float]] | None:
    """Terrain colour scalar shared by all panels and its range (relief: the deepest bed to just above 0)."""
    if all(RELIEF in p.terrain.point_data for p in panels):
        reach = max(float(-p.terrain.point_data[RELIEF].min()) for p in panels)
        reach = reach if reach > 0 else 1.0
        return RELIEF, (-reach, RELIEF_TOP * reach)
    if all("height" in p.terrain.point_data for p in panels):
        return "height", (float(bounds[0, 2]), float(bounds[1, 2]))
    return None


def _draw(plotter, panel: Panel, view_points: np.ndarray, font_size: int, colouring, aspect: float) -> None:
    terrain = panel.terrain
    if colouring is not None:
        scalars, clim = colouring
        plotter.add_mesh(terrain, scalars=scalars, cmap=_terrain_colormap(), clim=clim,
                         show_scalar_bar=False, smooth_shading=True, ambient=0.2, diffuse=0.85)
    else:
        plotter.add_mesh(terrain, color=TERRAIN_COLOR, smooth_shading=True, ambient=0.2, diffuse=0.85)
    if panel.water is not None and panel.water.n_points > 0:
        plotter.add_mesh(panel.water, color=WATER_COLOR, smooth_shading=True, ambient=0.15, diffuse=0.8,
                         specular=0.7, specular_power=40, opacity=0.9)
    if panel.points is not None and len(panel.points):
        if panel.point_radius:
            plotter.add_mesh(_sphere_glyphs(panel.points, panel.point_radius), color=WATER_COLOR,
                             smooth_shading=True, ambient=0.15, specular=0.5, specular_power=30)
        else:
            plotter.add_points(np.asarray(panel.points), color=WATER_COLOR, point_size=panel.point_size,
                               render_points_as_spheres=True)
    if panel.title:
        plotter.add_text(panel.title, position="upper_left", font_size=font_size, color="black")
    _camera(plotter, view_points, aspect)


def render_panels(path: str | os.PathLike, panels: list[Panel], shape: tuple[int, int],
                  panel_size=(800, 560), view_points: np.ndarray | None = None,
                  metadata: dict[str, str] | None = None) -> None:
    """Render panels side by side (rows x columns) into one PNG, all with the same camera.

    The camera is fitted to ``view_points`` (default: every terrain vertex), e.g. the channel
    band, so the river rather than the whole floodplain fills the panels. ``metadata``
    (``viz.metadata.figure_metadata``) goes into the PNG's text chunks.
    """
    import pyvista as pv

    pv.OFF_SCREEN = True
    rows, columns = shape
    if len(panels) > rows * columns:
        raise ValueError(f"{len(panels)} panels do not fit a {rows} x {columns} layout")
    bounds = np.array([np.asarray(p.terrain.bounds).reshape(3, 2).T for p in panels])
    common = np.array([bounds[:, 0].min(axis=0), bounds[:, 1].max(axis=0)])
    font_size = max(7, int(round(panel_size[1] / 42)))
    colouring = _relief_range(panels, common)
    if view_points is None:
        view_points = np.concatenate([np.asarray(p.terrain.points) for p in panels])
    plotter = pv.Plotter(off_screen=True, shape=shape,
                         window_size=[panel_size[0] * columns, panel_size[1] * rows], border=False)
    try:
        plotter.set_background("white")
        plotter.enable_anti_aliasing("ssaa")
        for index, panel in enumerate(panels):
            plotter.subplot(index // columns, index % columns)
            _draw(plotter, panel, view_points, font_size, colouring, panel_size[0] / panel_size[1])
        with atomic_output(path) as tmp:
            plotter.screenshot(str(tmp))
            if metadata:
                write_png_metadata(tmp, metadata)
    finally:
        plotter.close()


def render_scene(path: str | os.PathLike, terrain_mesh, title: str = "", window_size=(1200, 800),
                 metadata: dict[str, str] | None = None) -> None:
    """A single panel (terrain renders)."""
    render_panels(path, [Panel(title, terrain_mesh)], (1, 1), panel_size=tuple(window_size), metadata=metadata)
