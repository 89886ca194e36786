"""Atomic outputs: write under a temporary name in the target folder, rename on success.

A process killed mid-write leaves only a ``<stem>.tmp-<pid><suffix>`` file behind, never a file under
the final name, so Snakemake (and users) never mistake a partial result for a complete one.

``atomic_outputs(*paths)`` is the one mechanism: it yields a temporary path per output and renames
them all at the end of the block, after checking that every final path can take its file (none is
a directory), or renames none and removes every temporary file when the block fails. A writer
given a path that already is this process's temporary (``temporary_path``) writes it in place,
so the writers stay atomic on their own and join a stage's group of outputs unchanged.
A *companion* (``add_companion``: e.g. the ``.xdmf`` index beside a particle file) appears
under its final name together with the output it describes and is removed with it.

An operating-system error while writing (disk full, quota, read-only file system, I/O error, no
permission) becomes ``OutputWriteError``, naming the final path.
"""

from __future__ import annotations

import contextlib
import errno
import json
import math
import os
from pathlib import Path
from typing import Iterator

from riverstudy.interrupts import deferred

# errno values of a write the storage refused (whatever the file): disk full, quota, file too large,
# read-only file system, I/O error. Any other error counts as a write error when it names an output.
WRITE_ERRNOS = frozenset(
    code for code in (errno.ENOSPC, getattr(errno, "EDQUOT", None), errno.EFBIG, errno.EROFS, errno.EIO)
    if code is not None
)


class OutputPathError(ValueError):
    """An output path cannot take a file (it is a directory, say): refused before anything is renamed."""


class OutputWriteError(OSError):
    """The operating system refused to write an output; nothing was written under its final name."""

    def __init__(self, final: Path, cause: OSError):
        super().__init__(cause.errno, cause.strerror or str(cause))
        self.final = Path(final)

    def __str__(self) -> str:
        code = errno.errorcode.get(self.errno, "")
        reason = f"{self.strerror} ({code})" if code else str(self.strerror)
        return f"cannot write {self.final}: {reason}; nothing was written under that name"


def _temporary_marker() -> str:
    return f".tmp-{os.getpid()}"


def final_of(path: Path) -> Path | None:
    """The final path whose temporary (of this process) ``path`` is, or None if it is not one."""
    path, marker = Path(path), _temporary_marker()
    if path.name.endswith(marker):
        return path.with_name(path.name[: -len(marker)])
    if path.stem.endswith(marker):
        return path.with_name(path.stem[: -len(marker)] + path.suffix)
    return None


def temporary_path(final: Path) -> Path:
    """Where ``final`` is written before its rename; ``final`` itself if it already is a temporary
    of this process (an ``atomic_outputs`` block handed it out and renames it)."""
    final = Path(final)
    if final_of(final) is not None:
        return final
    # Keep the extension last: writers such as pyvista and matplotlib pick the format from it.
    return final.with_name(f"{final.stem}{_temporary_marker()}{final.suffix}")


def output_path_problem(final: str | os.PathLike) -> str | None:
    """Why ``final`` cannot take an output file, or None."""
    if Path(final).is_dir():
        return "is a directory; expected the path of a file"
    return None


def _check_can_take(final: Path) -> None:
    problem = output_path_problem(final)
    if problem:
        raise OutputPathError(f"output {final} {problem}")


def is_write_error(err: BaseException, paths=()) -> bool:
    """Whether ``err`` is an OS error of writing: a refused write, or any error naming one of ``paths``."""
    if not isinstance(err, OSError) or isinstance(err, OutputWriteError):
        return False
    return err.errno in WRITE_ERRNOS or (err.filename is not None and str(err.filename) in {str(p) for p in paths})


def write_error(err: OSError, final: Path) -> OutputWriteError:
    """``err`` as the error of writing ``final`` (the final path, also when ``final`` is a temporary)."""
    return OutputWriteError(final_of(Path(final)) or Path(final), err)


# temporary output -> [(temporary companion, final companion)], renamed with the output
_COMPANIONS: dict[Path, list[tuple[Path, Path]]] = {}


def add_companion(output: str | os.PathLike, final_companion: str | os.PathLike, text: str) -> None:
    """Write ``text`` to ``final_companion``, a file that describes ``output`` and must appear only with it.

    If ``output`` is already under its final name the companion is written now (atomically);
    if it is a temporary of an ``atomic_outputs`` block, the companion waits under a temporary
    name and is renamed when the block renames ``output`` (removed when it fails).
    """
    output, final_companion = Path(output), Path(final_companion)
    if final_of(output) is None:
        write_text_atomic(final_companion, text)
        return
    tmp = temporary_path(final_companion)
    tmp.write_text(text)
    _COMPANIONS.setdefault(output, []).append((tmp, final_companion))


@contextlib.contextmanager
def atomic_outputs(*paths: str | os.PathLike | None) -> Iterator[list[Path | None]]:
    """Temporary paths for ``paths`` (None stays None: an optional output not asked for); all are
    renamed to their final paths when the block succeeds, none when it fails (temporaries removed)."""
    finals = [None if path is None else Path(path) for path in paths]
    given = [final for final in finals if final is not None]
    temporaries = [None if final is None else temporary_path(final) for final in finals]
    try:
        for final in given:
            _check_can_take(final)
            try:
                final.parent.mkdir(parents=True, exist_ok=True)
            except OSError as err:
                raise write_error(err, final) from err
        yield temporaries
        for final, tmp in zip(finals, temporaries):
            if final is not None and not tmp.exists():
                raise FileNotFoundError(f"atomic_outputs: nothing was written to {tmp} for {final}")
        for final in given:  # all checked before any is renamed
            _check_can_take(final)
        with deferred():  # a signal does not split the renames
            for final, tmp in zip(finals, temporaries):
                if final is not None and tmp != final:
                    os.replace(tmp, final)
                    for companion, final_companion in _COMPANIONS.pop(tmp, []):
                        os.replace(companion, final_companion)
    except BaseException as err:
        for final, tmp in zip(finals, temporaries):
            if final is not None and tmp != final:
                tmp.unlink(missing_ok=True)
                for companion, _ in _COMPANIONS.pop(tmp, []):
                    companion.unlink(missing_ok=True)
        pairs = [(final, tmp) for final, tmp in zip(finals, temporaries) if final is not None]
        if is_write_error(err, [path for pair in pairs for path in pair]):
            named = [final for final, tmp in pairs if str(err.filename) in (str(final), str(tmp))]
            raise write_error(err, (named or given)[0]) from err
        raise


@contextlib.contextmanager
def atomic_output(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; rename it to ``path`` if the block succeeds."""
    with atomic_outputs(path) as (tmp,):
        yield tmp


def save_mesh(mesh, path: str | os.PathLike) -> None:
    """``mesh.save(path)`` (a pyvista dataset; VTK picks the format from the extension), raising
    ``OutputWriteError`` when VTK could not write it all: VTK reports a failed write (a full disk)
    only on its log and returns, which would leave a truncated file to be renamed as complete."""
    import pyvista as pv
    from vtkmodules.vtkCommonCore import vtkLogger

    verbosity = vtkLogger.GetCurrentVerbosityCutoff()
    vtkLogger.SetStderrVerbosity(vtkLogger.VERBOSITY_OFF)
    try:
        with pv.VtkErrorCatcher(raise_errors=True, send_to_logging=False):
            mesh.save(str(path))
    except RuntimeError as err:
        cause = OSError(errno.EIO, "VTK could not write the whole file (disk full or I/O error?)")
        raise write_error(cause, Path(path)) from err
    finally:
        vtkLogger.SetStderrVerbosity(verbosity)


@contextlib.contextmanager
def atomic_folder(path: str | os.PathLike) -> Iterator[Path]:
    """A temporary folder beside ``path``, replacing ``path`` (a folder of per-frame files) only
    when the block succeeds; removed when it fails."""
    import shutil

    final = Path(path)
    if final.exists() and not final.is_dir():
        raise OutputPathError(f"output {final} is a file; expected the path of a folder")
    staging = temporary_path(final)
    shutil.rmtree(staging, ignore_errors=True)
    staging.mkdir(parents=True)
    try:
        yield staging
        with deferred():
            if final.exists():
                shutil.rmtree(final)
            staging.rename(final)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise


def write_text_atomic(path: str | os.PathLike, text: str) -> None:
    with atomic_output(path) as tmp:
        tmp.write_text(text)


def json_ready(value):
    """Plain JSON values: numpy scalars and arrays to Python, NaN and inf to null."""
    if isinstance(value, dict):
        return {key: json_ready(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(item) for item in value]
    if hasattr(value, "tolist") and not isinstance(value, (str, bytes)):
        value = value.tolist()
        if isinstance(value, list):
            return json_ready(value)
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def write_json_atomic(path: str | os.PathLike, data: dict) -> None:
    """``data`` as indented, key-sorted strict JSON (``json_ready``), atomically."""
    write_text_atomic(path, json.dumps(json_ready(data), indent=2, sort_keys=True) + "\n")
