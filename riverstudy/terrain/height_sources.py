"""Height grids from the files a user's terrain may come in besides plain arrays: triangle meshes
(OBJ, PLY) that are height fields, and GeoTIFF rasters (rasterio, the optional extra ``geo``).

Each reader returns ``(heights (ny, nx), spacing (dx, dy), origin (x0, y0))`` with
``heights[j, i]`` at ``origin + spacing * (i, j)``, the grid ``HeightMapTerrain`` holds, and NaN
where the file gives no height (cells the mesh does not cover, the raster's nodata);
``riverstudy.terrain.heightmap.fill_missing`` applies the config's rule to those.

Meshes are resampled by vertical ray casting through VTK's ``vtkStaticCellLocator`` (a cell
locator VTK maintains; pyvista is a dependency already): for each grid node one ray down from
above the mesh and one up from below it. The first hit of a ray on a triangle is the plane of
that triangle at the node, so the heights are the mesh's own linear-in-triangle surface (exact
for a planar mesh). Ray casting rather than probing a flattened copy of the mesh because the
two rays also tell where the mesh is *not* a height field: a node whose downward and upward
rays meet the mesh at different heights lies under an overhang (or a closed solid's top and
bottom), which probing would silently resolve to one of the sheets.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

import numpy as np

log = logging.getLogger(__name__)

MESH_SUFFIXES = (".obj", ".ply")
GEOTIFF_SUFFIXES = (".tif", ".tiff")
RAY_TOLERANCE = 1e-9  # of the mesh's bounding-box diagonal: a hit on a triangle's edge counts, the heights' rounding is far below
EXAMPLES = 3  # nodes an error message quotes


def read_mesh(path: str | os.PathLike):
    """The triangles of an OBJ or PLY file as a ``pyvista.PolyData`` with float64 points
    (VTK's PLY reader rounds coordinates to float32, so PLY goes through plyfile)."""
    import pyvista as pv

    path = Path(path)
    if path.suffix.lower() == ".ply":
        from plyfile import PlyData

        data = PlyData.read(str(path))
        names = [element.name for element in data.elements]
        if "vertex" not in names or "face" not in names:
            raise ValueError(f"{path}: a PLY terrain mesh needs the elements vertex and face (found: {', '.join(names)})")
        vertex = data["vertex"]
        points = np.column_stack([np.asarray(vertex[axis], dtype=np.float64) for axis in "xyz"])
        face = data["face"]
        index_name = next((p.name for p in face.properties if p.name in ("vertex_indices", "vertex_index")), None)
        if index_name is None:
            raise ValueError(f"{path}: the PLY faces have no vertex_indices list")
        faces = face[index_name]
        if len(faces) == 0:
            raise ValueError(f"{path}: the mesh has no faces")
        corners = np.concatenate(list(faces)).astype(np.int64)
        if corners.min() < 0 or corners.max() >= len(points):  # VTK would read past the points
            raise ValueError(f"{path}: a face names vertex {corners.min() if corners.min() < 0 else corners.max()}, "
                             f"outside the {len(points)} vertices")
        mesh = pv.PolyData.from_irregular_faces(points, faces)
    else:
        mesh = pv.read(str(path))
    if mesh.n_points == 0 or mesh.n_cells == 0:
        raise ValueError(f"{path}: the mesh has no faces")
    mesh = mesh.triangulate()  # quads and polygons of the file as triangles: a linear surface
    if mesh.n_cells == 0:
        raise ValueError(f"{path}: the mesh has no triangles or polygons (only points or lines)")
    return mesh


def _node_list(xs, ys, nodes: np.ndarray) -> str:
    return ", ".join(f"({xs[i]:.6g}, {ys[j]:.6g})" for j, i in nodes[:EXAMPLES])


def mesh_height_grid(path: str | os.PathLike, spacing, origin=None, memory_budget=None):
    """Heights of an OBJ/PLY height-field mesh on the regular grid of ``spacing`` from ``origin``
    (default: the mesh's lower x and y bounds) up to the mesh's upper bounds; NaN at nodes the
    mesh does not cover. A ``ValueError`` names the file and the nodes where the mesh holds more
    than one height. ``memory_budget`` (the study config, or MB; None: none) bounds the grid
    before it is allocated."""
    from tqdm import tqdm
    from vtkmodules.vtkCommonCore import reference
    from vtkmodules.vtkCommonDataModel import vtkStaticCellLocator

    from riverstudy.budget import check_memory
    from riverstudy.terrain.from_config import TERRAIN_CELL_BYTES

    path = Path(path)
    mesh = read_mesh(path)
    (x_min, x_max, y_min, y_max, z_min, z_max) = mesh.bounds
    origin = np.array([x_min, y_min] if origin is None else origin, dtype=np.float64)
    spacing = np.broadcast_to(np.asarray(spacing, dtype=np.float64), (2,))
    counts = np.floor((np.array([x_max, y_max]) - origin) / spacing * (1 + 1e-12) + 1e-9).astype(np.int64) + 1
    if (counts < 2).any():
        raise ValueError(f"{path}: the mesh spans x {x_min:.6g}..{x_max:.6g}, y {y_min:.6g}..{y_max:.6g}: fewer than "
                         f"2 x 2 grid nodes of spacing {spacing.tolist()} from origin {origin.tolist()}")
    check_memory(f"{path}: the grid of {counts[0]:,} x {counts[1]:,} nodes it is resampled on",
                 float(counts[0]) * float(counts[1]) * TERRAIN_CELL_BYTES, memory_budget,
                 "the node count (raise terrain.height_map.spacing, terrain-import --spacing)")
    xs = origin[0] + spacing[0] * np.arange(counts[0])
    ys = origin[1] + spacing[1] * np.arange(counts[1])

    locator = vtkStaticCellLocator()
    locator.SetDataSet(mesh)
    locator.BuildLocator()
    size = float(np.linalg.norm(np.array(mesh.bounds[1::2]) - np.array(mesh.bounds[0::2])))
    tolerance = RAY_TOLERANCE * size
    top, bottom = z_max + 0.01 * size + 1.0, z_min - 0.01 * size - 1.0  # the rays start outside the mesh
    t, subcell, cell = reference(0.0), reference(0), reference(0)
    hit, parametric = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]

    def first_hit(x, y, z_from, z_to):
        if locator.IntersectWithLine((x, y, z_from), (x, y, z_to), tolerance, t, hit, parametric, subcell, cell):
            return hit[2]
        return np.nan

    # the locator sees nothing outside the mesh's bounds, whatever the tolerance: nodes on the
    # boundary but for rounding (the last node of spacing 0.04 from -0.5 at 0.5 + 1e-16) are cast on it
    ray_xs, ray_ys = (np.where(np.abs(nodes - np.clip(nodes, low, high)) <= tolerance, np.clip(nodes, low, high), nodes)
                      for nodes, low, high in ((xs, x_min, x_max), (ys, y_min, y_max)))
    down = np.full((len(ys), len(xs)), np.nan)
    up = np.full((len(ys), len(xs)), np.nan)
    for j in tqdm(range(len(ys)), desc=f"resampling {path.name}", unit="row", disable=down.size < 200_000):
        for i, x in enumerate(ray_xs):
            down[j, i] = first_hit(x, ray_ys[j], top, bottom)
            if np.isfinite(down[j, i]):
                up[j, i] = first_hit(x, ray_ys[j], bottom, top)
    layered = np.abs(down - up) > tolerance  # NaN (no hit) compares False
    if layered.any():
        nodes = np.argwhere(layered)
        j, i = nodes[0]
        raise ValueError(f"{path}: the mesh is not a height field: at {len(nodes)} of {down.size} grid nodes a vertical "
                         f"line meets it at more than one height (an overhang, a vertical wall or a closed solid), "
                         f"e.g. at (x, y) {_node_list(xs, ys, nodes)}, where it meets z = {up[j, i]:.6g} and "
                         f"{down[j, i]:.6g}; keep only the upward-facing top surface")
    log.info("%s: %d triangles resampled on %d x %d nodes (spacing %s)", path, mesh.n_cells, len(xs), len(ys),
             spacing.tolist())
    return down, (float(spacing[0]), float(spacing[1])), (float(origin[0]), float(origin[1]))


GEO_EXTRA = 'GeoTIFF height maps need rasterio: pip install -e ".[geo]" (or pip install rasterio)'


def geotiff_height_grid(path: str | os.PathLike):
    """Heights of band 1 of a GeoTIFF with its georeferencing: spacing = pixel size, origin = the
    centre of the southernmost, westernmost pixel (rows are flipped to run along +y); NaN at the
    raster's nodata. A rotated or sheared raster (not north-up) or one in geographic coordinates
    (degrees, not metres) is refused with the fix. Without georeferencing spacing and origin are
    None (the caller gives them) and the rows are not flipped, as a PNG's."""
    try:
        import rasterio
    except ImportError as err:
        raise ImportError(f"{path}: {GEO_EXTRA}") from err
    import warnings

    path = Path(path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", rasterio.errors.NotGeoreferencedWarning)
        with rasterio.open(path) as source:
            if source.count > 1:
                log.warning("%s: %d bands, the heights are band 1", path, source.count)
            band = source.read(1, masked=True)
            transform, crs = source.transform, source.crs
    values = np.ma.filled(band.astype(np.float64), np.nan)
    values[~np.isfinite(values)] = np.nan
    if crs is None and transform.is_identity:
        return values, None, None  # no georeferencing: rows along +y from the caller's origin, as a PNG's
    if transform.b != 0.0 or transform.d != 0.0:
        raise ValueError(f"{path}: the raster is not north-up (geotransform {tuple(transform)[:6]} is rotated or "
                         "sheared); resample it north-up first, e.g. gdalwarp in.tif out.tif")
    if crs is not None and crs.is_geographic:
        raise ValueError(f"{path}: the raster is in geographic coordinates ({crs.to_string()}, degrees); project it "
                         "to a CRS in metres first, e.g. gdalwarp -t_srs EPSG:<UTM zone> in.tif out.tif")
    if crs is not None and crs.linear_units not in ("metre", "meter", "m", "unknown"):
        log.warning("%s: CRS units are %s, the study takes metres (set spacing and scale)", path, crs.linear_units)
    dx, dy = float(transform.a), float(transform.e)
    if dx <= 0:
        raise ValueError(f"{path}: the raster's pixel width {dx} is not positive (columns run west); flip it first")
    rows = values.shape[0]
    x0 = transform.c + 0.5 * dx
    if dy < 0:  # north-up: row 0 is the northern edge; our rows run south to north (+y)
        values, y0 = values[::-1], transform.f + dy * (rows - 0.5)
    else:
        y0 = transform.f + 0.5 * dy
    return values, (dx, abs(dy)), (float(x0), float(y0))
