"""Particle caches in the formats other tools write: H5Part, VTK PolyData (.vtp) and PLY points.

A *sequence* is one H5Part file (every frame inside), or per-frame ``.vtp`` / ``.ply`` files:
a folder of them or a glob pattern (``cache/frame_*.ply``), in natural order of their names
(``frame_2`` before ``frame_10``). ``open_sequence`` reads any of them frame by frame, like
``ParticleSequenceReader`` (which the methods take); ``sequence_writer`` writes frames back
in the format they came in. A stage's ``--out`` names its format (``SequenceTarget.of``): an
H5Part file name (``.h5``, ``.h5part``, ``.hdf5``), a pattern of per-frame files
(``result/frame_*.ply``: the folder, the format and the names, ``*`` the frame index), or a
name (a folder for per-frame files), written in the format of the stage's input.

Per-frame attributes, as Houdini, Blender and ParaView name them:

- positions: the points; velocities: point array ``velocity`` (3 components; also read:
  ``v``, ``vel`` or the scalars ``vx vy vz``); ``density`` (also ``rho``); ``id`` (also
  ``ids``). Missing velocities read as zero, missing densities as the rest density given,
  missing ids as 0..N-1;
- time and particle radius: VTP field data ``time`` / ``particle_radius``; PLY header comments
  ``time <seconds>`` / ``particle_radius <metres>``. A file without a time is at its index /
  ``frame_rate``.

PLY vertices are written as doubles (x, y, z, vx, vy, vz, density) and a 32-bit ``id`` (PLY has
no 64-bit integers: larger ids are refused).
"""

from __future__ import annotations

import contextlib
import glob
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import numpy as np

from riverstudy.io.particles import Frame, InMemorySequence, ParticleSequenceReader, ParticleSequenceWriter
from riverstudy.io.paths import same_file

FRAME_SUFFIXES = (".vtp", ".ply")
H5PART_SUFFIXES = (".h5", ".h5part", ".hdf5")
FORMATS = {".vtp": "vtp", ".ply": "ply", **{suffix: "h5part" for suffix in H5PART_SUFFIXES}}
FRAME_NAME = "frame_{index:05d}"


def is_h5part_name(path: str | os.PathLike) -> bool:
    """Whether ``path`` names an H5Part file (by its suffix), not a folder or pattern of frames."""
    return os.path.splitext(str(path))[1].lower() in H5PART_SUFFIXES


def is_pattern(path: str | os.PathLike) -> bool:
    """Whether ``path`` is a glob pattern (``cache/frame_*.ply``) rather than one file or folder."""
    return any(char in str(path) for char in "*?[")


def _natural_key(path: Path):
    return [int(part) if part.isdigit() else part for part in re.split(r"(\d+)", path.name)]


def sequence_files(source: str | os.PathLike) -> list[Path]:
    """The per-frame files of ``source`` (a folder, a glob pattern or one file), in natural order."""
    text = str(source)
    path = Path(text)
    if path.is_dir():
        files = [p for p in path.iterdir() if p.suffix.lower() in FRAME_SUFFIXES]
        suffixes = {p.suffix.lower() for p in files}
        if len(suffixes) > 1:
            raise ValueError(f"{path}: holds both {' and '.join(sorted(suffixes))} frames; keep one format per folder")
    elif is_pattern(text):
        files = [Path(p) for p in glob.glob(text)]
    else:
        files = [path] if path.exists() else []
    files = sorted(files, key=_natural_key)
    if not files:
        raise FileNotFoundError(f"{source}: no particle frames (.vtp or .ply files) found")
    return files


def format_of(source: str | os.PathLike) -> str:
    """``h5part``, ``vtp`` or ``ply`` (a folder or pattern: its files' format)."""
    if is_h5part_name(source):
        return "h5part"
    return FORMATS[sequence_files(source)[0].suffix.lower()]


# ------------------------------------------------------------------------------ reading
def _point_array(arrays: dict, names: tuple[str, ...], count: int):
    for name in names:
        if name in arrays:
            return np.asarray(arrays[name])
    return None


def _frame_from_arrays(points, arrays: dict, time: float, rest_density: float, where: str) -> Frame:
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    count = len(points)
    velocity = _point_array(arrays, ("velocity", "velocities", "v", "vel"), count)
    if velocity is None and all(name in arrays for name in ("vx", "vy", "vz")):
        velocity = np.column_stack([arrays["vx"], arrays["vy"], arrays["vz"]])
    velocity = np.zeros((count, 3)) if velocity is None else np.asarray(velocity, dtype=np.float64).reshape(count, 3)
    density = _point_array(arrays, ("density", "rho"), count)
    density = np.full(count, float(rest_density)) if density is None else np.asarray(density, dtype=np.float64)
    ids = _point_array(arrays, ("id", "ids"), count)
    ids = np.arange(count, dtype=np.int64) if ids is None else np.asarray(ids).astype(np.int64)
    if density.shape != (count,) or ids.shape != (count,):
        raise ValueError(f"{where}: point arrays density {density.shape} / id {ids.shape} do not match the "
                         f"{count} points")
    for name, values in (("positions", points), ("velocity", velocity), ("density", density)):
        if not np.isfinite(values).all():
            raise ValueError(f"{where}: {name} contains NaN or inf")
    if len(np.unique(ids)) != count:
        raise ValueError(f"{where}: particle ids repeat within the frame; expected unique ids")
    return Frame(float(time), points, velocity, density, ids)


def _read_vtp(path: Path, index: int, frame_rate: float, rest_density: float) -> tuple[Frame, float | None]:
    import pyvista as pv

    mesh = pv.read(path)
    arrays = {name: mesh.point_data[name] for name in mesh.point_data.keys()}
    time = float(mesh.field_data["time"][0]) if "time" in mesh.field_data else index / frame_rate
    radius = float(mesh.field_data["particle_radius"][0]) if "particle_radius" in mesh.field_data else None
    return _frame_from_arrays(mesh.points, arrays, time, rest_density, str(path)), radius


def _ply_comments(data) -> dict[str, float]:
    values = {}
    for comment in data.comments:
        key, _, value = comment.partition(" ")
        try:
            values[key] = float(value)
        except ValueError:
            continue
    return values


def _read_ply(path: Path, index: int, frame_rate: float, rest_density: float) -> tuple[Frame, float | None]:
    from plyfile import PlyData

    data = PlyData.read(str(path))
    if "vertex" not in data:
        raise ValueError(f"{path}: a PLY particle frame needs a 'vertex' element")
    vertex = data["vertex"].data
    names = vertex.dtype.names
    arrays = {name: vertex[name] for name in names}
    points = np.column_stack([vertex["x"], vertex["y"], vertex["z"]])
    comments = _ply_comments(data)
    time = comments.get("time", index / frame_rate)
    return _frame_from_arrays(points, arrays, time, rest_density, str(path)), comments.get("particle_radius")


READERS = {"vtp": _read_vtp, "ply": _read_ply}


class FileSequence:
    """Per-frame .vtp / .ply files read like a ``ParticleSequenceReader``, one frame at a time."""

    def __init__(self, source: str | os.PathLike, particle_radius: float | None = None, frame_rate: float = 1.0,
                 rest_density: float = 1000.0):
        self.files = sequence_files(source)
        self.format = FORMATS[self.files[0].suffix.lower()]
        self.path = Path(str(source))
        self.frame_rate = float(frame_rate)
        self.rest_density = float(rest_density)
        self.n_frames = len(self.files)
        self.attrs: dict = {}
        first, stored_radius = self._read(0)
        radius = particle_radius if particle_radius is not None else stored_radius
        if radius is None:
            raise ValueError(f"{source}: the frames do not record their particle radius (VTP field data or PLY "
                             "comment 'particle_radius'); give it (particle_radius=..., or the stage's "
                             "--particle-radius / --<input>-radius option)")
        self.particle_radius = float(radius)
        self._sizes: dict[int, int] = {0: len(first)}

    def _read(self, index: int) -> tuple[Frame, float | None]:
        return READERS[self.format](self.files[index], index, self.frame_rate, self.rest_density)

    def __len__(self) -> int:
        return self.n_frames

    def frame(self, index: int) -> Frame:
        frame, _ = self._read(index)
        self._sizes[index] = len(frame)
        return frame

    def positions(self, index: int) -> np.ndarray:
        return self.frame(index).positions

    def frame_size(self, index: int) -> int:
        if index not in self._sizes:
            self.frame(index)
        return self._sizes[index]

    def time(self, index: int) -> float:
        return self.frame(index).time

    def __iter__(self) -> Iterator[Frame]:
        for index in range(self.n_frames):
            yield self.frame(index)

    def close(self) -> None:
        pass

    def __enter__(self) -> "FileSequence":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def open_sequence(source: str | os.PathLike, particle_radius: float | None = None, frame_rate: float = 1.0,
                  rest_density: float = 1000.0):
    """A reader of ``source``: ``ParticleSequenceReader`` for H5Part, ``FileSequence`` otherwise."""
    if is_h5part_name(source):
        return ParticleSequenceReader(source)
    return FileSequence(source, particle_radius, frame_rate, rest_density)


def read_frames(source, particle_radius: float | None = None, frame_rate: float = 1.0,
                rest_density: float = 1000.0) -> InMemorySequence:
    """Every frame of ``source`` in memory (with its radius, frame rate and format)."""
    with open_sequence(source, particle_radius, frame_rate, rest_density) as reader:
        sequence = InMemorySequence(list(reader), reader.particle_radius, reader.frame_rate,
                                    label=str(source), attrs=dict(reader.attrs))
    sequence.format = format_of(source)
    return sequence


# ------------------------------------------------------------------------------ writing
def frame_polydata_with_metadata(frame: Frame, particle_radius: float):
    from riverstudy.io.vtk import frame_polydata

    cloud = frame_polydata(frame)
    cloud.field_data["particle_radius"] = np.array([float(particle_radius)])
    return cloud


def write_vtp(path: Path, frame: Frame, particle_radius: float) -> None:
    from riverstudy.io.atomic import atomic_output, save_mesh

    with atomic_output(path) as tmp:
        save_mesh(frame_polydata_with_metadata(frame, particle_radius), tmp)


ID_LIMIT = 2**31  # PLY's largest integer property is 32-bit


def write_ply(path: Path, frame: Frame, particle_radius: float) -> None:
    from plyfile import PlyData, PlyElement

    from riverstudy.io.atomic import atomic_output

    ids = np.asarray(frame.ids, dtype=np.int64)
    if len(ids) and (ids.min() < -ID_LIMIT or ids.max() >= ID_LIMIT):
        raise ValueError(f"{path}: particle ids up to {int(np.abs(ids).max())} do not fit PLY's 32-bit integers")
    vertex = np.empty(len(frame), dtype=[("x", "f8"), ("y", "f8"), ("z", "f8"), ("vx", "f8"), ("vy", "f8"),
                                         ("vz", "f8"), ("density", "f8"), ("id", "i4")])
    for axis, name in enumerate("xyz"):
        vertex[name] = frame.positions[:, axis]
        vertex["v" + name] = frame.velocities[:, axis]
    vertex["density"] = frame.density
    vertex["id"] = ids
    comments = [f"time {frame.time!r}", f"particle_radius {float(particle_radius)!r}", "written by riverstudy"]
    with atomic_output(path) as tmp:
        PlyData([PlyElement.describe(vertex, "vertex")], comments=comments).write(str(tmp))


FRAME_WRITERS = {"vtp": write_vtp, "ply": write_ply}


class FrameFilesWriter:
    """Writes each frame as ``<folder>/frame_00000.<format>``, ... (a writer like ``ParticleSequenceWriter``);
    ``name``: another file name template (``{index}`` the frame index), without the suffix."""

    def __init__(self, folder: str | os.PathLike, file_format: str, particle_radius: float, frame_rate: float = 1.0,
                 name: str = FRAME_NAME):
        if file_format not in FRAME_WRITERS:
            raise ValueError(f"frame format {file_format!r} is not allowed; allowed: {', '.join(FRAME_WRITERS)}")
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.format = file_format
        self.name = name
        self.particle_radius = float(particle_radius)
        self.frame_rate = float(frame_rate)
        self.n_frames = 0
        self.attrs: dict = {}

    def write(self, frame: Frame) -> None:
        path = self.folder / (self.name.format(index=self.n_frames) + "." + self.format)
        FRAME_WRITERS[self.format](path, frame, self.particle_radius)
        self.n_frames += 1

    def set_attrs(self, **attrs) -> None:
        self.attrs.update(attrs)  # per-frame files have no place for run attributes

    def close(self) -> None:
        pass

    def __enter__(self) -> "FrameFilesWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def sequence_writer(target: str | os.PathLike, file_format: str, particle_radius: float, frame_rate: float = 1.0,
                    attrs: dict | None = None, name: str = FRAME_NAME):
    """A writer of ``file_format`` (``h5part``: the file ``target``; ``vtp`` / ``ply``: the folder ``target``,
    files named by ``name``)."""
    if file_format == "h5part":
        return ParticleSequenceWriter(target, attrs or {}, particle_radius, frame_rate)
    return FrameFilesWriter(target, file_format, particle_radius, frame_rate, name)


@dataclass(frozen=True)
class SequenceTarget:
    """Where and in which format a stage writes a particle sequence: an H5Part file, or per-frame
    files in a folder (``name``: their name template, without the suffix)."""

    path: Path  # the H5Part file, or the folder of frames
    format: str  # "h5part", "vtp" or "ply"
    name: str = FRAME_NAME

    @classmethod
    def of(cls, out: str | os.PathLike, like: str | os.PathLike | None = None, file_format: str | None = None,
           option: str = "--out", hint: str = "") -> "SequenceTarget":
        """The target ``out`` names: an H5Part file name; a pattern ``folder/prefix*suffix.<vtp|ply>``
        (``*``: the frame index, 5 digits); or any other name in ``file_format`` if given, else in
        the format of the sequence ``like`` (the stage's input: a folder of frames for per-frame
        files, an H5Part file for H5Part). ``file_format`` decides over ``out``'s suffix."""
        text = str(out)
        if file_format is not None and file_format not in FORMATS.values():
            raise ValueError(f"format {file_format!r} is not allowed; allowed: h5part, {', '.join(FRAME_WRITERS)}")
        if is_pattern(text):
            folder, name = os.path.split(text)
            stem, suffix = os.path.splitext(name)
            named = FORMATS.get(suffix.lower())
            if is_pattern(folder) or stem.count("*") != 1 or is_pattern(stem.replace("*", "")) or \
                    named not in FRAME_WRITERS:
                raise ValueError(f"{option} {out}: a pattern of per-frame output files has one '*' (the frame "
                                 "index), only in the file name, and the suffix .vtp or .ply "
                                 "(e.g. result/frame_*.ply)")
            if file_format is not None and file_format != named:
                raise ValueError(f"{option} {out}: names {named} files but the format asked for is {file_format}")
            template = stem.replace("{", "{{").replace("}", "}}").replace("*", "{index:05d}")
            return cls(Path(folder or "."), named, template)
        if file_format is None and is_h5part_name(text):
            file_format = "h5part"
        if Path(text).suffix.lower() in FRAME_SUFFIXES:
            raise ValueError(f"{option} {out}: names one {Path(text).suffix} file, but per-frame output is a folder "
                             f"({Path(text).with_suffix('')}) or a pattern ({Path(text).with_suffix('')}/frame_*"
                             f"{Path(text).suffix})")
        if file_format is None and like is not None:
            file_format = format_of(like)
        if file_format is None:
            raise ValueError(f"{option} {out}: names neither an H5Part file ({', '.join(H5PART_SUFFIXES)}) nor "
                             f"per-frame files (a pattern such as result/frame_*.ply){hint}")
        return cls(Path(text), file_format)

    @property
    def file(self) -> Path | None:
        """The H5Part file, for a stage's ``atomic_outputs`` group; None for per-frame files."""
        return self.path if self.format == "h5part" else None

    def folder_problem(self, inputs=()) -> str | None:
        """Why the per-frame folder cannot be written, or None: it is a file, the working directory
        (or above it), the folder of one of the stage's ``inputs``, or holds anything but files of
        this format (a folder of frames is replaced whole, so none of a user's other files goes)."""
        if self.format == "h5part":
            return None
        folder, here = self.path, Path.cwd().resolve()
        if folder.exists() and not folder.is_dir():
            return "is a file; expected a folder for the frames"
        if folder.resolve() in (here, *here.parents):
            return "is the working directory or one of its parents; name a folder of its own for the frames"
        for source in inputs:  # a folder of frames, or the folder of a pattern's or a file's
            source_folder = str(source) if Path(str(source)).is_dir() else os.path.dirname(str(source)) or "."
            if same_file(source_folder, folder):
                return f"holds the input {source}; a stage never writes over its inputs: choose another folder"
        if folder.is_dir():
            others = sorted(entry.name for entry in folder.iterdir()
                            if entry.is_dir() or entry.suffix.lower() != "." + self.format)
            if others:
                return (f"holds {len(others)} entr{'y' if len(others) == 1 else 'ies'} other than .{self.format} "
                        f"frames (e.g. {others[0]!r}); a folder of frames is replaced whole: choose a new or "
                        "empty folder")
        return None

    def check(self, option: str = "--out", inputs=()) -> None:
        """Refuse (before any work) a folder ``folder_problem`` names a problem of."""
        problem = self.folder_problem(inputs)
        if problem:
            raise ValueError(f"{option} {self.path} {problem}")

    @contextlib.contextmanager
    def staged(self, file_tmp: Path | None) -> Iterator[Path]:
        """Where to write: ``file_tmp`` (the H5Part file's temporary in the stage's ``atomic_outputs``),
        or a temporary folder that replaces the folder of frames when the block succeeds."""
        if self.format == "h5part":
            yield file_tmp
            return
        from riverstudy.io.atomic import atomic_folder

        self.check()
        with atomic_folder(self.path) as staging:
            yield staging

    def writer(self, path: str | os.PathLike, particle_radius: float, frame_rate: float = 1.0,
               attrs: dict | None = None):
        """The writer of this target at ``path`` (from ``staged``); per-frame files have no place for
        ``attrs`` (a stage's diagnostics JSON holds its provenance)."""
        return sequence_writer(path, self.format, particle_radius, frame_rate, attrs, self.name)


def write_frames(target: str | os.PathLike, frames, file_format: str, particle_radius: float,
                 frame_rate: float = 1.0, attrs: dict | None = None) -> None:
    """Write ``frames`` as ``file_format`` (e.g. the ``format`` of the ``read_frames`` they came from)."""
    with sequence_writer(target, file_format, particle_radius, frame_rate, attrs) as writer:
        for frame in frames:
            writer.write(frame)
