"""Exports of particle sequences for the tools artists use (Blender, Houdini, Omniverse).

- ``points-ply``: one PLY point file per frame, ``x y z vx vy vz density id`` per vertex
  (``riverstudy.io.formats``; Blender and Houdini import PLY points);
- ``points-usd``: one USD point cache (``UsdGeom.Points`` at ``/particles``, usd-core):
  time-sampled ``points``, ``velocities``, ``ids``, ``widths`` (the particle diameter 2 r) and a
  ``density`` primvar, one time code per frame at the sequence's frame rate, so the cache
  plays at the simulation's speed;
- ``surface-obj`` / ``surface-ply``: the water surface of every frame as a triangle mesh, the
  iso-surface the figures render (``riverstudy.viz.surface.particle_surface`` with the
  ``render`` section's surface settings).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from tqdm import tqdm

from riverstudy.io.atomic import atomic_output, save_mesh
from riverstudy.io.formats import FRAME_NAME, FrameFilesWriter

KINDS = ("points-ply", "points-usd", "surface-obj", "surface-ply")
USD_PRIM = "/particles"


def _frames(reader, label: str):
    return tqdm(reader, total=len(reader), desc=f"export {label}", unit="frame", disable=None)


def export_points_ply(reader, folder: str | os.PathLike) -> int:
    """PLY points per frame into ``folder``; returns the frame count."""
    writer = FrameFilesWriter(folder, "ply", reader.particle_radius, reader.frame_rate)
    for frame in _frames(reader, "PLY points"):
        writer.write(frame)
    return writer.n_frames


def export_points_usd(reader, path: str | os.PathLike, provenance: dict | None = None) -> int:
    """One time-sampled USD point cache; returns the frame count."""
    try:
        from pxr import Sdf, Usd, UsdGeom, Vt
    except ImportError as err:
        raise ValueError("a USD point cache needs usd-core: pip install -e '.[usd]'") from err

    path = Path(path)
    with atomic_output(path) as tmp:
        stage = Usd.Stage.CreateNew(str(tmp))
        UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)  # z is up (docs/conventions.md)
        UsdGeom.SetStageMetersPerUnit(stage, 1.0)
        points = UsdGeom.Points.Define(stage, USD_PRIM)
        stage.SetDefaultPrim(points.GetPrim())
        density = UsdGeom.PrimvarsAPI(points).CreatePrimvar("density", Sdf.ValueTypeNames.FloatArray,
                                                              UsdGeom.Tokens.vertex)
        width = 2.0 * reader.particle_radius
        count = 0
        for index, frame in enumerate(_frames(reader, "USD")):
            code = Usd.TimeCode(index)
            points.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(frame.positions.astype(np.float32)), code)
            points.GetVelocitiesAttr().Set(Vt.Vec3fArray.FromNumpy(frame.velocities.astype(np.float32)), code)
            points.GetIdsAttr().Set(Vt.Int64Array.FromNumpy(frame.ids.astype(np.int64)), code)
            points.GetWidthsAttr().Set(Vt.FloatArray.FromNumpy(np.full(len(frame), width, np.float32)), code)
            density.Set(Vt.FloatArray.FromNumpy(frame.density.astype(np.float32)), code)
            count += 1
        stage.SetStartTimeCode(0)
        stage.SetEndTimeCode(max(count - 1, 0))
        stage.SetTimeCodesPerSecond(reader.frame_rate)
        stage.SetFramesPerSecond(reader.frame_rate)
        layer = stage.GetRootLayer()
        layer.customLayerData = {"riverstudy": {str(k): str(v) for k, v in (provenance or {}).items()
                                                if k != "config"}}
        layer.Save()
    return count


def export_surfaces(reader, folder: str | os.PathLike, file_format: str, surface: dict) -> int:
    """The water surface of every frame as ``<folder>/frame_00000.<obj|ply>``; returns the frame count."""
    from riverstudy.viz.surface import particle_surface

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    count = 0
    for index, frame in enumerate(_frames(reader, f"{file_format.upper()} surfaces")):
        mesh = particle_surface(frame.positions, reader.particle_radius, **surface)
        path = folder / (FRAME_NAME.format(index=index) + "." + file_format)
        with atomic_output(path) as tmp:
            if mesh.n_points == 0:  # an empty frame: an empty, valid mesh file
                tmp.write_text("# empty frame\n" if file_format == "obj" else
                               "ply\nformat ascii 1.0\nelement vertex 0\nelement face 0\n"
                               "property list uchar int vertex_indices\nend_header\n")
            else:
                save_mesh(mesh, tmp)
        count += 1
    return count
