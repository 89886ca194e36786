"""A user's terrain from a height map: z = H(x, y) on a regular grid, with an optional channel
centerline.

``HeightMapTerrain`` answers what the methods ask of a terrain (heights, gradients, its grid
and box; with a centerline the channel coordinates (s, n), the band the water can reach and
``surface_point``), so the correction (A+, B+) runs on it, method B-flow groups along it and
``riverstudy.terrain.deform.sample_correspondences`` pairs two versions of it through equal
(s, n), exactly as for the procedural terrains. Heights between grid nodes are bilinear.

Files: ``read_height_map`` reads NumPy ``.npy`` (any float or integer array, rows along y) or
a 16-bit grayscale PNG (Pillow); integer maps are scaled as ``offset + scale * value``.
``read_height_grid`` reads those and triangle meshes (OBJ, PLY) and GeoTIFF rasters with their
grid (``riverstudy.terrain.height_sources``), filling nodes without a height by the ``fill`` rule.
``read_centerline`` reads a CSV with columns x, y (one point per row, in the flow direction).
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

import numpy as np

from riverstudy.io.paths import missing_reason
from riverstudy.terrain.centerline import Centerline
from riverstudy.terrain.generate import HEIGHT_MAP_KIND as KIND  # the kind load_terrain dispatches on

log = logging.getLogger(__name__)

ARRAY_SUFFIXES = (".npy", ".png")  # plain arrays: spacing and origin come from the caller
FILL_RULES = ("error", "nearest")  # nodes without a height: refuse the file, or take the nearest node's height


def _array_values(path: Path) -> np.ndarray:
    """The samples of an existing ``.npy`` or grayscale PNG file as float64 (NaN kept)."""
    suffix = path.suffix.lower()
    if suffix == ".npy":
        values = np.load(path, allow_pickle=False)
    elif suffix == ".png":
        from PIL import Image

        with Image.open(path) as image:
            if image.mode not in ("I;16", "I;16B", "I", "L"):
                raise ValueError(f"{path}: PNG mode {image.mode!r} is not a grayscale height map; allowed: 16-bit "
                                 "(I;16) or 8-bit (L) grayscale")
            values = np.asarray(image)
    else:
        raise ValueError(f"{path}: height map format {suffix!r} is not allowed; allowed: {', '.join(ARRAY_SUFFIXES)} "
                         f"(read_height_grid reads {', '.join(height_map_suffixes())})")
    values = np.asarray(values, dtype=np.float64)
    if values.ndim != 2 or min(values.shape) < 2:
        raise ValueError(f"{path}: a height map is a 2D array of at least 2 x 2 samples, got shape {values.shape}")
    return values


def _existing(path) -> Path:
    path = Path(path)
    missing = missing_reason(path)
    if missing:
        raise FileNotFoundError(f"{path}: height map {missing}")
    return path


def read_height_map(path: str | os.PathLike, scale: float = 1.0, offset: float = 0.0) -> np.ndarray:
    """Heights (ny, nx) in metres from ``.npy`` or a 16-bit grayscale PNG: ``offset + scale * value``."""
    path = _existing(path)
    values = _array_values(path)
    if not np.isfinite(values).all():
        raise ValueError(f"{path}: the height map holds NaN or inf")
    return offset + scale * values


def height_map_suffixes() -> tuple[str, ...]:
    from riverstudy.terrain.height_sources import GEOTIFF_SUFFIXES, MESH_SUFFIXES

    return ARRAY_SUFFIXES + MESH_SUFFIXES + GEOTIFF_SUFFIXES


def fill_missing(heights: np.ndarray, spacing, origin, fill: str, path, what: str) -> np.ndarray:
    """``heights`` (at ``origin + spacing * (i, j)``) with its NaN nodes (``what`` they are, for
    the message) filled by the rule ``fill``: ``error`` refuses the file, naming where;
    ``nearest`` gives each the height of the nearest node that has one (Euclidean distance in
    metres, scipy's distance transform)."""
    missing = np.isnan(heights)
    if not missing.any():
        return heights
    if missing.all():
        raise ValueError(f"{path}: no grid node has a height ({what})")
    if fill == "error":
        j, i = np.argwhere(missing)[0]
        x, y = np.asarray(origin, dtype=np.float64) + np.asarray(spacing, dtype=np.float64) * (i, j)
        raise ValueError(f"{path}: {int(missing.sum())} of {missing.size} grid nodes have no height ({what}), e.g. "
                         f"row {j}, column {i} at (x, y) ({x:.6g}, {y:.6g}); allowed: a file that covers the whole grid, or the fill rule "
                         f"'nearest' (terrain.height_map.fill, terrain-import --fill)")
    if fill != "nearest":
        raise ValueError(f"height map fill rule {fill!r} is not allowed; allowed: {', '.join(FILL_RULES)}")
    from scipy.ndimage import distance_transform_edt

    spacing = np.broadcast_to(np.asarray(spacing, dtype=np.float64), (2,))
    rows, columns = distance_transform_edt(missing, sampling=(spacing[1], spacing[0]), return_distances=False,
                                           return_indices=True)
    return heights[rows, columns]


def read_height_grid(path: str | os.PathLike, spacing=None, origin=None, scale: float = 1.0, offset: float = 0.0,
                     fill: str = FILL_RULES[0], memory_budget=None
                     ) -> tuple[np.ndarray, tuple[float, float], tuple[float, float]]:
    """``(heights (ny, nx), spacing, origin)`` of any height file: ``.npy`` / 16-bit ``.png``
    (``spacing`` required, ``origin`` default (0, 0)), an OBJ/PLY height-field mesh resampled on
    the grid of ``spacing`` (required) from ``origin`` (default: the mesh's lower x, y bounds),
    or a GeoTIFF (spacing and origin from its georeferencing unless given). Heights are
    ``offset + scale * value``; nodes without one (mesh holes, nodata, NaN) follow ``fill``.
    ``memory_budget`` (the study config, or MB) bounds a mesh's grid before it is allocated."""
    from riverstudy.terrain import height_sources

    path = _existing(path)
    suffix = path.suffix.lower()
    if suffix not in height_map_suffixes():
        raise ValueError(f"{path}: height map format {suffix!r} is not allowed; allowed: {', '.join(height_map_suffixes())}")
    if suffix in height_sources.MESH_SUFFIXES:
        if spacing is None:
            raise ValueError(f"{path}: a mesh terrain needs the grid spacing it is resampled on (terrain.height_map."
                             "spacing, terrain-import --spacing)")
        values, spacing, origin = height_sources.mesh_height_grid(path, spacing, origin, memory_budget)
        what = "the mesh does not cover them"
    elif suffix in height_sources.GEOTIFF_SUFFIXES:
        values, own_spacing, own_origin = height_sources.geotiff_height_grid(path)
        if spacing is None and own_spacing is None:
            raise ValueError(f"{path}: the GeoTIFF has no georeferencing: give the grid spacing (terrain.height_map."
                             "spacing, terrain-import --spacing)")
        if spacing is not None and own_spacing is not None and not np.allclose(spacing, own_spacing):
            log.warning("%s: the config's spacing %s replaces the raster's pixel size %s", path, spacing, own_spacing)
        spacing = own_spacing if spacing is None else spacing
        origin = origin if origin is not None else own_origin or (0.0, 0.0)
        what = "the raster's nodata"
    else:
        if spacing is None:
            raise ValueError(f"{path}: a height map needs its grid spacing (terrain.height_map.spacing, "
                             "terrain-import --spacing)")
        values = _array_values(path)
        if np.isinf(values).any():
            raise ValueError(f"{path}: the height map holds inf")
        origin = (0.0, 0.0) if origin is None else origin
        what = "NaN in the array"
    values = offset + scale * np.asarray(values, dtype=np.float64)
    if values.ndim != 2 or min(values.shape) < 2:
        raise ValueError(f"{path}: a height map is a 2D array of at least 2 x 2 samples, got shape {values.shape}")
    spacing, origin = _pair(spacing), _pair(origin)
    return fill_missing(values, spacing, origin, fill, path, what), spacing, origin


def _pair(value) -> tuple[float, float]:
    pair = np.broadcast_to(np.asarray(value, dtype=np.float64), (2,))
    return float(pair[0]), float(pair[1])


def read_centerline(path: str | os.PathLike) -> Centerline:
    """A centerline from a CSV with columns x, y (``#`` comments allowed), in the flow direction."""
    import pandas as pd

    path = Path(path)
    missing = missing_reason(path)
    if missing:
        raise FileNotFoundError(f"{path}: centerline file {missing}")
    table = pd.read_csv(path, comment="#", skipinitialspace=True)
    table.columns = [str(c).strip() for c in table.columns]
    if not {"x", "y"} <= set(table.columns):
        raise ValueError(f"{path}: a centerline file needs the columns x,y (found: {','.join(table.columns)})")
    try:
        return Centerline(table[["x", "y"]].to_numpy(np.float64))
    except ValueError as err:
        raise ValueError(f"{path}: {err}") from err


class HeightMapTerrain:
    """z = H(x, y): ``heights[j, i]`` at (origin_x + i dx, origin_y + j dy), bilinear in between."""

    def __init__(self, heights: np.ndarray, spacing, origin=(0.0, 0.0), centerline: Centerline | None = None,
                 channel_halfwidth: float | None = None, emitter_s: float = 0.0, emitter_height: float = 0.0,
                 outlet_margin: float = 0.0):
        heights = np.asarray(heights, dtype=np.float64)
        if heights.ndim != 2 or min(heights.shape) < 2 or not np.isfinite(heights).all():
            raise ValueError(f"heights must be a finite 2D array of at least 2 x 2, got shape {heights.shape}")
        spacing = np.broadcast_to(np.asarray(spacing, dtype=np.float64), (2,))
        if not (np.isfinite(spacing).all() and (spacing > 0).all()):
            raise ValueError(f"height map spacing must be positive, got {spacing.tolist()}")
        self.heights = heights
        self.spacing = (float(spacing[0]), float(spacing[1]))
        self.origin = np.array([float(origin[0]), float(origin[1])])
        ny, nx = heights.shape
        self.xs = self.origin[0] + self.spacing[0] * np.arange(nx)
        self.ys = self.origin[1] + self.spacing[1] * np.arange(ny)
        self.x_range = (float(self.xs[0]), float(self.xs[-1]))
        self.y_range = (float(self.ys[0]), float(self.ys[-1]))
        self.centerline = centerline
        if centerline is not None and not (channel_halfwidth and channel_halfwidth > 0):
            raise ValueError("a terrain with a centerline needs its channel half width (> 0, metres)")
        self.channel_halfwidth = None if channel_halfwidth is None else float(channel_halfwidth)
        # what a terrain file stores besides the grid and the centerline (riverstudy.terrain.generate)
        self.params = {"kind": KIND, "spacing": list(self.spacing), "origin": self.origin.tolist(),
                       "grid_spacing": self.spacing[0], "channel_halfwidth": self.channel_halfwidth,
                       "emitter": {"s": float(emitter_s), "height": float(emitter_height)},
                       "outlet_margin": float(outlet_margin)}
        if centerline is not None:
            self.params["channel_depth"] = max(self._channel_depth(), 0.0)  # the renders lift labels by it

    def _channel_depth(self) -> float:
        """Median depth of the channel: bank height (at +-halfwidth) above the centerline bed."""
        s = np.linspace(0.0, self.centerline.length, 64)
        bed = self.bed_height(s)
        banks = [self.height(*self.from_channel(s, np.full_like(s, side * self.channel_halfwidth)))
                 for side in (-1.0, 1.0)]
        return float(np.median(0.5 * (banks[0] + banks[1]) - bed))

    @classmethod
    def from_stored(cls, params: dict, heights: np.ndarray, centerline_points: np.ndarray | None):
        """The terrain ``save_terrain`` wrote (``params`` and its datasets)."""
        centerline = None if centerline_points is None else Centerline(centerline_points)
        return cls(heights, params["spacing"], params["origin"], centerline, params["channel_halfwidth"],
                   params["emitter"]["s"], params["emitter"]["height"], params["outlet_margin"])

    @classmethod
    def from_files(cls, heights_path, spacing=None, origin=None, centerline_path=None,
                   channel_halfwidth: float | None = None, scale: float = 1.0, offset: float = 0.0,
                   emitter_s: float = 0.0, emitter_height: float = 0.0, outlet_margin: float = 0.0,
                   fill: str = FILL_RULES[0], memory_budget=None):
        """A terrain from any height file ``read_height_grid`` reads (.npy, .png, .obj, .ply, .tif)."""
        centerline = read_centerline(centerline_path) if centerline_path is not None else None
        heights, spacing, origin = read_height_grid(heights_path, spacing, origin, scale, offset, fill, memory_budget)
        return cls(heights, spacing, origin, centerline, channel_halfwidth, emitter_s, emitter_height, outlet_margin)

    # ----------------------------------------------------------------------- heights
    def _cells(self, x, y):
        u = np.clip((np.asarray(x, dtype=np.float64) - self.origin[0]) / self.spacing[0], 0, len(self.xs) - 1)
        v = np.clip((np.asarray(y, dtype=np.float64) - self.origin[1]) / self.spacing[1], 0, len(self.ys) - 1)
        i = np.minimum(np.floor(u).astype(np.int64), len(self.xs) - 2)
        j = np.minimum(np.floor(v).astype(np.int64), len(self.ys) - 2)
        return i, j, u - i, v - j

    def height(self, x, y, near=None) -> np.ndarray:
        """Bilinear height; outside the grid the edge value continues."""
        i, j, a, b = self._cells(x, y)
        h = self.heights
        return ((1 - a) * (1 - b) * h[j, i] + a * (1 - b) * h[j, i + 1] + (1 - a) * b * h[j + 1, i]
                + a * b * h[j + 1, i + 1])

    def gradient(self, x, y, step=None, near=None) -> tuple[np.ndarray, np.ndarray]:
        """(dH/dx, dH/dy) of the bilinear surface (within the cell)."""
        i, j, a, b = self._cells(x, y)
        h = self.heights
        dx = ((1 - b) * (h[j, i + 1] - h[j, i]) + b * (h[j + 1, i + 1] - h[j + 1, i])) / self.spacing[0]
        dy = ((1 - a) * (h[j + 1, i] - h[j, i]) + a * (h[j + 1, i + 1] - h[j, i + 1])) / self.spacing[1]
        return dx, dy

    def grid(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(xs, ys, heights (ny, nx)): the grid itself, the correction's floor table."""
        return self.xs, self.ys, self.heights

    def bounds(self) -> np.ndarray:
        return np.array([[self.x_range[0], self.y_range[0], self.heights.min()],
                         [self.x_range[1], self.y_range[1], self.heights.max()]])

    # ------------------------------------------------------------------------ channel
    def _channel(self):
        if self.centerline is None:
            raise ValueError("this height-map terrain has no centerline: give one (a CSV of x,y) for channel "
                             "coordinates, B-flow and centreline correspondences")
        return self.centerline

    @property
    def length(self) -> float:
        return self._channel().length

    @property
    def cl_s(self) -> np.ndarray:
        return self._channel().s

    @property
    def cl_points(self) -> np.ndarray:
        return self._channel().points

    @property
    def cl_tangent(self) -> np.ndarray:
        return self._channel().tangent

    @property
    def emitter(self):
        """The inflow cross-section at ``emitter_s``: across the channel, on the terrain at the centerline."""
        from riverstudy.terrain.generate import Emitter

        s = self.params["emitter"]["s"]
        point, tangent, normal = self.centerline_frame(np.array([s]))
        return Emitter(s=s, center=np.array([point[0, 0], point[0, 1], float(self.height(point[:, 0], point[:, 1])[0])]),
                       tangent=np.array([tangent[0, 0], tangent[0, 1], 0.0]),
                       lateral=np.array([normal[0, 0], normal[0, 1], 0.0]),
                       width=2.0 * self.channel_halfwidth, height=self.params["emitter"]["height"])

    @property
    def outlet_s(self) -> float:
        return self.length - self.params["outlet_margin"]

    def halfwidth(self, s) -> np.ndarray:
        self._channel()
        return np.full(np.shape(s), self.channel_halfwidth)

    def to_channel(self, x, y, near=None):
        return self._channel().to_channel(x, y, near)

    def from_channel(self, s, n):
        return self._channel().from_channel(s, n)

    def centerline_frame(self, s):
        return self._channel().centerline_frame(s)

    def bed_height(self, s) -> np.ndarray:
        """Height at the centerline (arc lengths s): the bed the width metrics measure depth from."""
        x, y = self.from_channel(np.asarray(s, dtype=np.float64), np.zeros(np.shape(s)))
        return self.height(x, y)

    def plain(self, x) -> np.ndarray:
        """The floodplain height along x (the renders colour the relief above it): the highest
        height of the grid column at x."""
        i = np.clip(np.rint((np.asarray(x, dtype=np.float64) - self.origin[0]) / self.spacing[0]).astype(np.int64),
                    0, len(self.xs) - 1)
        return self.heights.max(axis=0)[i]

    def surface_point(self, s, n) -> np.ndarray:
        x, y = self.from_channel(s, n)
        return np.stack([x, y, self.height(x, y)], axis=-1)

    def band(self, x, y, margin: float) -> tuple[np.ndarray, np.ndarray]:
        """Points the water can reach: within the channel plus ``margin`` (everywhere without a
        centerline), and, flattened, their nearest centerline sample (-1 elsewhere, or without one)."""
        x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
        if self.centerline is None:
            return np.ones(x.shape, dtype=bool), np.full(x.size, -1, dtype=np.int64)
        nearest = self.centerline.nearest_sample(x, y)
        s, n = self.centerline.to_channel(x, y, nearest)
        inside = (np.abs(n) <= self.channel_halfwidth + margin) & (s >= -margin) & (s <= self.length + margin)
        return inside, np.where(inside.ravel(), nearest, -1)

    def band_mask(self, x, y, margin: float) -> np.ndarray:
        return self.band(x, y, margin)[0]
