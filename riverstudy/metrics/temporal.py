"""Temporal coherence: how much a sequence flickers from frame to frame, against the truth's own.

A per-frame fit (method B with ``grouping: per_frame``) can jump between frames while every
per-frame error looks fine; a viewer sees the jump. Two measures, each of one sequence alone
(the comparison sets the candidate's beside the truth's):

- occupancy change: the volume of water that appears or disappears between consecutive frames,
  sum |f_t - f_(t-1)| over the volume-fraction field, relative to the mean water volume of the
  two frames (0 for a steady field; 2 for two disjoint states);
- particle acceleration: the RMS second difference of each particle's position over three
  consecutive frames (paired by id, which is stable within a sequence), times the frame rate
  squared [m/s^2]. Smooth motion has a small acceleration (gravity, the bed's push); a jump
  back and forth has one of twice the jump times the frame rate squared.
"""

from __future__ import annotations

import numpy as np

from riverstudy.io.ids import IdIndex, common_rows


def occupancy_change(field: np.ndarray, previous: np.ndarray) -> float:
    """sum |field - previous| / (sum (field + previous) / 2); NaN when both are empty."""
    if field.shape != previous.shape:
        raise ValueError(f"fields differ in shape: {field.shape} vs {previous.shape}")
    volume = 0.5 * float(field.sum() + previous.sum())
    if volume <= 0:
        return float("nan")
    return float(np.abs(field - previous).sum() / volume)


def rms_acceleration(frames: list[tuple[np.ndarray | IdIndex, np.ndarray]], frame_rate: float) -> float:
    """RMS of x_(t+1) - 2 x_t + x_(t-1), times frame_rate^2, over the particles (ids) present in all
    three ``frames`` (ids or their ``IdIndex``, positions), oldest first; NaN when none is."""
    if len(frames) != 3:
        raise ValueError(f"an acceleration needs three consecutive frames, got {len(frames)}")
    indexes = [ids if isinstance(ids, IdIndex) else IdIndex(ids) for ids, _ in frames]
    first, middle, last = common_rows(indexes)
    if len(first) == 0:
        return float("nan")
    (_, x0), (_, x1), (_, x2) = frames
    second = x2[last] - 2.0 * x1[middle] + x0[first]
    return float(np.sqrt(np.mean(np.sum(second * second, axis=1))) * frame_rate * frame_rate)


def flicker_error(candidate: np.ndarray, truth: np.ndarray) -> tuple[float, float]:
    """(ratio, error) of a candidate's mean flicker over the frames to the truth's: ratio = mean
    candidate / mean truth over the frames where both are known, error = |ratio - 1| (0 when the
    candidate flickers as much as the truth does)."""
    candidate, truth = np.asarray(candidate, dtype=np.float64), np.asarray(truth, dtype=np.float64)
    known = np.isfinite(candidate) & np.isfinite(truth)
    if not known.any():
        return float("nan"), float("nan")
    mean, truth_mean = candidate[known].mean(), truth[known].mean()
    if truth_mean <= 0:  # a steady truth: a steady candidate matches it, any flicker is infinitely more
        return (1.0, 0.0) if mean <= 0 else (float("inf"), float("inf"))
    ratio = float(mean / truth_mean)
    return ratio, abs(ratio - 1.0)


class History:
    """The last three frames (ids sorted once, positions) of one sequence, for ``rms_acceleration``."""

    def __init__(self):
        self.frames: list[tuple[IdIndex, np.ndarray]] = []

    def push(self, ids: np.ndarray, positions: np.ndarray) -> None:
        self.frames = (self.frames + [(IdIndex(ids), np.asarray(positions, dtype=np.float64))])[-3:]

    @property
    def full(self) -> bool:
        return len(self.frames) == 3
