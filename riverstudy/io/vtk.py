"""Particle sequences for viewers: an XDMF index ParaView and pyvista open by double-click, and
``pyvista.PolyData`` per frame.

The H5Part file stays the one copy of the data. Beside it, ``<name>.xdmf`` describes each
step as a point cloud (``Polyvertex``) whose geometry is the step's ``x, y, z`` datasets,
``velocity`` one 3-vector joined from ``vx, vy, vz``, ``density`` and ``id`` scalars, in a
temporal collection at the steps' ``TimeValue`` — read by ParaView's XDMF reader (chosen
from the extension: no reader to pick by hand, as the ``.h5`` name needs) and by
``pyvista.read``. The writer (``ParticleSequenceWriter``) writes it as a companion of the file
(``riverstudy.io.atomic.add_companion``): both appear together, on success only.
"""

from __future__ import annotations

import os
from pathlib import Path
from html import escape  # XML's escapes (xml.sax.saxutils would import urllib and http at every stage's start)

import numpy as np

INDEX_SUFFIX = ".xdmf"


def index_path(path: str | os.PathLike) -> Path:
    """Where the XDMF index of the particle file ``path`` goes: beside it, ``.xdmf`` for ``.h5``."""
    return Path(path).with_suffix(INDEX_SUFFIX)


def particle_index_xdmf(h5_name: str, steps: list[tuple[float, int]], step_prefix: str = "Step#") -> str:
    """XDMF 2 text for an H5Part file named ``h5_name`` (relative to the index) with ``steps``
    = [(TimeValue, particle count), ...]."""

    def item(step: int, name: str, count: int, number: str = "Float") -> str:
        return (f'<DataItem Dimensions="{count}" NumberType="{number}" Precision="8" Format="HDF">'
                f'{escape(h5_name, quote=False)}:/{step_prefix}{step}/{name}</DataItem>')

    grids = []
    for step, (time, count) in enumerate(steps):
        if count == 0:  # XDMF cannot describe an empty data item: an empty step is a grid without points
            grids.append(f'<Grid Name="{step_prefix}{step}" GridType="Uniform"><Time Value="{time!r}"/>'
                         '<Topology TopologyType="Polyvertex" NumberOfElements="0"/>'
                         '<Geometry GeometryType="XYZ"><DataItem Dimensions="0 3" Format="XML"></DataItem>'
                         '</Geometry></Grid>')
            continue
        velocity = (f'<DataItem ItemType="Function" Function="JOIN($0, $1, $2)" Dimensions="{count} 3">'
                    f'{item(step, "vx", count)}{item(step, "vy", count)}{item(step, "vz", count)}</DataItem>')
        grids.append(
            f'<Grid Name="{step_prefix}{step}" GridType="Uniform"><Time Value="{time!r}"/>\n'
            f'  <Topology TopologyType="Polyvertex" NumberOfElements="{count}" NodesPerElement="1"/>\n'
            f'  <Geometry GeometryType="X_Y_Z">{item(step, "x", count)}{item(step, "y", count)}'
            f'{item(step, "z", count)}</Geometry>\n'
            f'  <Attribute Name="velocity" AttributeType="Vector" Center="Node">{velocity}</Attribute>\n'
            f'  <Attribute Name="density" AttributeType="Scalar" Center="Node">{item(step, "density", count)}'
            '</Attribute>\n'
            f'  <Attribute Name="id" AttributeType="Scalar" Center="Node">{item(step, "id", count, "Int")}'
            '</Attribute>\n</Grid>')
    return ('<?xml version="1.0" ?>\n<Xdmf Version="2.0">\n<Domain>\n'
            f'<Grid Name="{escape(Path(h5_name).stem)}" GridType="Collection" CollectionType="Temporal">\n'
            + "\n".join(grids) + "\n</Grid>\n</Domain>\n</Xdmf>\n")


def write_particle_index(path: str | os.PathLike) -> Path:
    """(Re)write the XDMF index of an existing H5Part file (files written before the writer made them)."""
    from riverstudy.io.atomic import write_text_atomic
    from riverstudy.io.particles import ParticleSequenceReader

    with ParticleSequenceReader(path) as reader:
        steps = [(reader.time(i), reader.frame_size(i)) for i in range(len(reader))]
    target = index_path(path)
    write_text_atomic(target, particle_index_xdmf(Path(path).name, steps))
    return target


def frame_polydata(frame):
    """One frame as ``pyvista.PolyData``: points with ``velocity`` (vector), ``density`` and ``id``."""
    import pyvista as pv

    cloud = pv.PolyData(np.asarray(frame.positions, dtype=np.float64).reshape(-1, 3))
    cloud.field_data["time"] = np.array([frame.time])
    if len(frame) == 0:  # pyvista refuses empty arrays: an empty frame is a cloud without points
        return cloud
    cloud.point_data["velocity"] = np.asarray(frame.velocities, dtype=np.float64)
    cloud.point_data["density"] = np.asarray(frame.density, dtype=np.float64)
    cloud.point_data["id"] = np.asarray(frame.ids, dtype=np.int64)
    return cloud


def read_polydata(path: str | os.PathLike) -> list:
    """Every frame of a particle sequence file as ``pyvista.PolyData`` (``frame_polydata``)."""
    from riverstudy.io.particles import ParticleSequenceReader

    with ParticleSequenceReader(path) as reader:
        return [frame_polydata(frame) for frame in reader]
