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
from riverstudy.metrics.columns import PROFILE_COLUMNS
from riverstudy.viz.plots import display_name, figure, legend_below, method_order, method_style, save_figure, style_legend

FLOOR_COLOR = "#8c8c8c"
# two series of a panel closer than this share of the panel's range wherever both have a value
# (and sharing most of their bins) look like one line: the later is offset along s and dashed,
# and the legend says which it matches
COINCIDE = 0.015
SHARED_BINS = 0.7
DODGE = 0.18  # offset along s of coinciding series, in bin widths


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


def coinciding(series: dict[str, np.ndarray], tolerance: float = COINCIDE) -> dict[str, str]:
    """{label: the earlier label it coincides with} for the series of one panel (equal-length
    arrays by bin, NaN = no value): closer than ``tolerance`` times the panel's range wherever
    both have a value, in at least ``SHARED_BINS`` of the bins either has."""
    values = np.concatenate([np.ravel(v) for v in series.values()]) if series else np.array([])
    values = values[np.isfinite(values)]
    reach = tolerance * (float(np.ptp(values)) if len(values) else 0.0)
    matches = {}
    labels = list(series)
    for index, label in enumerate(labels):
        for earlier in labels[:index]:
            if earlier in matches:
                continue
            a, b = series[label], series[earlier]
            both = np.isfinite(a) & np.isfinite(b)
            either = np.isfinite(a) | np.isfinite(b)
            if both.sum() >= max(1, SHARED_BINS * either.sum()) and np.max(np.abs(a[both] - b[both])) <= reach:
                matches[label] = earlier
                break
    return matches


def panel_series(profiles: pd.DataFrame, labels: list[str]) -> dict[str, dict[str, np.ndarray]]:
    """{panel metric: {label: values by s-bin}} of the three panels, on one common set of bins."""
    panels = {}
    for metric, unit in (("width_candidate", "m"), ("width_ratio", "1"), ("depth_ratio", "1")):
        frames = {label: profile_series(profiles, label, metric, unit).set_index("s_bin")["value"] for label in labels}
        bins = sorted(set().union(*(frame.index for frame in frames.values())))
        panels[metric] = {label: frame.reindex(bins).to_numpy(dtype=float) for label, frame in frames.items()}
    return panels


def coinciding_labels(profiles: pd.DataFrame, labels: list[str]) -> dict[str, str]:
    """Labels that coincide with an earlier one in any panel (``coinciding``), and which."""
    same: dict[str, str] = {}
    for series in panel_series(profiles, labels).values():
        for label, earlier in coinciding(series).items():
            same.setdefault(label, same.get(earlier, earlier))
    return same


def width_figure(path, profiles: pd.DataFrame, floor: pd.DataFrame | None = None, title: str = "",
                 metadata: dict | None = None) -> None:
    """Three panels along s: widths (m), width ratio, depth ratio; one line per label, coloured
    and marked by method. Labels whose ratios coincide with an earlier label's are offset along
    s, dashed, and named in the legend ("= A")."""
    labels = method_order(profiles["label"])
    styles = method_style(labels)
    same = coinciding_labels(profiles, labels)
    groups: dict[str, list[str]] = {}
    for label in labels:
        groups.setdefault(same.get(label, label), []).append(label)
    fig, axes = figure(3, 1, 5.1, sharex=True)
    axes = axes[:, 0]
    truth = profile_series(profiles, labels[0], "width_truth", "m")
    bin_width = float(np.median(truth["s_hi"] - truth["s_lo"])) if len(truth) else 0.0
    axes[0].plot(truth["s"], truth["value"], color="black", lw=2.0)
    floor_label = None
    if floor is not None and not floor.empty:
        floor_label = floor["label"].iloc[0]
    for metric, ax in (("width_ratio", axes[1]), ("depth_ratio", axes[2])):
        ax.axhline(1.0, color="black", lw=1.1)
        if floor_label is not None:
            series = profile_series(floor, floor_label, metric, "1")
            deviation = np.abs(series["value"].to_numpy(dtype=float) - 1.0)
            ax.fill_between(series["s"], 1.0 - deviation, 1.0 + deviation, color=FLOOR_COLOR, alpha=0.25, lw=0)
    names = {}
    for label in labels:
        color, marker = styles[label]
        members = groups[same.get(label, label)]
        rank = members.index(label)
        shift = DODGE * bin_width * (rank - 0.5 * (len(members) - 1)) if len(members) > 1 else 0.0
        line = dict(color=color, marker=marker, ms=4.5 if rank == 0 else 4.0, lw=1.3 if rank == 0 else 1.1,
                    ls="-" if rank == 0 else (0, (4, 2)), mfc=color if rank == 0 else "none", zorder=3 + rank)
        width = profile_series(profiles, label, "width_candidate", "m")
        axes[0].plot(width["s"] + shift, width["value"], **line)
        errors = []
        for metric, ax in (("width_ratio", axes[1]), ("depth_ratio", axes[2])):
            series = profile_series(profiles, label, metric, "1")
            ax.plot(series["s"] + shift, series["value"], **line)
            errors.append(f"{mean_ratio_error(series):.3g}")
        name = display_name(label)
        note = f" (\u2248 {display_name(same[label])})" if label in same else ""
        names[label] = f"{name}{note}: {errors[0]} / {errors[1]}"
    axes[0].set_ylabel("wetted width [m]")
    axes[1].set_ylabel("width ratio\n(result / truth)")
    axes[2].set_ylabel("depth ratio\n(result / truth)")
    axes[2].set_xlabel("arc length s along the channel [m]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    axes[1].set_title("below 1: narrower than the ground truth", fontsize=7.5, loc="left")
    fig.align_ylabels(axes)
    if title:
        fig.suptitle(title)
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    handles, legend_names = [], []
    for label in labels:
        color, marker = styles[label]
        dashed = label in same
        handles.append(Line2D([], [], color=color, marker=marker, ls=(0, (4, 2)) if dashed else "-",
                              mfc="none" if dashed else color))
        legend_names.append(names[label])
    extra = [(Line2D([], [], color="black", lw=2.0), "ground truth (ratio 1)")]
    if floor_label is not None:
        extra.append((Patch(color=FLOOR_COLOR, alpha=0.25, lw=0), "noise floor: 1 \u00b1 |second seed's ratio \u2212 1|"))
    more, more_names = style_legend({}, None, extra)
    legend_below(fig, handles + more, legend_names + more_names, columns=3,
                 title="mean |ratio \u2212 1|, width / depth" + ("; (\u2248 X): its curve coincides with X's, so it "
                                                             "is drawn dashed and offset along s" if same else ""))
    save_figure(fig, path, metadata=metadata)
