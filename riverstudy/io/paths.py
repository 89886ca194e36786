"""What a path names: whether an input is there (a symlink loop is not "missing"), and whether
two paths are the same file (the stages refuse an output that is one of their inputs)."""

from __future__ import annotations

import errno
import os


def missing_reason(path: str | os.PathLike) -> str | None:
    """Why nothing can be read at ``path`` ("does not exist", "is a symbolic link loop ..."), or
    None when it exists (what it is, is the reader's business)."""
    try:
        os.stat(path)
    except OSError as err:
        if err.errno == errno.ELOOP:
            return "is a symbolic link loop (too many levels of symbolic links)"
        if err.errno in (errno.ENOENT, errno.ENOTDIR):
            if os.path.islink(path):
                return f"does not exist (a broken symbolic link to {os.readlink(path)!r})"
            return "does not exist"
        if err.errno == errno.ENAMETOOLONG:
            return "has a name too long for the file system"
        return f"cannot be accessed: {err.strerror}"
    return None


def file_identity(path: str | os.PathLike) -> tuple:
    """A key equal for two paths exactly when they name the same file: device and inode where the
    file exists (hard links, symlinks, ``..``), else the fully resolved path."""
    try:
        info = os.stat(path)
    except OSError:
        return ("path", os.path.realpath(os.path.abspath(path)))
    return ("inode", info.st_dev, info.st_ino)


def same_file(first: str | os.PathLike, second: str | os.PathLike) -> bool:
    return file_identity(first) == file_identity(second) or (
        os.path.realpath(os.path.abspath(first)) == os.path.realpath(os.path.abspath(second)))
