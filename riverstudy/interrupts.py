"""SIGINT and SIGTERM end a stage the same way: an ``Interrupted`` exception unwinds it.

``riverstudy.cli.main`` installs the handler (``handled``), so every stage gets it in one place:
the exception is a ``KeyboardInterrupt``, so the atomic writers remove their temporary files as
they do on Ctrl-C, and the CLI prints one ``error:`` line and exits with 128 + the signal number
(130, 143). SIGTERM matters because it is what schedulers (SLURM, Snakemake's executors, ``kill``)
send.

While HDF5 is in the middle of an I/O call that runs Python code (the guarded writer's file object,
``riverstudy.io.hdf5``), an exception raised there would reach HDF5 as a failed write and leave
the library in a state it crashes in; code that calls h5py on an open output therefore runs under
``deferred()``: a signal arriving there is raised when the block ends.
"""

from __future__ import annotations

import contextlib
import os
import signal
from typing import Iterator

SIGNALS = (signal.SIGINT, signal.SIGTERM)


class Interrupted(KeyboardInterrupt):
    """The process got SIGINT or SIGTERM; ``signum`` says which."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = int(signum)

    @property
    def name(self) -> str:
        return signal.Signals(self.signum).name

    def __str__(self) -> str:
        return f"interrupted by {self.name}"


_depth = 0  # nesting of deferred() blocks
_pending: int | None = None  # a signal that arrived inside one
_raised = False  # the first signal unwinds; a second one while it does ends the process outright


def _handler(signum, frame) -> None:
    global _pending, _raised
    if _raised:  # asked twice: stop now, as without the handler (temporary files may stay)
        signal.signal(signum, signal.SIG_DFL)
        os.kill(os.getpid(), signum)
        return
    if _depth:
        _pending = signum
        return
    _raised = True
    raise Interrupted(signum)


@contextlib.contextmanager
def handled() -> Iterator[None]:
    """Route SIGINT and SIGTERM to ``Interrupted`` inside the block (main thread; a SIGINT ignored
    by the parent, as for a job started in the background, stays ignored); the previous handlers
    come back afterwards."""
    global _pending, _raised
    _pending, _raised = None, False
    previous = {}
    for signum in SIGNALS:
        if signum == signal.SIGINT and signal.getsignal(signum) == signal.SIG_IGN:
            continue
        previous[signum] = signal.signal(signum, _handler)
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)


@contextlib.contextmanager
def deferred() -> Iterator[None]:
    """Hold SIGINT/SIGTERM until the block ends, then raise ``Interrupted`` (nestable)."""
    global _depth, _pending, _raised
    _depth += 1
    try:
        yield
    finally:
        _depth -= 1
    if _depth == 0 and _pending is not None and not _raised:
        signum, _pending = _pending, None
        _raised = True
        raise Interrupted(signum)
