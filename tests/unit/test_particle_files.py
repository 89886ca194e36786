"""H5Part particle sequences: round trip, documented errors, atomic writes."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap

import h5py
import numpy as np
import pytest

from riverstudy.io.particles import (
    ParticleFileError,
    ParticleSequenceReader,
    ParticleSequenceWriter,
    check_paired,
    read_sequence,
)


def _frames(count=4, seed=0):
    rng = np.random.default_rng(seed)
    frames = []
    for index in range(count):
        n = 10 + 7 * index  # particle counts change between frames, as in an emitting run
        frames.append((0.1 * index, rng.normal(size=(n, 3)), rng.normal(size=(n, 3)),
                       rng.uniform(990, 1010, n), rng.permutation(n).astype(np.int64)))
    return frames


def _write(path, frames, **attrs):
    with ParticleSequenceWriter(path, attrs, particle_radius=0.01, frame_rate=30.0) as writer:
        for frame in frames:
            writer.write_frame(*frame)


def test_round_trip_is_bit_exact(tmp_path):
    path = tmp_path / "seq.h5"
    frames = _frames()
    _write(path, frames, seed=7, config="a: 1\n")
    with ParticleSequenceReader(path) as reader:
        assert len(reader) == len(frames)
        assert reader.particle_radius == 0.01 and reader.frame_rate == 30.0
        assert reader.attrs["seed"] == 7
        for (time, pos, vel, rho, ids), frame in zip(frames, reader):
            assert frame.time == time
            np.testing.assert_array_equal(frame.positions, pos)
            np.testing.assert_array_equal(frame.velocities, vel)
            np.testing.assert_array_equal(frame.density, rho)
            np.testing.assert_array_equal(frame.ids, ids)


def test_layout_is_h5part(tmp_path):
    path = tmp_path / "seq.h5"
    _write(path, _frames(2))
    with h5py.File(path) as handle:
        assert sorted(handle.keys()) == ["Step#0", "Step#1"]
        step = handle["Step#1"]
        assert set(step.keys()) == {"x", "y", "z", "vx", "vy", "vz", "density", "id"}
        assert step.attrs["TimeValue"] == pytest.approx(0.1)
        assert step["x"].ndim == 1


def test_truncated_file_raises_documented_error(tmp_path):
    path = tmp_path / "seq.h5"
    _write(path, _frames())
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(ParticleFileError, match="truncated or corrupted"):
        ParticleSequenceReader(path)


def test_missing_dataset_raises_naming_it(tmp_path):
    path = tmp_path / "seq.h5"
    _write(path, _frames())
    with h5py.File(path, "a") as handle:
        del handle["Step#2"]["vz"]
    with pytest.raises(ParticleFileError, match=r"Step#2 is missing dataset\(s\) vz"):
        ParticleSequenceReader(path)


def test_wrongly_shaped_step_raises(tmp_path):
    path = tmp_path / "seq.h5"
    _write(path, _frames())
    with h5py.File(path, "a") as handle:
        del handle["Step#1"]["density"]
        handle["Step#1"].create_dataset("density", data=np.ones(3))
    with pytest.raises(ParticleFileError, match="differ in shape"):
        ParticleSequenceReader(path)


def test_missing_frames_are_detected(tmp_path):
    path = tmp_path / "seq.h5"
    _write(path, _frames())
    with h5py.File(path, "a") as handle:
        del handle["Step#3"]
    with pytest.raises(ParticleFileError, match="declares 4 frames but holds 3"):
        ParticleSequenceReader(path)


@pytest.mark.parametrize("read", ["frame", "positions"])  # a whole frame, or its positions alone (a lattice box)
def test_nan_positions_are_rejected_on_read(tmp_path, read):
    path = tmp_path / "seq.h5"
    frames = _frames(2)
    frames[1][1][3, 0] = np.nan
    _write(path, frames)
    with ParticleSequenceReader(path) as reader:
        getattr(reader, read)(0)
        with pytest.raises(ParticleFileError, match="NaN or inf.*particle 3"):
            getattr(reader, read)(1)


def test_positions_alone_equal_the_frames_positions_in_every_reader(tmp_path):
    """``positions(i)`` (read without the other datasets, for a lattice box) is the frame's own."""
    from riverstudy.io.formats import FileSequence, FrameFilesWriter
    from riverstudy.io.particles import InMemorySequence

    path = tmp_path / "seq.h5"
    _write(path, _frames())
    with ParticleSequenceReader(path) as reader:
        frames = list(reader)
        readers = [reader, InMemorySequence(frames, reader.particle_radius)]
        with FrameFilesWriter(tmp_path / "ply", "ply", reader.particle_radius) as files:
            for frame in frames:
                files.write(frame)
        readers.append(FileSequence(tmp_path / "ply", frame_rate=30.0))
        for other in readers:
            for index, frame in enumerate(frames):
                np.testing.assert_allclose(other.positions(index), frame.positions, rtol=1e-6)
        np.testing.assert_array_equal(reader.positions(2), frames[2].positions)
        with pytest.raises(IndexError, match="out of range"):
            reader.positions(len(frames))


def test_missing_file_is_named(tmp_path):
    with pytest.raises(ParticleFileError, match="does not exist"):
        ParticleSequenceReader(tmp_path / "nope.h5")


def test_exception_during_write_leaves_no_file(tmp_path):
    path = tmp_path / "seq.h5"
    with pytest.raises(RuntimeError):
        with ParticleSequenceWriter(path, {}, 0.01, 30.0) as writer:
            writer.write_frame(*_frames(1)[0])
            raise RuntimeError("simulated failure")
    assert list(tmp_path.iterdir()) == []


def test_killed_write_leaves_no_file_under_final_name(tmp_path):
    path = tmp_path / "seq.h5"
    script = textwrap.dedent(f"""
        import time, numpy as np
        from riverstudy.io.particles import ParticleSequenceWriter
        with ParticleSequenceWriter({str(path)!r}, {{}}, 0.01, 30.0) as writer:
            writer.write_frame(0.0, np.zeros((5, 3)), np.zeros((5, 3)), np.ones(5), np.arange(5))
            print("writing", flush=True)
            time.sleep(60)
    """)
    process = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    assert process.stdout.readline().strip() == "writing"
    os.kill(process.pid, signal.SIGKILL)
    process.wait()
    assert not path.exists()
    assert any(p.name.startswith("seq.tmp-") for p in tmp_path.iterdir())


def test_paired_sequences_must_have_equal_frame_counts(tmp_path):
    _write(tmp_path / "a.h5", _frames(3))
    _write(tmp_path / "b.h5", _frames(4))
    with ParticleSequenceReader(tmp_path / "a.h5") as a, ParticleSequenceReader(tmp_path / "b.h5") as b:
        with pytest.raises(ParticleFileError, match="holds 3 frames but .* holds 4"):
            check_paired(a, b)


def test_writer_rejects_inconsistent_arrays(tmp_path):
    with pytest.raises(ValueError, match="disagree in shape"):
        with ParticleSequenceWriter(tmp_path / "x.h5", {}, 0.01, 30.0) as writer:
            writer.write_frame(0.0, np.zeros((5, 3)), np.zeros((4, 3)), np.ones(5), np.arange(5))
    assert not (tmp_path / "x.h5").exists()


def test_read_sequence_returns_all_frames(tmp_path):
    _write(tmp_path / "a.h5", _frames(3))
    assert [len(f) for f in read_sequence(tmp_path / "a.h5")] == [10, 17, 24]


def test_frame_box_comes_from_the_stored_box_without_reading_positions_and_equals_the_positions_extent(tmp_path):
    from riverstudy.deform.field.sequence import frame_box
    from riverstudy.io.particles import BOX_ATTR, InMemorySequence, Frame

    frames = _frames() + [(0.5, np.empty((0, 3)), np.empty((0, 3)), np.empty(0), np.empty(0, dtype=np.int64))]
    path = tmp_path / "run.h5"
    _write(path, frames)
    with ParticleSequenceReader(path) as reader:
        computed = [frame_box(InMemorySequence([Frame(t, p, v, d, i)], 0.01), 0) for t, p, v, d, i in frames]
        reader.positions = lambda index: pytest.fail("the box of a non-empty frame was computed from its positions")
        for index, (_, positions, *_rest) in enumerate(frames[:-1]):
            box = frame_box(reader, index)
            np.testing.assert_array_equal(box, [positions.min(axis=0), positions.max(axis=0)])  # exact
            np.testing.assert_array_equal(box, computed[index])
    with ParticleSequenceReader(path) as reader:
        assert frame_box(reader, len(frames) - 1).shape == (0, 3) == computed[-1].shape
    # a file without the attribute (another writer's) gives the same boxes from its positions
    with h5py.File(path, "r+") as handle:
        for index in range(len(frames) - 1):
            del handle[f"Step#{index}"].attrs[BOX_ATTR]
    with ParticleSequenceReader(path) as reader:
        for index in range(len(frames) - 1):
            assert reader.stored_box(index) is None
            np.testing.assert_array_equal(frame_box(reader, index), computed[index])


def test_a_broken_stored_box_is_an_error_naming_the_frame(tmp_path):
    from riverstudy.io.particles import BOX_ATTR

    path = tmp_path / "run.h5"
    _write(path, _frames())
    with h5py.File(path, "r+") as handle:
        handle["Step#2"].attrs[BOX_ATTR] = np.array([[1.0, 1.0, 1.0], [0.0, 0.0, 0.0]])
    with ParticleSequenceReader(path) as reader:
        with pytest.raises(ParticleFileError, match=r"Step#2 has a broken 'box'"):
            reader.stored_box(2)


@pytest.mark.parametrize("offset", [0, -5, 10**12], ids=["counted", "negative ids sorted", "sparse ids sorted"])
def test_repeated_ids_are_found_alike_by_counting_and_by_sorting(tmp_path, offset):
    frames = _frames(count=2)
    time, positions, velocities, density, ids = frames[1]
    ids = ids + offset
    ids[[3, 9, 12]] = ids[[7, 4, 7]]  # two ids repeated, one of them three times
    frames[1] = (time, positions, velocities, density, ids)
    path = tmp_path / "run.h5"
    _write(path, frames)
    smallest = int(min(ids[7], ids[4]))
    rows = np.flatnonzero(ids == smallest)[:2]
    with ParticleSequenceReader(path) as reader:
        reader.frame(0)
        with pytest.raises(ParticleFileError, match=rf"holds 2 particle id\(s\) more than once: id {smallest} "
                                                     rf"at particles {rows[0]} and {rows[1]}"):
            reader.frame(1)
