"""River height fields z = H(x, y) with a carved channel along a meandering centerline.

The centerline is y = c(x): a sine meander plus optional Gaussian bends, so x grows
monotonically along it and the floodplain slope along x makes every channel reach run
downhill. Channel coordinates are s (arc length along the centerline, from the inflow end)
and n (signed lateral offset, positive to the left of the flow). The carve depth and the
roughness are functions of (s, n), so a deformed terrain carries its bed features along
with the channel and the correspondence map through (s, n) is exact.
"""

from __future__ import annotations

import functools
import json
import os
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from riverstudy.io.atomic import atomic_output
from riverstudy.io.hdf5 import hdf5_output
from riverstudy.io.paths import missing_reason
from riverstudy.io.provenance import provenance_attrs
from riverstudy.terrain.centerline import Centerline

ROUGHNESS_MODES = 8  # random plane waves summed for the seeded bed roughness
BAND_SEARCH_FACTOR = 1.5


@dataclass(frozen=True)
class Emitter:
    """Inflow cross-section: a rectangle perpendicular to the channel at arc length s."""

    s: float
    center: np.ndarray  # (3,) bed centre of the cross-section
    tangent: np.ndarray  # (3,) unit flow direction (horizontal)
    lateral: np.ndarray  # (3,) unit left normal (horizontal)
    width: float
    height: float


def _smoothstep(t: np.ndarray) -> np.ndarray:
    t = np.clip(t, 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


class RiverTerrain:
    """An analytic river terrain built from the (validated) ``terrain`` config section."""

    def __init__(self, params: dict):
        self.params = json.loads(json.dumps(params))  # plain, detached copy
        p = self.params
        self.origin = np.asarray(p["offset"], dtype=np.float64)
        self.x_range = (self.origin[0], self.origin[0] + p["length"])
        self.y_range = (self.origin[1] - 0.5 * p["width"], self.origin[1] + 0.5 * p["width"])
        self._build_centerline()
        self._build_roughness()
        self._check_channel_inside_domain()

    def _check_channel_inside_domain(self) -> None:
        """A channel whose banks leave the domain has no valid height field there."""
        halfwidth = self.halfwidth(self.cl_s)
        lowest = float((self.cl_points[:, 1] - halfwidth).min())
        highest = float((self.cl_points[:, 1] + halfwidth).max())
        if lowest < self.y_range[0] or highest > self.y_range[1]:
            raise ValueError(
                f"terrain: the channel's banks reach y = [{lowest:.3f}, {highest:.3f}] m, outside the domain "
                f"y = [{self.y_range[0]:.3f}, {self.y_range[1]:.3f}] m (meander_amplitude "
                f"{self.params['meander_amplitude']:.3f}, bends {self.params['bends']}); widen 'terrain.width' "
                f"or reduce the deformation"
            )
        emitter = self.emitter
        corners = emitter.center[:2] + np.outer([-0.5, 0.5], emitter.lateral[:2] * emitter.width)
        if corners[:, 0].min() < self.x_range[0] or corners[:, 1].min() < self.y_range[0] \
                or corners[:, 1].max() > self.y_range[1]:
            raise ValueError(
                f"terrain: the emitter cross-section at s = {emitter.s:.3f} m spans x = [{corners[:, 0].min():.3f}, "
                f"{corners[:, 0].max():.3f}] m, y = [{corners[:, 1].min():.3f}, {corners[:, 1].max():.3f}] m, "
                f"outside the domain x >= {self.x_range[0]:.3f} m, y = [{self.y_range[0]:.3f}, {self.y_range[1]:.3f}] m; "
                f"move 'terrain.emitter.s' downstream or start the meander parallel to x ('terrain.meander_phase')"
            )

    # ----------------------------------------------------------------- centerline
    def centerline_y(self, x: np.ndarray) -> np.ndarray:
        p = self.params
        local = np.asarray(x, dtype=np.float64) - self.origin[0]
        y = p["meander_amplitude"] * np.sin(2.0 * np.pi * local / p["meander_wavelength"] + p["meander_phase"])
        for bend in p["bends"]:
            y = y + bend["amplitude"] * np.exp(-0.5 * ((local - bend["center"]) / bend["spread"]) ** 2)
        return y + self.origin[1]

    def _build_centerline(self) -> None:
        p = self.params
        # Dense enough that the polyline is exact to well below the grid spacing even in
        # tight bends: a few hundred samples per metre and at least 8 per grid cell.
        count = int(max(2000, 8 * p["length"] / p["grid_spacing"], 400 * p["length"]))
        x = np.linspace(self.x_range[0], self.x_range[1], count)
        self.centerline = centerline = Centerline(np.column_stack([x, self.centerline_y(x)]))
        self.cl_points, self.cl_s, self.length = centerline.points, centerline.s, centerline.length
        self.cl_tangent, self.cl_normal = centerline.tangent, centerline.normal
        self._seg_length = centerline.seg_length

    # channel coordinates are the centerline's (riverstudy.terrain.centerline)
    def nearest_sample(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        return self.centerline.nearest_sample(x, y)

    def to_channel(self, x: np.ndarray, y: np.ndarray, near: np.ndarray | None = None
                   ) -> tuple[np.ndarray, np.ndarray]:
        return self.centerline.to_channel(x, y, near)

    def centerline_frame(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.centerline.centerline_frame(s)

    def from_channel(self, s: np.ndarray, n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self.centerline.from_channel(s, n)

    def halfwidth(self, s: np.ndarray) -> np.ndarray:
        p = self.params
        fraction = np.clip(np.asarray(s, dtype=np.float64) / self.length, 0.0, 1.0)
        return 0.5 * p["channel_width"] * (1.0 + p["width_change"] * fraction)

    # -------------------------------------------------------------------- heights
    def _build_roughness(self) -> None:
        rough = self.params["roughness"]
        rng = np.random.default_rng(rough["seed"])
        angle = rng.uniform(0.0, np.pi, ROUGHNESS_MODES)
        wavenumber = 2.0 * np.pi / rough["wavelength"] * rng.uniform(0.7, 1.3, ROUGHNESS_MODES)
        self._rough_k = np.column_stack([np.cos(angle), np.sin(angle)]) * wavenumber[:, None]
        self._rough_phase = rng.uniform(0.0, 2.0 * np.pi, ROUGHNESS_MODES)
        self._rough_amplitude = rough["amplitude"] / np.sqrt(ROUGHNESS_MODES / 2.0)

    def carve(self, s: np.ndarray, n: np.ndarray) -> np.ndarray:
        """Depth of the channel below the floodplain at channel coordinates (s, n)."""
        p = self.params
        u = np.abs(n) / self.halfwidth(s)
        flat = p["flat_fraction"]
        profile = 1.0 - _smoothstep((u - flat) / (1.0 - flat))
        return p["channel_depth"] * profile

    def roughness(self, s: np.ndarray, n: np.ndarray) -> np.ndarray:
        if self._rough_amplitude == 0.0:
            return np.zeros(np.shape(s))
        phase = np.multiply.outer(s, self._rough_k[:, 0]) + np.multiply.outer(n, self._rough_k[:, 1])
        return self._rough_amplitude * np.cos(phase + self._rough_phase).sum(axis=-1)

    def plain(self, x: np.ndarray) -> np.ndarray:
        p = self.params
        return self.origin[2] + p["plain_height"] - p["slope"] * (np.asarray(x) - self.origin[0])

    def height(self, x: np.ndarray, y: np.ndarray, near: np.ndarray | None = None) -> np.ndarray:
        """Terrain height H(x, y), vectorised (``near``: see ``to_channel``)."""
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        s, n = self.to_channel(x, y, near)
        return self.plain(x) - self.carve(s, n) + self.roughness(s, n)

    def gradient(self, x: np.ndarray, y: np.ndarray, step: float | None = None,
                 near: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(dH/dx, dH/dy) by central differences (the height field is smooth in the band)."""
        h = step if step is not None else 0.25 * self.params["grid_spacing"]
        near = self.nearest_sample(x, y) if near is None else near  # one search for all four points
        dx = (self.height(x + h, y, near) - self.height(x - h, y, near)) / (2 * h)
        dy = (self.height(x, y + h, near) - self.height(x, y - h, near)) / (2 * h)
        return dx, dy

    def surface_point(self, s: np.ndarray, n: np.ndarray) -> np.ndarray:
        x, y = self.from_channel(s, n)
        return np.stack([x, y, self.height(x, y)], axis=-1)

    def bed_height(self, s: np.ndarray) -> np.ndarray:
        x, y = self.from_channel(np.asarray(s, dtype=np.float64), np.zeros(np.shape(s)))
        return self.height(x, y)

    # ---------------------------------------------------------------- grid, ends
    def grid(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Height-field samples: x (nx,), y (ny,), heights (ny, nx)."""
        spacing = self.params["grid_spacing"]
        nx = int(round((self.x_range[1] - self.x_range[0]) / spacing)) + 1
        ny = int(round((self.y_range[1] - self.y_range[0]) / spacing)) + 1
        xs = np.linspace(*self.x_range, nx)
        ys = np.linspace(*self.y_range, ny)
        gx, gy = np.meshgrid(xs, ys)
        return xs, ys, self.height(gx, gy)

    @functools.cached_property
    def emitter(self) -> Emitter:
        # Cached: every method-B grouping call asks for the emitter's centre, and computing
        # it (a centerline search for one point) cost 0.5 s over a 63-frame sequence.
        e = self.params["emitter"]
        s = float(e["s"])
        point, tangent, normal = self.centerline_frame(np.array([s]))
        bed = float(self.bed_height(np.array([s]))[0])
        halfwidth = float(self.halfwidth(np.array([s]))[0])
        return Emitter(
            s=s,
            center=np.array([point[0, 0], point[0, 1], bed]),
            tangent=np.array([tangent[0, 0], tangent[0, 1], 0.0]),
            lateral=np.array([normal[0, 0], normal[0, 1], 0.0]),
            width=2.0 * halfwidth * e["width_fraction"],
            height=float(e["height"]),
        )

    @property
    def outlet_s(self) -> float:
        return self.length - self.params["outlet_margin"]

    def bounds(self) -> np.ndarray:
        """Axis-aligned box [[xmin, ymin, zmin], [xmax, ymax, zmax]] of the terrain surface."""
        _, _, heights = self.grid()
        return np.array(
            [
                [self.x_range[0], self.y_range[0], heights.min()],
                [self.x_range[1], self.y_range[1], heights.max()],
            ]
        )

    def band_mask(self, x: np.ndarray, y: np.ndarray, margin: float) -> np.ndarray:
        """Points within the channel (bank to bank) plus ``margin``: where water can reach."""
        return self.band(x, y, margin)[0]

    def band(self, x: np.ndarray, y: np.ndarray, margin: float) -> tuple[np.ndarray, np.ndarray]:
        """``band_mask`` and, flattened, the ``nearest_sample`` of every point in the band (-1 elsewhere):
        the search that decides the band finds them anyway."""
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        xy = np.column_stack([x.ravel(), y.ravel()])
        # A point in the band lies about its |n| <= half-width + margin from its foot point, so
        # near a centerline sample: a search bounded by a generous multiple of that reach
        # rejects most of a domain-wide grid without projecting it. (n is measured in the
        # smooth interpolated frame, which in tight bends puts points a few per cent farther
        # from every sample than |n|: hence the factor, checked to keep every terrain of the
        # shipped studies' bands unchanged.) Points beyond either end are measured along the
        # end tangents, away from every sample: they are always projected.
        reach = BAND_SEARCH_FACTOR * (float(self.halfwidth(self.cl_s).max()) + margin) + float(self._seg_length.max())
        distance, nearest = self.centerline.query(xy, distance_upper_bound=reach)
        before = (xy - self.cl_points[0]) @ self.cl_tangent[0] < 0.0
        after = (xy - self.cl_points[-1]) @ self.cl_tangent[-1] > 0.0
        found = np.isfinite(distance)
        candidates = np.flatnonzero(found | before | after)
        # The bounded search found the nearest sample of the points within its reach; the
        # others (beyond the ends) need a search of their own.
        unbounded = candidates[~found[candidates]]
        nearest[unbounded] = self.centerline.query(xy[unbounded])[1]
        s, n = self.to_channel(xy[candidates, 0], xy[candidates, 1], near=nearest[candidates])
        inside = np.zeros(len(xy), dtype=bool)
        inside[candidates] = np.abs(n) <= self.halfwidth(s) + margin
        return inside.reshape(x.shape), np.where(inside, nearest, -1)


def save_terrain(terrain: RiverTerrain, path: str | os.PathLike, config: dict | None = None, seed: int | None = None,
                 name: str = "") -> None:
    """HDF5 terrain file: grid, spacing, origin, centerline, channel data, emitter, outlet."""
    xs, ys, heights = terrain.grid()
    s_grid, n_grid = terrain.to_channel(*np.meshgrid(xs, ys))
    emitter = terrain.emitter
    with atomic_output(path) as tmp, hdf5_output(tmp) as handle:
        for key, value in provenance_attrs(config, seed, terrain_name=name).items():
            handle.attrs[key] = value
        handle.attrs["params"] = json.dumps(terrain.params, sort_keys=True)
        handle.attrs["spacing"] = terrain.params["grid_spacing"]
        handle.attrs["origin"] = np.array([xs[0], ys[0]])
        handle.attrs["length"] = terrain.length
        handle.attrs["outlet_s"] = terrain.outlet_s
        handle.create_dataset("x", data=xs)
        handle.create_dataset("y", data=ys)
        handle.create_dataset("height", data=heights, compression="gzip")
        handle.create_dataset("s", data=s_grid, compression="gzip")
        handle.create_dataset("n", data=n_grid, compression="gzip")
        cl = handle.create_group("centerline")
        cl.create_dataset("xy", data=terrain.cl_points)
        cl.create_dataset("s", data=terrain.cl_s)
        cl.create_dataset("tangent", data=terrain.cl_tangent)
        cl.create_dataset("halfwidth", data=terrain.halfwidth(terrain.cl_s))
        em = handle.create_group("emitter")
        for key in ("center", "tangent", "lateral"):
            em.attrs[key] = getattr(emitter, key)
        for key in ("s", "width", "height"):
            em.attrs[key] = getattr(emitter, key)


class TerrainFileError(ValueError):
    """A terrain file is missing or unreadable."""


HEIGHT_MAP_KIND = "height_map"


def load_terrain(path: str | os.PathLike) -> RiverTerrain:
    """Rebuild the analytic terrain from the parameters stored in its file (a height-map
    terrain from its stored grid and centerline)."""
    path = Path(path)
    missing = missing_reason(path)
    if missing:
        raise TerrainFileError(f"{path}: terrain file {missing}")
    try:
        with h5py.File(path, "r") as handle:
            params = json.loads(handle.attrs["params"])
            if params.get("kind") == HEIGHT_MAP_KIND:  # a user's terrain (riverstudy.terrain.heightmap)
                from riverstudy.terrain.heightmap import HeightMapTerrain

                centerline = handle["centerline/xy"][()] if "centerline" in handle else None
                return HeightMapTerrain.from_stored(params, handle["height"][()], centerline)
    except (OSError, KeyError) as err:
        raise TerrainFileError(f"{path}: not a riverstudy terrain file (truncated, corrupted or no 'params'): {err}") from err
    return RiverTerrain(params)


def stored_terrain_name(path: str | os.PathLike) -> str:
    """The ``name`` ``save_terrain`` stored in the file, else the file's stem (also for an
    unreadable file: ``load_terrain`` reports those)."""
    try:
        with h5py.File(path, "r") as handle:
            name = handle.attrs.get("terrain_name", "")
    except OSError:
        name = ""
    name = name.decode() if isinstance(name, bytes) else str(name)
    return name or Path(path).stem


def terrain_mesh(terrain: RiverTerrain):
    """The height field as a pyvista surface (for renders and the .vtp export)."""
    import pyvista as pv

    xs, ys, heights = terrain.grid()
    gx, gy = np.meshgrid(xs, ys)
    grid = pv.StructuredGrid(gx, gy, heights)
    grid.point_data["height"] = heights.ravel(order="F")
    return grid.extract_surface(algorithm="dataset_surface")
