"""Off-screen pyvista renders of terrains and water (Figures 6 and 7).

A render is shown at the write-up's text width (about 17 cm): its text is sized from the
image's total width (``FONT_SHARE``), and the first panel carries a flow arrow and a scale bar
(``SceneMarks``) so that direction and size read off the picture.
"""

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
TITLE_BAND = 0.12  # least top fraction of a panel kept free of the scene for its title (more for long titles)
FONT_SHARE = 0.0082  # VTK font size / image width: text of about 8 pt at a 17 cm text width
MARK_COLOR = "#b0202a"
RELIEF = "relief"  # optional terrain point data; "height" is used otherwise
CAMERA_DIRECTION = np.array([0.3, -1.0, 0.85])  # from the right bank, a little downstream, above
SPHERE_RESOLUTION = 10  # glyph sphere facets for drawn particles: round enough at figure scale


@dataclass(frozen=True)
class SceneMarks:
    """What a scene's first panel shows besides the scene: a flow arrow from ``flow_start`` along
    ``flow_direction`` (unit, world), and a scale bar of ``scale_length`` metres from
    ``scale_start`` along ``scale_direction``, both of length in world units, labelled."""

    flow_start: np.ndarray
    flow_direction: np.ndarray
    flow_length: float
    scale_start: np.ndarray
    scale_direction: np.ndarray
    scale_length: float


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


def _camera(plotter, points: np.ndarray, aspect: float, band: float = TITLE_BAND) -> None:
    """Oblique view fitted to ``points`` (the terrains) below the title band (``band`` of the
    panel's height), the same for every panel."""
    up = np.array([0.0, 0.0, 1.0])
    view_angle = 24.0
    # fit into the panel below the title band, then move the view up so the band stays free
    scene_tan = np.tan(np.radians(view_angle) / 2.0) * (1.0 - band)
    scene_angle = float(np.degrees(2.0 * np.arctan(scene_tan)))
    center, distance = fit_view(points, CAMERA_DIRECTION, up, scene_angle, aspect / (1.0 - band))
    direction = CAMERA_DIRECTION / np.linalg.norm(CAMERA_DIRECTION)
    right = np.cross(-direction, up)
    screen_up = np.cross(right / np.linalg.norm(right), -direction)
    center = center + screen_up * distance * np.tan(np.radians(view_angle) / 2.0) * band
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


def _draw_marks(plotter, marks: SceneMarks, font_size: int) -> None:
    """The flow arrow and the scale bar, each labelled."""
    import pyvista as pv

    arrow = pv.Arrow(start=marks.flow_start, direction=marks.flow_direction, scale=marks.flow_length,
                     tip_length=0.3, tip_radius=0.14, shaft_radius=0.05)
    plotter.add_mesh(arrow, color=MARK_COLOR, ambient=0.4, diffuse=0.7)
    end = marks.scale_start + marks.scale_direction * marks.scale_length
    bar = pv.Tube(pointa=marks.scale_start, pointb=end, radius=0.025 * marks.scale_length, n_sides=12)
    plotter.add_mesh(bar, color="black", ambient=0.5)
    for cap in (marks.scale_start, end):
        tick = pv.Tube(pointa=cap, pointb=cap + np.array([0.0, 0.0, 0.12 * marks.scale_length]),
                       radius=0.018 * marks.scale_length, n_sides=8)
        plotter.add_mesh(tick, color="black", ambient=0.5)
    label_options = dict(font_size=int(round(1.5 * font_size)), show_points=False, shape_color="white", shape_opacity=0.75,
                         always_visible=True, text_color="black", bold=False, margin=2)
    lift = np.array([0.0, 0.0, 0.25 * marks.scale_length])
    plotter.add_point_labels([0.5 * (marks.scale_start + end) + lift], [f"{marks.scale_length:g} m"],
                             **label_options)
    plotter.add_point_labels([marks.flow_start + marks.flow_direction * marks.flow_length * 0.5 + lift], ["flow"],
                             **label_options)


def _draw(plotter, panel: Panel, view_points: np.ndarray, font_size: int, colouring, aspect: float,
          band: float = TITLE_BAND, marks: SceneMarks | None = None) -> None:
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
    if marks is not None:
        _draw_marks(plotter, marks, font_size)
    if panel.title:
        plotter.add_text(panel.title, position="upper_left", font_size=font_size, color="black")
    _camera(plotter, view_points, aspect, band)


def text_size(image_width: int) -> int:
    """Font size (pixels) of a render ``image_width`` pixels wide shown at the text width."""
    return max(12, int(round(FONT_SHARE * image_width)))


def title_band(panels: list[Panel], font_size: int, panel_height: int) -> float:
    """The top fraction of a panel its title needs (at least ``TITLE_BAND``)."""
    lines = max((panel.title.count("\n") + 1 for panel in panels if panel.title), default=0)
    return float(min(0.35, max(TITLE_BAND, (lines * 1.45 * font_size + 0.6 * font_size) / panel_height)))


def render_panels(path: str | os.PathLike, panels: list[Panel], shape: tuple[int, int],
                  panel_size=(800, 560), view_points: np.ndarray | None = None,
                  metadata: dict[str, str] | None = None, marks: SceneMarks | None = None) -> None:
    """Render panels side by side (rows x columns) into one PNG, all with the same camera.

    The camera is fitted to ``view_points`` (default: every terrain vertex), e.g. the channel
    band, so the river rather than the whole floodplain fills the panels. ``marks`` (flow arrow,
    scale bar) go into the first panel. ``metadata`` (``viz.metadata.figure_metadata``) goes
    into the PNG's text chunks.
    """
    import pyvista as pv

    pv.OFF_SCREEN = True
    rows, columns = shape
    if len(panels) > rows * columns:
        raise ValueError(f"{len(panels)} panels do not fit a {rows} x {columns} layout")
    bounds = np.array([np.asarray(p.terrain.bounds).reshape(3, 2).T for p in panels])
    common = np.array([bounds[:, 0].min(axis=0), bounds[:, 1].max(axis=0)])
    font_size = text_size(panel_size[0] * columns)
    band = title_band(panels, font_size, panel_size[1])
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
            _draw(plotter, panel, view_points, font_size, colouring, panel_size[0] / panel_size[1], band,
                  marks if index == 0 else None)
        with atomic_output(path) as tmp:
            plotter.screenshot(str(tmp))
            if metadata:
                write_png_metadata(tmp, metadata)
    finally:
        plotter.close()


def render_scene(path: str | os.PathLike, terrain_mesh, title: str = "", window_size=(1200, 800),
                 metadata: dict[str, str] | None = None, marks: SceneMarks | None = None) -> None:
    """A single panel (terrain renders)."""
    render_panels(path, [Panel(title, terrain_mesh)], (1, 1), panel_size=tuple(window_size), metadata=metadata,
                  marks=marks)
