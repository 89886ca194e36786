"""HDF5 outputs that fail cleanly when the storage refuses a write (disk full, quota, I/O error).

HDF5 (2.0 here, through h5py) does not survive a failed write: the error surfaces in the
destructor of whatever dataset was being closed ("Exception ignored in ... _dealloc", hundreds of
lines), the next flush or close crashes the process (SIGSEGV, exit 139), and the temporary file
stays. So HDF5 never sees a failed write: every output is written through ``WriteGuard``, a file
object for h5py's ``fileobj`` driver that writes with ``os.pwrite`` and, once the operating system
refuses a write, records the error and keeps what HDF5 writes from then on in memory (reads see
it), so the library goes on consistently until the file is closed. The writer checks the guard
(``HDF5Output.check``) after each step it takes and at close, and raises the recorded error as
``OutputWriteError`` naming the output; ``atomic_outputs`` then removes the temporary file.

HDF5 calls on an open output run under ``riverstudy.interrupts.deferred``: a SIGINT or SIGTERM
raised inside the guard's methods (Python code called by HDF5) would reach HDF5 as a failed write.
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path
from typing import Iterator

import h5py

from riverstudy.interrupts import deferred
from riverstudy.io.atomic import write_error


class WriteGuard:
    """A read-write binary file at ``path`` for h5py's ``fileobj`` driver that never fails a write.

    Before the first refused write, reads and writes go to the file; after it, writes go to an
    in-memory overlay (what HDF5 writes in the rest of one step and at close) that reads see.
    """

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        self.error: OSError | None = None
        self._fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_TRUNC, 0o666)
        self._position = 0
        self._size = 0  # logical size: the file's, or beyond it what the overlay holds
        self._overlay: list[tuple[int, bytes]] = []

    # -------------------------------------------------------------- the file object h5py calls
    def seek(self, offset: int, whence: int = os.SEEK_SET) -> int:
        if whence == os.SEEK_SET:
            self._position = offset
        elif whence == os.SEEK_CUR:
            self._position += offset
        else:
            self._position = self._end() + offset
        return self._position

    def tell(self) -> int:
        return self._position

    def write(self, data) -> int:
        data = memoryview(data).cast("B")
        size, done = len(data), 0
        if self.error is None:
            try:
                while done < size:
                    done += os.pwrite(self._fd, data[done:], self._position + done)
            except OSError as err:
                self.error = err
        if done < size:
            self._overlay.append((self._position + done, bytes(data[done:])))
        self._position += size
        self._size = max(self._size, self._position)
        return size

    def read(self, size: int = -1) -> bytes:
        start = self._position
        if size is None or size < 0:
            size = max(self._end() - start, 0)
        data = bytearray(os.pread(self._fd, size, start))
        if self._overlay:
            available = max(min(size, self._end() - start), 0)
            data.extend(bytes(max(available - len(data), 0)))
            for offset, chunk in self._overlay:  # in write order: later writes win
                low, high = max(offset, start), min(offset + len(chunk), start + len(data))
                if low < high:
                    data[low - start:high - start] = chunk[low - offset:high - offset]
        self._position += len(data)
        return bytes(data)

    def readinto(self, buffer) -> int:
        data = self.read(len(buffer))
        memoryview(buffer).cast("B")[: len(data)] = data
        return len(data)

    def truncate(self, size: int | None = None) -> int:
        size = self._position if size is None else size
        if self.error is None:
            try:
                os.ftruncate(self._fd, size)
            except OSError as err:
                self.error = err
        self._size = size
        return size

    def flush(self) -> None:
        pass  # writes are unbuffered

    def readable(self) -> bool:
        return True

    def writable(self) -> bool:
        return True

    def seekable(self) -> bool:
        return True

    # ---------------------------------------------------------------------------------- ours
    def _end(self) -> int:
        return max(os.fstat(self._fd).st_size, self._size)

    def close(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1

    def check(self) -> None:
        """Raise the first refused write as ``OutputWriteError`` naming the output."""
        if self.error is not None:
            raise write_error(self.error, self.path) from self.error


class HDF5Output:
    """An ``h5py.File`` open for writing at ``path`` through a ``WriteGuard``."""

    def __init__(self, path: str | os.PathLike):
        with deferred():
            try:
                self.guard = WriteGuard(path)
            except OSError as err:
                raise write_error(err, Path(path)) from err
            try:
                self.file = h5py.File(self.guard, "w")
            except BaseException:
                self.guard.close()
                raise
        try:
            self.guard.check()
        except BaseException:
            self.abort()
            raise

    def check(self) -> None:
        self.guard.check()

    def close(self) -> None:
        """Close the file; raise if any write was refused."""
        with deferred():
            try:
                self.file.close()
            finally:
                self.guard.close()
        self.guard.check()

    def abort(self) -> None:
        """Close the file after a failure (the caller removes it); never raises on its own account."""
        with deferred():
            try:
                self.file.close()
            except Exception:  # noqa: BLE001 - the file is discarded; the first error is what counts
                pass
            finally:
                self.guard.close()


@contextlib.contextmanager
def hdf5_output(path: str | os.PathLike) -> Iterator[h5py.File]:
    """``h5py.File`` for writing at ``path`` (a temporary of ``atomic_outputs``), closed and checked at
    the end of the block; the block runs with SIGINT/SIGTERM deferred."""
    output = HDF5Output(path)
    try:
        with deferred():
            yield output.file
    except BaseException:
        output.abort()
        raise
    output.close()
