"""Stage cost from Snakemake ``benchmark:`` files, and speed-ups over the ground-truth run.

A benchmark file is a TSV with a header row and one row per repeat; the columns used here are
``s`` (wall time in seconds) and ``max_rss`` (peak resident memory in MB, ``NA`` when the job
ended before the first memory sample). Repeats are averaged (wall time) or maximised (memory).
A cost is the sum of several stages' wall times (e.g. method B = target simulation + fit) and the
largest of their peaks (the stages run one after another).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from riverstudy.io.paths import missing_reason

WALL_COLUMN = "s"
MEMORY_COLUMN = "max_rss"


@dataclass(frozen=True)
class StageCost:
    wall_time: float  # seconds
    max_rss: float  # MB; NaN when unknown
    sources: tuple[str, ...]

    def __add__(self, other: "StageCost") -> "StageCost":
        return StageCost(self.wall_time + other.wall_time, _nanmax(self.max_rss, other.max_rss),
                         self.sources + other.sources)


def _nanmax(a: float, b: float) -> float:
    if math.isnan(a):
        return b
    if math.isnan(b):
        return a
    return max(a, b)


def read_benchmark(path: str | os.PathLike) -> StageCost:
    """Wall time and peak memory of one Snakemake benchmark TSV."""
    path = Path(path)
    missing = missing_reason(path)
    if missing:
        raise FileNotFoundError(f"benchmark file {path} {missing}")
    try:
        table = pd.read_csv(path, sep="\t", na_values=["NA", "-"])
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as err:
        raise ValueError(f"{path}: not a Snakemake benchmark TSV: {err}") from err
    if WALL_COLUMN not in table.columns:
        raise ValueError(
            f"{path}: not a Snakemake benchmark TSV: no '{WALL_COLUMN}' column (columns: {list(table.columns)})"
        )
    if table.empty:
        raise ValueError(f"{path}: benchmark file holds no rows")
    wall = pd.to_numeric(table[WALL_COLUMN], errors="coerce")
    if wall.isna().any() or (wall < 0).any():
        raise ValueError(f"{path}: column '{WALL_COLUMN}' must hold non-negative seconds, got {list(table[WALL_COLUMN])}")
    memory = pd.to_numeric(table.get(MEMORY_COLUMN, pd.Series(dtype=float)), errors="coerce")
    peak = float(memory.max()) if memory.notna().any() else float("nan")
    return StageCost(float(wall.mean()), peak, (str(path),))


def combined_cost(paths) -> StageCost:
    """Cost of stages run one after another: wall times add up, the memory peak is the largest."""
    paths = list(paths)
    if not paths:
        raise ValueError("combined_cost: no benchmark files given")
    total = read_benchmark(paths[0])
    for path in paths[1:]:
        total = total + read_benchmark(path)
    return total


def speedup(reference_wall_time: float, wall_time: float) -> float:
    """How many times faster than the reference (ground-truth re-simulation); NaN if unknown."""
    if not (wall_time > 0) or not (reference_wall_time > 0):
        return float("nan")
    return reference_wall_time / wall_time
