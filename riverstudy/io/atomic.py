"""Atomic outputs: write under a temporary name in the target folder, rename on success.

A process killed mid-write leaves only a ``<stem>.tmp-<pid><suffix>`` file behind, never a file under
the final name, so Snakemake (and users) never mistake a partial result for a complete one.
"""

from __future__ import annotations

import contextlib
import json
import math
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
