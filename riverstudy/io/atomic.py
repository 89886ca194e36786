"""Atomic outputs: write under a temporary name in the target folder, rename on success.

A process killed mid-write leaves only a ``<stem>.tmp-<pid><suffix>`` file behind, never a file under
the final name, so Snakemake (and users) never mistake a partial result for a complete one.
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path
from typing import Iterator


def temporary_path(final: Path) -> Path:
    # Keep the extension last: writers such as pyvista and matplotlib pick the format from it.
    return final.with_name(f"{final.stem}.tmp-{os.getpid()}{final.suffix}")


@contextlib.contextmanager
def atomic_output(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; rename it to ``path`` if the block succeeds."""
    final = Path(path)
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = temporary_path(final)
    try:
        yield tmp
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    if not tmp.exists():
        raise FileNotFoundError(f"atomic_output: nothing was written to {tmp} for {final}")
    os.replace(tmp, final)


def write_text_atomic(path: str | os.PathLike, text: str) -> None:
    with atomic_output(path) as tmp:
        tmp.write_text(text)


def write_csv_atomic(path: str | os.PathLike, frame, **kwargs) -> None:
    """Write a pandas DataFrame as CSV atomically."""
    kwargs.setdefault("index", False)
    with atomic_output(path) as tmp:
        frame.to_csv(tmp, **kwargs)
