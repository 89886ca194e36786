"""Particle files for viewers: the XDMF index beside each H5Part file (pyvista and ParaView's
XDMF reader open it; velocity one vector) and PolyData per frame."""

from __future__ import annotations

import numpy as np
import pytest
import pyvista as pv

from riverstudy.io.atomic import atomic_outputs
from riverstudy.io.particles import ParticleSequenceReader, ParticleSequenceWriter
from riverstudy.io.vtk import frame_polydata, index_path, read_polydata, write_particle_index


def write_sequence(path, counts=(50, 0, 61), seed=0):
    rng = np.random.default_rng(seed)
    with ParticleSequenceWriter(path, {"seed": 1}, 0.01, 10.0) as writer:
        for step, count in enumerate(counts):
            writer.write_frame(0.1 * step + 0.05, rng.normal(size=(count, 3)), rng.normal(size=(count, 3)),
                               rng.uniform(990, 1010, count), rng.permutation(1000)[:count])
    return path


def read_index(path):
    """Every step of the XDMF index through pyvista: (time, points, velocity, density, id)."""
    reader = pv.get_reader(str(path))
    steps = []
    for time in reader.time_values:
        reader.set_active_time_value(time)
        mesh = reader.read()
        steps.append((time, np.asarray(mesh.points), *(np.asarray(mesh.point_data[name]) if mesh.n_points else None
                                                        for name in ("velocity", "density", "id"))))
    return steps


def test_index_beside_the_file_reads_back_every_step_with_velocity_as_a_vector(tmp_path):
    path = write_sequence(tmp_path / "sim.h5")
    assert index_path(path).exists()
    steps = read_index(index_path(path))
    with ParticleSequenceReader(path) as reader:
        assert len(steps) == len(reader)
        for (time, points, velocity, density, ids), frame in zip(steps, reader):
            assert time == pytest.approx(frame.time)
            assert len(points) == len(frame)
            if len(frame):
                np.testing.assert_array_equal(points, frame.positions)
                assert velocity.shape == (len(frame), 3)
                np.testing.assert_array_equal(velocity, frame.velocities)
                np.testing.assert_array_equal(density, frame.density)
                np.testing.assert_array_equal(ids, frame.ids)


def test_index_appears_with_the_stage_outputs_and_never_without_them(tmp_path):
    final = tmp_path / "deformed.h5"
    with pytest.raises(RuntimeError):
        with atomic_outputs(final, tmp_path / "other.json") as (tmp, other):
            write_sequence(tmp)
            raise RuntimeError("the stage fails after the sequence was written")
    assert list(tmp_path.iterdir()) == []
    with atomic_outputs(final) as (tmp,):
        write_sequence(tmp)
        assert not index_path(final).exists()  # not before the sequence itself
    assert sorted(p.name for p in tmp_path.iterdir()) == ["deformed.h5", "deformed.xdmf"]
    assert "deformed.h5:/Step#0/x" in index_path(final).read_text()


def test_index_of_an_older_file_is_rewritten_identically(tmp_path):
    path = write_sequence(tmp_path / "sim.h5")
    written = index_path(path).read_text()
    index_path(path).unlink()
    assert write_particle_index(path).read_text() == written


def test_polydata_per_frame(tmp_path):
    path = write_sequence(tmp_path / "sim.h5")
    clouds = read_polydata(path)
    with ParticleSequenceReader(path) as reader:
        assert len(clouds) == len(reader)
        for cloud, frame in zip(clouds, reader):
            if not len(frame):
                continue
            assert isinstance(cloud, pv.PolyData) and cloud.n_points == len(frame)
            np.testing.assert_array_equal(cloud.point_data["velocity"].reshape(-1, 3), frame.velocities)
            np.testing.assert_array_equal(cloud.point_data["id"], frame.ids)
            assert cloud.field_data["time"][0] == frame.time
        assert clouds[1].n_points == 0 and frame_polydata(reader.frame(2)).n_points == 61


def test_index_of_a_file_whose_name_needs_xml_escapes_is_well_formed_and_names_it():
    import xml.etree.ElementTree as ElementTree

    from riverstudy.io.vtk import particle_index_xdmf

    name = 'A&B "<quoted>" it\'s.h5'
    root = ElementTree.fromstring(particle_index_xdmf(name, [(0.05, 3), (0.15, 0)]))
    collection = root.find("Domain/Grid")
    assert collection.get("Name") == name[:-3]
    items = [item.text for item in root.iter("DataItem") if item.get("Format") == "HDF"]
    assert items and all(text.startswith(f"{name}:/Step#0/") for text in items)
