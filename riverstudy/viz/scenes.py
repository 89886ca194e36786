"""The paper's scene figures: Figure 6 (terrains, reference, target) and Figure 7 (results).

Water is drawn as the reconstructed surface (``surface.particle_surface``) over the terrain
mesh; the low-resolution target can instead be drawn as its particles at their own radius
(``render.target_style``), which shows what method B is given to work with. Only the frame
shown is read from each file.
"""

from __future__ import annotations

import logging
import math
import os
from dataclasses import dataclass

import numpy as np

from riverstudy.io.particles import ParticleSequenceReader
from riverstudy.terrain.generate import RiverTerrain, terrain_mesh
from riverstudy.viz.render import RELIEF, Panel, SceneMarks, render_panels
from riverstudy.viz.surface import particle_surface, surface_settings

log = logging.getLogger(__name__)

PANEL_LETTERS = "abcdefghijklmnopqrstuvwxyz"
# Figure 7 panel names of the study's variants (labels are the method part of 'terrain/method')
# (short: a panel's title is read at figure size; the caption says the rest)
VARIANT_NAMES = {
    "B-flow": "B-flow: groups by arc length",
    "A+": "A+: A with correction",
    "B+": "B+: B with correction",
    "C": "C: carried onto the target",
    "C+": "C+: C with correction",
    "low-res": "low-res simulation as is",
    "medium-res": "medium-res re-simulation",
}
METHOD_TITLES = ("method A: vector field", "method B: fit to the target", "ground truth: high-res on T1")


def panel_name(label: str) -> str:
    """A readable panel title for a label such as 'bend/B-flow' or 'B+' (unknown labels as given)."""
    method = label.rsplit("/", 1)[-1]
    return VARIANT_NAMES.get(method, label)


@dataclass(frozen=True)
class WaterFrame:
    """One frame of a particle file, as shown in a figure."""

    path: str
    index: int
    time: float
    positions: np.ndarray
    particle_radius: float

    def describe(self) -> str:
        return f"{len(self.positions):,} particles, r = {self.particle_radius * 1000:.3g} mm, t = {self.time:.2f} s"


def nice_length(length: float) -> float:
    """The largest of 1, 2, 5 x 10^k not above ``length`` (a scale bar's length)."""
    exponent = math.floor(math.log10(length))
    return max(step * 10.0 ** exponent for step in (1.0, 2.0, 5.0) if step * 10.0 ** exponent <= length)


def scene_marks(terrain: RiverTerrain) -> SceneMarks:
    """A flow arrow above the emitter along the channel, and a scale bar of a round length
    (about a fifth of the terrain) on the floodplain beside the first reach, on the bank that
    faces the camera (the right bank: n < 0)."""
    emitter = terrain.emitter
    length = float(terrain.length)
    lift = np.array([0.0, 0.0, emitter.height + 0.4 * float(terrain.params["channel_depth"])])
    flow_start = emitter.center + lift - emitter.tangent * 0.02 * length
    s0 = emitter.s + 0.1 * length
    n0 = -1.6 * float(terrain.halfwidth(np.array([s0]))[0]) - 0.04 * length
    x0, y0 = (float(v[0]) for v in terrain.from_channel(np.array([s0]), np.array([n0])))
    x1, y1 = (float(v[0]) for v in terrain.from_channel(np.array([s0 + 0.01 * length]), np.array([n0])))
    along = np.array([x1 - x0, y1 - y0, 0.0])
    along /= np.linalg.norm(along)
    z0 = float(terrain.height(np.array([x0]), np.array([y0]))[0])
    bar = nice_length(0.2 * length)
    return SceneMarks(flow_start=flow_start, flow_direction=emitter.tangent, flow_length=0.14 * length,
                      scale_start=np.array([x0, y0, z0 + 0.01 * bar]), scale_direction=along, scale_length=bar)


def scene_mesh(terrain: RiverTerrain):
    """The terrain mesh with its relief (height above the floodplain) for colouring."""
    mesh = terrain_mesh(terrain)
    mesh.point_data[RELIEF] = mesh.points[:, 2] - terrain.plain(mesh.points[:, 0])
    return mesh


def channel_view_points(terrains: list[RiverTerrain], margin_halfwidths: float) -> np.ndarray:
    """Terrain surface points within the channel plus ``margin_halfwidths`` channel half-widths:
    what the camera frames."""
    points = []
    for terrain in terrains:
        mesh = terrain_mesh(terrain)
        xyz = np.asarray(mesh.points)
        s, n = terrain.to_channel(xyz[:, 0], xyz[:, 1])
        points.append(xyz[np.abs(n) <= (1.0 + margin_halfwidths) * terrain.halfwidth(s)])
    return np.concatenate(points)


def frame_index(frame: int, frame_count: int, source: str = "") -> int:
    """The frame ``render.frame`` names in a file of ``frame_count`` frames (negative: from the end)."""
    index = frame + frame_count if frame < 0 else frame
    if not 0 <= index < frame_count:
        raise ValueError(f"render.frame = {frame} is out of range for {source or 'a file'} with {frame_count} "
                         f"frames (allowed: {-frame_count} .. {frame_count - 1})")
    return index


def read_water_frame(path: str | os.PathLike, frame: int) -> WaterFrame:
    """Read only frame ``frame`` (``render.frame`` convention) of a particle file."""
    with ParticleSequenceReader(path) as reader:
        index = frame_index(frame, len(reader), str(path))
        data = reader.frame(index)
        return WaterFrame(str(path), index, data.time, data.positions, reader.particle_radius)


def water_panel(title: str, terrain_mesh, water: WaterFrame, render: dict, style: str = "surface") -> Panel:
    """A panel of ``water`` over the terrain: its reconstructed surface, or its particles as spheres."""
    if style == "particles":
        return Panel(title, terrain_mesh, points=water.positions, point_radius=water.particle_radius)
    if style != "surface":
        raise ValueError(f"water style {style!r} is not allowed; allowed: surface, particles")
    surface = particle_surface(water.positions, water.particle_radius, **surface_settings(render, water.particle_radius))
    log.info("%s: surface of %d triangles from %d particles", water.path, surface.n_cells, len(water.positions))
    return Panel(title, terrain_mesh, water=surface)


def grid_shape(panels: int) -> tuple[int, int]:
    """Rows and columns: one row up to three panels, then two rows (four panels: 2 x 2), three
    rows of three from seven panels (panels wide enough to see the water at the text width)."""
    if panels <= 3:
        return 1, panels
    if panels <= 6:
        return 2, math.ceil(panels / 2)
    return math.ceil(panels / 3), 3


def lettered(titles: list[str]) -> list[str]:
    return [f"({PANEL_LETTERS[i]}) {title}" for i, title in enumerate(titles)]


def figure6(path, base_mesh, deformed_mesh, reference: WaterFrame, target: WaterFrame, render: dict,
            view_points: np.ndarray | None = None, metadata: dict[str, str] | None = None,
            marks: SceneMarks | None = None) -> None:
    """Figure 6: (a) base terrain, (b) reference on it, (c) deformed terrain, (d) low-res target on (c)."""
    titles = lettered([
        "base terrain T0",
        f"reference: high-res on T0\n{reference.describe()}",
        "deformed terrain T1",
        f"target: low-res on T1\n{target.describe()}",
    ])
    panels = [
        Panel(titles[0], base_mesh),
        water_panel(titles[1], base_mesh, reference, render),
        Panel(titles[2], deformed_mesh),
        water_panel(titles[3], deformed_mesh, target, render, style=render["target_style"]),
    ]
    render_panels(path, panels, (2, 2), panel_size=tuple(render["window_size"]), view_points=view_points,
                  metadata=metadata, marks=marks)


def figure7(path, deformed_mesh, results: list[tuple[str, WaterFrame]], render: dict,
            view_points: np.ndarray | None = None, metadata: dict[str, str] | None = None,
            marks: SceneMarks | None = None) -> None:
    """Figure 7: each result (method A, method B, ground truth, extras) on the deformed terrain."""
    titles = lettered([f"{name}\n{water.describe()}" for name, water in results])
    panels = [water_panel(title, deformed_mesh, water, render) for title, (_, water) in zip(titles, results)]
    render_panels(path, panels, grid_shape(len(panels)), panel_size=tuple(render["window_size"]),
                  view_points=view_points, metadata=metadata, marks=marks)
