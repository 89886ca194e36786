"""Particle sequences in the H5Part layout (ParaView's H5Part reader opens them).

Layout: root attributes hold provenance (config YAML, seed, versions, particle radius,
frame rate, ...); groups ``Step#0``, ``Step#1``, ... each hold the 1-D datasets
``x, y, z, vx, vy, vz, density`` (float64) and ``id`` (int64) of equal length, with the
attributes ``TimeValue``, ``crc32`` (the CRC-32 of each dataset's bytes in that order,
checked on every read when present) and, in a frame with particles, ``box`` (the positions' (2, 3)
min/max corners). Frames are streamed: the writer appends one step at a time and
the reader loads one step at a time, so no sequence is ever held whole in memory. Beside each
file the writer leaves ``<name>.xdmf``, an index that ParaView and pyvista open directly
(``riverstudy.io.vtk``).
"""

from __future__ import annotations

import contextlib
import math
import os
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import h5py
import numpy as np

from riverstudy.interrupts import deferred
from riverstudy.io.atomic import add_companion, atomic_output, final_of
from riverstudy.io.hdf5 import HDF5Output
from riverstudy.io.paths import missing_reason
from riverstudy.io.vtk import index_path, particle_index_xdmf

FLOAT_FIELDS = ("x", "y", "z", "vx", "vy", "vz", "density")
FIELDS = FLOAT_FIELDS + ("id",)
REQUIRED_ROOT_ATTRS = ("particle_radius", "frame_rate")
# sane ranges of the root attributes (metres, frames per second): a radius of 0, 1e-9 or NaN is a
# broken file, not a simulation
RADIUS_RANGE = (1e-5, 10.0)
FRAME_RATE_RANGE = (1e-3, 1e6)
STEP_PREFIX = "Step#"


class ParticleFileError(ValueError):
    """A particle sequence file is missing, truncated, corrupted or wrongly shaped."""


@dataclass(frozen=True)
class Frame:
    time: float
    positions: np.ndarray  # (N, 3) float64
    velocities: np.ndarray  # (N, 3) float64
    density: np.ndarray  # (N,) float64
    ids: np.ndarray  # (N,) int64

    def __len__(self) -> int:
        return len(self.ids)

    def with_positions(self, positions: np.ndarray, velocities: np.ndarray | None = None) -> "Frame":
        return Frame(
            self.time,
            positions,
            self.velocities if velocities is None else velocities,
            self.density,
            self.ids,
        )


def _check_frame_arrays(positions, velocities, density, ids) -> tuple[np.ndarray, ...]:
    positions = np.asarray(positions, dtype=np.float64)
    velocities = np.asarray(velocities, dtype=np.float64)
    density = np.asarray(density, dtype=np.float64)
    ids = np.asarray(ids, dtype=np.int64)
    n = len(ids)
    if positions.shape != (n, 3) or velocities.shape != (n, 3) or density.shape != (n,):
        raise ValueError(
            "frame arrays disagree in shape: positions "
            f"{positions.shape}, velocities {velocities.shape}, density {density.shape}, ids {ids.shape}; "
            "expected (N, 3), (N, 3), (N,), (N,)"
        )
    return positions, velocities, density, ids


ID_COUNT_SPAN = 64  # ids below this many times a frame's particle count are checked for repeats by counting
BOX_ATTR = "box"  # per non-empty step: (2, 3) min/max corners of its positions
CHECKSUM_ATTR = "crc32"  # per step: CRC-32 of each dataset's little-endian bytes, in FIELDS order


def _crc32(values: np.ndarray) -> int:
    little = np.ascontiguousarray(values, dtype=values.dtype.newbyteorder("<"))
    return zlib.crc32(memoryview(little).cast("B"))


class ParticleSequenceWriter:
    """Stream frames into an H5Part file; the file appears under its final name only on close.

    Use as a context manager. An exception inside the block removes the temporary file; so does a
    write the operating system refuses (disk full, ...), which raises ``OutputWriteError`` naming
    the file after the frame it happened in (``riverstudy.io.hdf5``).
    """

    def __init__(self, path: str | os.PathLike, attrs: dict, particle_radius: float, frame_rate: float):
        self.path = Path(path)
        self._output = contextlib.ExitStack()
        self._tmp = self._output.enter_context(atomic_output(self.path))
        try:
            self._h5 = HDF5Output(self._tmp)
            self._file = self._h5.file
            with deferred():
                for key, value in attrs.items():
                    self._file.attrs[key] = value
                self._file.attrs["particle_radius"] = float(particle_radius)
                self._file.attrs["frame_rate"] = float(frame_rate)
            self._h5.check()
        except BaseException as err:
            if hasattr(self, "_h5"):
                self._h5.abort()
            self._output.__exit__(type(err), err, err.__traceback__)
            raise
        self.particle_radius = float(particle_radius)
        self.n_frames = 0
        self._steps: list[tuple[float, int]] = []  # (time, particles) per step, for the XDMF index

    def write_frame(self, time: float, positions, velocities, density, ids) -> None:
        positions, velocities, density, ids = _check_frame_arrays(positions, velocities, density, ids)
        columns = {}
        for axis, name in enumerate(("x", "y", "z")):
            columns[name] = np.ascontiguousarray(positions[:, axis])
            columns["v" + name] = np.ascontiguousarray(velocities[:, axis])
        columns.update(density=density, id=ids)
        with deferred():
            group = self._file.create_group(f"{STEP_PREFIX}{self.n_frames}")
            group.attrs["TimeValue"] = float(time)
            for name in FIELDS:
                group.create_dataset(name, data=columns[name])
            # A checksum per dataset: a corrupted block of particle data fails on read instead of
            # passing as wrong numbers (HDF5's own Fletcher-32 filter needs chunked storage, whose
            # per-dataset bookkeeping made a reader's memory grow with every frame read).
            group.attrs[CHECKSUM_ATTR] = np.array([_crc32(columns[name]) for name in FIELDS], dtype=np.uint32)
            if len(ids):
                group.attrs[BOX_ATTR] = np.vstack([positions.min(axis=0), positions.max(axis=0)])
            del group
        self._h5.check()
        self.n_frames += 1
        self._steps.append((float(time), len(ids)))

    def write(self, frame: Frame) -> None:
        self.write_frame(frame.time, frame.positions, frame.velocities, frame.density, frame.ids)

    def set_attrs(self, **attrs) -> None:
        """Attributes known only at the end (timings, diagnostics summaries)."""
        with deferred():
            for key, value in attrs.items():
                self._file.attrs[key] = value
        self._h5.check()

    def close(self) -> None:
        try:
            with deferred():
                self._file.attrs["n_frames"] = self.n_frames
            self._h5.close()
        except BaseException as err:
            self._h5.abort()
            self._output.__exit__(type(err), err, err.__traceback__)
            raise
        self._output.close()  # renames the file to its final name
        # the viewers' index beside it (riverstudy.io.vtk), appearing with the file
        final = final_of(self.path) or self.path
        add_companion(self.path, index_path(final), particle_index_xdmf(final.name, self._steps, STEP_PREFIX))

    def abort(self) -> None:
        """Discard the file (nothing appears under the final name)."""
        self._h5.abort()
        failure = RuntimeError("writer aborted")
        self._output.__exit__(RuntimeError, failure, None)

    def __enter__(self) -> "ParticleSequenceWriter":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


METADATA_CACHE_BYTES = 4 * 2**20


def bound_metadata_cache(handle: h5py.File, size: int = METADATA_CACHE_BYTES) -> None:
    """Fix the HDF5 metadata cache of an open file at ``size`` bytes.

    HDF5's adaptive cache grows with every group and dataset touched and its memory stays with
    the process while the file is open (measured: ~100 kB per frame read), so a pass over a
    long sequence would grow with its frame count. Frames are read once, in order: a small
    fixed cache costs nothing.
    """
    config = handle.id.get_mdc_config()
    config.set_initial_size = True
    config.initial_size = size
    config.min_size = min(size, config.min_size)
    config.max_size = size
    config.incr_mode = 0  # H5C_incr__off (h5py does not export the enum)
    config.flash_incr_mode = 0  # H5C_flash_incr__off
    config.decr_mode = 0  # H5C_decr__off
    handle.id.set_mdc_config(config)


class ParticleSequenceReader:
    """Read an H5Part particle sequence frame by frame, validating its layout on open."""

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        missing = missing_reason(self.path)
        if missing:
            raise ParticleFileError(f"{self.path}: particle file {missing}")
        try:
            self._file = h5py.File(self.path, "r")
        except OSError as err:
            raise ParticleFileError(
                f"{self.path}: not a readable HDF5 file (unreadable, truncated or corrupted): {err}"
            ) from err
        bound_metadata_cache(self._file)
        try:
            self._validate()
        except BaseException:
            self._file.close()
            raise

    def _validate(self) -> None:
        try:
            attrs = dict(self._file.attrs)
            steps = [key for key in self._file.keys() if key.startswith(STEP_PREFIX)]
        except (OSError, RuntimeError, KeyError) as err:
            raise ParticleFileError(f"{self.path}: corrupted HDF5 structure: {err}") from err
        for key in REQUIRED_ROOT_ATTRS:
            if key not in attrs:
                raise ParticleFileError(f"{self.path}: root attribute '{key}' is missing")
        indices = sorted(int(key[len(STEP_PREFIX):]) for key in steps)
        if indices != list(range(len(indices))):
            raise ParticleFileError(f"{self.path}: steps are not numbered 0..{len(indices) - 1}: {indices[:10]}")
        if not indices:
            raise ParticleFileError(f"{self.path}: contains no frames (no '{STEP_PREFIX}N' groups)")
        declared = attrs.get("n_frames")
        if declared is not None and int(declared) != len(indices):
            raise ParticleFileError(
                f"{self.path}: declares {int(declared)} frames but holds {len(indices)} (truncated?)"
            )
        self.n_frames = len(indices)
        self.attrs = attrs
        self.particle_radius = self._root_number("particle_radius", RADIUS_RANGE, "m")
        self.frame_rate = self._root_number("frame_rate", FRAME_RATE_RANGE, "frames per second")
        previous = None
        for index in range(self.n_frames):
            self._check_step(index)
            time = self._step_time(index)
            if previous is not None and not time > previous:
                raise ParticleFileError(
                    f"{self.path}: {STEP_PREFIX}{index} is at TimeValue {time!r}, not after {STEP_PREFIX}{index - 1} "
                    f"at {previous!r}; expected strictly increasing frame times")
            previous = time

    def _root_number(self, key: str, allowed: tuple[float, float], unit: str) -> float:
        """A root attribute that must be a finite number in ``allowed`` (inclusive)."""
        value = self.attrs[key]
        try:
            number = float(np.asarray(value).item())
            shown = repr(number)
        except (TypeError, ValueError):
            number, shown = float("nan"), repr(value)[:80]
        low, high = allowed
        if not (math.isfinite(number) and low <= number <= high):
            raise ParticleFileError(
                f"{self.path}: root attribute '{key}' is {shown}; expected a finite number of {unit} "
                f"in [{low:g}, {high:g}]")
        return number

    def _step_time(self, index: int) -> float:
        name = f"{STEP_PREFIX}{index}"
        try:
            time = float(np.asarray(self._file[name].attrs["TimeValue"]).item())
        except (TypeError, ValueError, OSError, RuntimeError) as err:
            raise ParticleFileError(f"{self.path}: {name} attribute 'TimeValue' is not a number: {err}") from err
        if not math.isfinite(time):
            raise ParticleFileError(f"{self.path}: {name} has TimeValue {time!r}; expected a finite time in seconds")
        return time

    def _check_step(self, index: int) -> int:
        name = f"{STEP_PREFIX}{index}"
        try:
            group = self._file[name]
            missing = [field for field in FIELDS if field not in group]
            if missing:
                raise ParticleFileError(f"{self.path}: {name} is missing dataset(s) {', '.join(missing)}")
            if "TimeValue" not in group.attrs:
                raise ParticleFileError(f"{self.path}: {name} has no 'TimeValue' attribute")
            lengths = {field: group[field].shape for field in FIELDS}
        except (OSError, RuntimeError, KeyError) as err:
            raise ParticleFileError(f"{self.path}: {name} is unreadable (corrupted?): {err}") from err
        shapes = set(lengths.values())
        if len(shapes) != 1 or len(next(iter(shapes))) != 1:
            raise ParticleFileError(f"{self.path}: {name} datasets differ in shape: {lengths}")
        return next(iter(shapes))[0]

    def __len__(self) -> int:
        return self.n_frames

    def frame_size(self, index: int) -> int:
        return self._file[f"{STEP_PREFIX}{index}"]["id"].shape[0]

    def time(self, index: int) -> float:
        return float(self._file[f"{STEP_PREFIX}{index}"].attrs["TimeValue"])

    def frame(self, index: int) -> Frame:
        if not 0 <= index < self.n_frames:
            raise IndexError(f"{self.path}: frame {index} out of range 0..{self.n_frames - 1}")
        name = f"{STEP_PREFIX}{index}"
        try:
            group = self._file[name]
            data = {field: group[field][()] for field in FIELDS}
            time = float(group.attrs["TimeValue"])
            stored = group.attrs.get(CHECKSUM_ATTR)  # absent in files of other writers: not checked
        except (OSError, RuntimeError, KeyError) as err:
            raise ParticleFileError(f"{self.path}: {name} is unreadable (corrupted?): {err}") from err
        if stored is not None:
            self._check_checksums(name, data, stored)
        self._check_finite(name, data)
        self._check_unique_ids(name, data["id"])
        positions = np.column_stack([data["x"], data["y"], data["z"]]).astype(np.float64, copy=False)
        velocities = np.column_stack([data["vx"], data["vy"], data["vz"]]).astype(np.float64, copy=False)
        return Frame(time, positions, velocities, data["density"].astype(np.float64), data["id"].astype(np.int64))

    def positions(self, index: int) -> np.ndarray:
        """(N, 3) positions of one frame, read without the other datasets: for a stage that needs
        every frame's extent before it streams the frames (method A's lattice box), a whole
        ``frame`` read would read each frame twice. Checked finite; the checksums are checked
        when the frame itself is read."""
        if not 0 <= index < self.n_frames:
            raise IndexError(f"{self.path}: frame {index} out of range 0..{self.n_frames - 1}")
        name = f"{STEP_PREFIX}{index}"
        try:
            group = self._file[name]
            data = {axis: group[axis][()] for axis in ("x", "y", "z")}
        except (OSError, RuntimeError, KeyError) as err:
            raise ParticleFileError(f"{self.path}: {name} is unreadable (corrupted?): {err}") from err
        positions = np.column_stack([data["x"], data["y"], data["z"]]).astype(np.float64, copy=False)
        if not np.isfinite(positions).all():
            self.frame(index)  # names the particle and the field
        return positions

    def stored_box(self, index: int) -> np.ndarray | None:
        """(2, 3) min/max corners of one frame's positions as the writer stored them (``box``), or None
        where it did not (an empty frame, a file of another writer): a stage that needs every frame's
        extent before it streams the frames then reads no particle data for it."""
        if not 0 <= index < self.n_frames:
            raise IndexError(f"{self.path}: frame {index} out of range 0..{self.n_frames - 1}")
        box = self._file[f"{STEP_PREFIX}{index}"].attrs.get(BOX_ATTR)
        if box is None:
            return None
        box = np.asarray(box, dtype=np.float64)
        if box.shape != (2, 3) or not np.isfinite(box).all() or (box[0] > box[1]).any():
            raise ParticleFileError(f"{self.path}: {STEP_PREFIX}{index} has a broken '{BOX_ATTR}' attribute {box!r}")
        return box

    def _check_checksums(self, name: str, data: dict[str, np.ndarray], stored) -> None:
        stored = np.asarray(stored).ravel()
        if len(stored) != len(FIELDS):
            raise ParticleFileError(f"{self.path}: {name} attribute '{CHECKSUM_ATTR}' holds {len(stored)} values; "
                                    f"expected one per dataset ({len(FIELDS)})")
        for field, expected in zip(FIELDS, stored):
            actual = _crc32(data[field])
            if actual != int(expected):
                raise ParticleFileError(
                    f"{self.path}: {name} dataset '{field}' is corrupted: its CRC-32 is {actual:#010x} but the "
                    f"file recorded {int(expected):#010x} when it was written"
                )

    def _check_finite(self, name: str, data: dict[str, np.ndarray]) -> None:
        """Every stage reads frames through here: NaN/inf never reaches a method or a metric."""
        bad = {field: np.flatnonzero(~np.isfinite(data[field])) for field in FLOAT_FIELDS}
        bad = {field: rows for field, rows in bad.items() if len(rows)}
        if not bad:
            return
        field, rows = min(bad.items(), key=lambda item: item[1][0])
        first = int(rows[0])
        count = sum(len(rows) for rows in bad.values())
        raise ParticleFileError(
            f"{self.path}: {name} holds {count} NaN or inf value(s) in {', '.join(bad)}: particle {first} "
            f"(id {int(data['id'][first])}) has {field} = {float(data[field][first])!r}; expected finite "
            "positions, velocities and densities"
        )

    def _check_unique_ids(self, name: str, ids: np.ndarray) -> None:
        """Every stage pairs particles across frames by id: one id twice in a frame is a broken file."""
        if len(ids) == 0:
            return
        if ids.min() >= 0 and ids.max() < ID_COUNT_SPAN * len(ids):
            # ids as an emitter numbers them (0, 1, 2, ... minus the removed): counted in one pass, where
            # sorting a frame took about as long as reading it
            counts = np.bincount(ids)
            repeated = np.flatnonzero(counts > 1)
        else:
            ordered = np.sort(ids, kind="stable")
            repeated = np.unique(ordered[1:][ordered[1:] == ordered[:-1]])
        if len(repeated):
            first = int(repeated[0])
            rows = np.flatnonzero(ids == first)[:2]
            raise ParticleFileError(
                f"{self.path}: {name} holds {len(repeated)} particle id(s) more than once: id {first} "
                f"at particles {int(rows[0])} and {int(rows[1])}; expected unique ids within a frame")

    def __iter__(self) -> Iterator[Frame]:
        for index in range(self.n_frames):
            yield self.frame(index)

    def close(self) -> None:
        self._file.close()

    def __enter__(self) -> "ParticleSequenceReader":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class InMemorySequence:
    """Frames held in memory, read like a ``ParticleSequenceReader``.

    The methods' sequence functions stream frames from a reader; the library API
    (``riverstudy.methods``) hands them its callers' arrays through this, so a call from
    Python and a stage run on files go through the same code.
    """

    def __init__(self, frames: list[Frame], particle_radius: float, frame_rate: float = 1.0,
                 label: str = "frames", attrs: dict | None = None):
        self.frames = list(frames)
        if not self.frames:
            raise ParticleFileError(f"{label}: no frames")
        self.path = label
        self.particle_radius = float(particle_radius)
        if not (math.isfinite(self.particle_radius) and RADIUS_RANGE[0] <= self.particle_radius <= RADIUS_RANGE[1]):
            raise ParticleFileError(f"{label}: particle radius {particle_radius!r} m is not allowed; allowed: a "
                                    f"finite number in [{RADIUS_RANGE[0]:g}, {RADIUS_RANGE[1]:g}] m")
        self.frame_rate = float(frame_rate)
        self.attrs = dict(attrs or {})
        self.n_frames = len(self.frames)

    def __len__(self) -> int:
        return self.n_frames

    def frame_size(self, index: int) -> int:
        return len(self.frames[index])

    def time(self, index: int) -> float:
        return self.frames[index].time

    def frame(self, index: int) -> Frame:
        return self.frames[index]

    def positions(self, index: int) -> np.ndarray:
        return self.frames[index].positions

    def __iter__(self) -> Iterator[Frame]:
        return iter(self.frames)


class FrameCollector:
    """A writer that keeps the frames in memory (the library API's counterpart of
    ``ParticleSequenceWriter``): ``frames`` in write order, ``attrs`` as set."""

    def __init__(self, particle_radius: float, frame_rate: float = 1.0):
        self.particle_radius = float(particle_radius)
        self.frame_rate = float(frame_rate)
        self.frames: list[Frame] = []
        self.attrs: dict = {}

    def write(self, frame: Frame) -> None:
        self.frames.append(frame)

    def write_frame(self, time: float, positions, velocities, density, ids) -> None:
        self.write(Frame(float(time), *_check_frame_arrays(positions, velocities, density, ids)))

    def set_attrs(self, **attrs) -> None:
        self.attrs.update(attrs)


def read_sequence(path: str | os.PathLike) -> list[Frame]:
    """All frames at once: for small sequences (tests, figures of a few frames) only."""
    with ParticleSequenceReader(path) as reader:
        return list(reader)


def check_paired(reader: ParticleSequenceReader, other: ParticleSequenceReader) -> None:
    """Sequences compared frame by frame must hold the same number of frames."""
    if len(reader) != len(other):
        raise ParticleFileError(
            f"{reader.path} holds {len(reader)} frames but {other.path}, which it is paired with, "
            f"holds {len(other)}; paired sequences must hold the same number of frames"
        )
