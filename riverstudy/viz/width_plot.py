"""Width and depth profiles along the channel (the paper's "too narrow across the stream").

From the ``*_profile.csv`` tables of ``riverstudy metrics`` (one label each): the frame-averaged
wetted width of every label and of the ground truth per s-bin, and the width and depth ratios
candidate / truth, with the noise floor's ratios (the second ground-truth seed against the
first) as the band a re-simulation would fall in.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from riverstudy.io.tables import read_table
from riverstudy.metrics.compare import PROFILE_COLUMNS
from riverstudy.viz.plots import group_colors, plt, save_figure

FLOOR_COLOR = "#8c8c8c"


def read_profiles(paths) -> pd.DataFrame:
    tables = [read_table(path, PROFILE_COLUMNS).assign(source=str(path)) for path in paths]
    if not tables:
        raise ValueError("no profile table given")
    table = pd.concat(tables, ignore_index=True)
    table["terrain"] = table["terrain"].fillna("").astype(str)
    return table


def profile_series(table: pd.DataFrame, label: str, metric: str, unit: str) -> pd.DataFrame:
    """s, s_lo, s_hi and value of one label's metric, by s-bin."""
    rows = table[(table["label"] == label) & (table["metric"] == metric) & (table["unit"] == unit)]
    if rows.empty:
        raise ValueError(f"profile of {label!r} has no {metric} [{unit}] rows")
    return rows.sort_values("s_bin")[["s_bin", "s", "s_lo", "s_hi", "value"]].reset_index(drop=True)


def select_terrain(table: pd.DataFrame, terrain: str | None) -> pd.DataFrame:
    terrains = sorted(set(table["terrain"]))
    if terrain is None:
        if len(terrains) != 1:
            raise ValueError(f"the profiles span terrains {terrains}: choose one with --terrain")
        return table
    if terrain not in terrains:
        raise ValueError(f"terrain {terrain!r} is not in the profiles (has {terrains})")
    return table[table["terrain"] == terrain]


def mean_ratio_error(series: pd.DataFrame) -> float:
    """Mean |ratio - 1| over the bins with a value (the summary's width_ratio_mad of the profile)."""
    values = series["value"].to_numpy(dtype=float)
    values = values[np.isfinite(values)]
    return float(np.mean(np.abs(values - 1.0))) if len(values) else float("nan")


def width_figure(path, profiles: pd.DataFrame, floor: pd.DataFrame | None = None, title: str = "",
                 metadata: dict | None = None) -> None:
    """Three panels along s: widths (m), width ratio, depth ratio; one line per label."""
    labels = list(dict.fromkeys(profiles["label"]))
    colors = group_colors(labels)
    fig, axes = plt.subplots(3, 1, figsize=(9.0, 9.0), sharex=True)
    truth = profile_series(profiles, labels[0], "width_truth", "m")
    axes[0].plot(truth["s"], truth["value"], color="black", lw=2.2, label="ground truth")
    floor_label = None
    if floor is not None and not floor.empty:
        floor_label = floor["label"].iloc[0]
    for metric, ax in (("width_ratio", axes[1]), ("depth_ratio", axes[2])):
        ax.axhline(1.0, color="black", lw=1.2, label="ground truth (ratio 1)")
        if floor_label is not None:
            series = profile_series(floor, floor_label, metric, "1")
            deviation = np.abs(series["value"].to_numpy(dtype=float) - 1.0)
            ax.fill_between(series["s"], 1.0 - deviation, 1.0 + deviation, color=FLOOR_COLOR, alpha=0.25, lw=0,
                            label="noise floor: 1 +- |second seed's ratio - 1|")
    for label in labels:
        color = colors[label]
        width = profile_series(profiles, label, "width_candidate", "m")
        axes[0].plot(width["s"], width["value"], color=color, marker=".", lw=1.3, label=label)
        for metric, ax in (("width_ratio", axes[1]), ("depth_ratio", axes[2])):
            series = profile_series(profiles, label, metric, "1")
            ax.plot(series["s"], series["value"], color=color, marker=".", lw=1.3,
                    label=f"{label} (mean |ratio - 1| = {mean_ratio_error(series):.3g})")
    axes[0].set_ylabel("wetted width [m]")
    axes[1].set_ylabel("width ratio (candidate / truth)")
    axes[2].set_ylabel("depth ratio (candidate / truth)")
    axes[2].set_xlabel("arc length s along the channel [m]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    axes[1].set_title("below 1: narrower than the ground truth", fontsize=8, loc="left")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    save_figure(fig, path, metadata=metadata)
