"""Method B's groups (the paper's Figure 5): centroids, cross-section axes, scales and det(S_i).

Input: the groups table of ``riverstudy deform-pca`` (one row per (frame, group); frame -1 for
the grouping of all frames superimposed). Per variant (B, B-flow) one row of panels:

* plan view (x-y): reference and target group centroids joined in group order (the mean
  trajectories), each group's principal cross-section axes drawn through its centroid as
  segments of ±1 std dev (axis 1 runs across the stream; axis 2 is near-vertical, so its
  plan projection is short), flagged groups circled, group numbers where they do not crowd;
* cross-section std devs of reference and target per group along both axes;
* the per-axis scales s_t, s_1, s_2 and det(S_i) = s_t s_1 s_2, the group's volume ratio
  (below 1: the fitted water is squeezed, e.g. the paper's "too narrow across the stream").
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from matplotlib.ticker import MaxNLocator

from riverstudy.io.tables import read_table
from riverstudy.viz.plots import FIGURE_WIDTH, plt, save_figure

AXES = ("axis1", "axis2")
GROUP_COLUMNS = (["frame", "group", "valid", "det_S", "flags", "scale_tangent", "scale_axis1", "scale_axis2"]
                 + [f"{role}_{name}_{c}" for role in ("ref", "target") for name in ("centroid", *AXES) for c in "xyz"]
                 + [f"{role}_std{k}" for role in ("ref", "target") for k in (1, 2)])
REFERENCE_COLOR = "#4c72b0"
TARGET_COLOR = "#dd8452"
SCALE_COLORS = {"scale_tangent": "#8c8c8c", "scale_axis1": "#55a868", "scale_axis2": "#8172b3", "det_S": "#c44e52"}


def read_groups(path) -> pd.DataFrame:
    return read_table(path, GROUP_COLUMNS)


def select_frame(table: pd.DataFrame, frame: int, source: str = "groups table") -> tuple[pd.DataFrame, int]:
    """The rows of one fit: the superimposed grouping (frame -1) if the table holds it, otherwise
    frame ``frame`` of the per-frame fits (negative: from the last)."""
    frames = sorted(int(f) for f in table["frame"].unique())
    if -1 in frames:
        chosen = -1
    else:
        index = frame + len(frames) if frame < 0 else frame
        if not 0 <= index < len(frames):
            raise ValueError(f"{source}: render.frame = {frame} is out of range for its {len(frames)} fitted frames")
        chosen = frames[index]
    rows = table[table["frame"] == chosen].sort_values("group")
    if rows.empty:
        raise ValueError(f"{source}: no group rows")
    return rows, chosen


def _vectors(rows: pd.DataFrame, prefix: str) -> np.ndarray:
    return rows[[f"{prefix}_{c}" for c in "xyz"]].to_numpy(dtype=float)


def axis_segments(rows: pd.DataFrame, role: str, axis: int) -> np.ndarray:
    """(G, 2, 2) plan-view segments centroid +- std_k * axis_k of ``role`` ("ref" or "target")."""
    centroids = _vectors(rows, f"{role}_centroid")
    direction = _vectors(rows, f"{role}_axis{axis}")
    half = direction * rows[f"{role}_std{axis}"].to_numpy(dtype=float)[:, None]
    return np.stack([centroids - half, centroids + half], axis=1)[:, :, :2]


def flagged(rows: pd.DataFrame) -> pd.Series:
    """Groups with any flag other than ``ok`` (or not valid)."""
    flags = rows["flags"].fillna("ok").astype(str)
    return (flags != "ok") | ~rows["valid"].astype(bool)


def spread_labels(points: np.ndarray, spacing: float) -> list[int]:
    """Indices of ``points`` (in order) to label so that no two labelled ones are closer than
    ``spacing``: group numbers that do not overlap."""
    chosen: list[int] = []
    for index, point in enumerate(points):
        if all(np.hypot(*(point - points[other])) >= spacing for other in chosen):
            chosen.append(index)
    return chosen


def flag_summary(rows: pd.DataFrame) -> str:
    """'flagged: too_few (groups 3, 5); empty (7)' for the flagged groups, '' when none is."""
    bad = rows[flagged(rows).to_numpy()]
    if bad.empty:
        return ""
    by_flag: dict[str, list[str]] = {}
    for _, row in bad.iterrows():
        flag = str(row["flags"]) if str(row["flags"]) not in ("ok", "nan") else "not valid"
        by_flag.setdefault(flag, []).append(str(int(row["group"])))
    return "flagged: " + "; ".join(f"{flag} ({', '.join(groups)})" for flag, groups in by_flag.items())


def _plan_view(ax, rows: pd.DataFrame, banks) -> None:
    from matplotlib.collections import LineCollection

    for lines, style in banks:
        for line in lines:
            ax.plot(line[:, 0], line[:, 1], **style)
    for role, color, name, marker in (("ref", REFERENCE_COLOR, "reference (on T0)", "o"),
                                      ("target", TARGET_COLOR, "target (on T1)", "s")):
        centroids = _vectors(rows, f"{role}_centroid")
        ax.plot(centroids[:, 0], centroids[:, 1], "-", color=color, lw=1, alpha=0.6)
        ax.scatter(centroids[:, 0], centroids[:, 1], s=16, color=color, marker=marker, zorder=3,
                   label=f"{name}: centroids")
        for axis, width in ((1, 1.8), (2, 1.0)):
            ax.add_collection(LineCollection(axis_segments(rows, role, axis), colors=color, linewidths=width,
                                             linestyles="-" if axis == 1 else ":", zorder=2))
    bad = flagged(rows).to_numpy()
    if bad.any():
        centroids = _vectors(rows, "target_centroid")[bad]
        ax.scatter(centroids[:, 0], centroids[:, 1], s=120, facecolors="none", edgecolors="#c44e52", lw=1.2,
                   zorder=4, label="flagged group")
    targets = _vectors(rows, "target_centroid")[:, :2]
    extent = np.ptp(np.vstack([targets, _vectors(rows, "ref_centroid")[:, :2]]), axis=0).max()
    for index in spread_labels(targets, 0.06 * extent):
        ax.annotate(str(int(rows["group"].iloc[index])), targets[index], textcoords="offset points", xytext=(3, 3),
                    fontsize=6.5, color="#444444")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, alpha=0.25)


def _std_panel(ax, rows: pd.DataFrame) -> None:
    groups = rows["group"].to_numpy()
    for axis, style in ((1, "-"), (2, "--")):
        for role, color in (("ref", REFERENCE_COLOR), ("target", TARGET_COLOR)):
            ax.plot(groups, rows[f"{role}_std{axis}"], style, marker=".", color=color,
                    label=f"{'reference' if role == 'ref' else 'target'} $\\sigma_{axis}$")
    ax.set_ylabel("cross-section\nstd dev [m]")
    ax.set_title("axis 1 (solid): across, axis 2 (dashed): depth", fontsize=7.5)
    ax.grid(True, alpha=0.25)
    ax.tick_params(labelbottom=False)


def _scale_panel(ax, rows: pd.DataFrame) -> None:
    groups = rows["group"].to_numpy()
    names = {"scale_tangent": "$s_t$ (along the flow)", "scale_axis1": "$s_1$ (across)", "scale_axis2": "$s_2$ (depth)",
             "det_S": "det($S_i$) (volume ratio)"}
    for column, name in names.items():
        ax.plot(groups, rows[column], "-" if column == "det_S" else "--", marker="o" if column == "det_S" else ".",
                color=SCALE_COLORS[column], lw=2 if column == "det_S" else 1, label=name)
    ax.axhline(1.0, color="black", lw=0.8, ls=":")
    bad = flagged(rows).to_numpy()
    if bad.any():  # flagged groups ringed here too; which flag is said once, below the panel
        ax.scatter(rows["group"][bad], rows["det_S"][bad], s=70, facecolors="none", edgecolors="#c44e52", lw=1.1,
                   zorder=4)
    ax.set_xlabel("group" + (f"\n{flag_summary(rows)}" if bad.any() else ""))
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_ylabel("scale")
    ax.set_title(f"det(S): mean {rows['det_S'].mean():.3g}, range {rows['det_S'].min():.3g} to "
                 f"{rows['det_S'].max():.3g}", fontsize=7.5)
    ax.grid(True, alpha=0.25)


def groups_figure(path, variants: list[tuple[str, pd.DataFrame]], frame: int = -1, banks=(), title: str = "",
                  metadata: dict | None = None) -> None:
    """One row per (name, groups table): the plan view on the left, the std devs above the scales
    on the right; ``banks`` are (list of (K, 2) polylines, plot style). One legend below."""
    if not variants:
        raise ValueError("groups_figure: no groups table given")
    fig = plt.figure(figsize=(FIGURE_WIDTH, 3.3 * len(variants) + 0.9), layout="constrained")
    grid = fig.add_gridspec(2 * len(variants), 2, width_ratios=[1.35, 1.0])
    std_axes = []
    for index, (name, table) in enumerate(variants):
        rows, chosen = select_frame(table, frame, name)
        plan = fig.add_subplot(grid[2 * index:2 * index + 2, 0])
        std_ax = fig.add_subplot(grid[2 * index, 1])
        scale_ax = fig.add_subplot(grid[2 * index + 1, 1], sharex=std_ax)
        _plan_view(plan, rows, banks)
        which = "all frames superimposed" if chosen == -1 else f"frame {chosen}"
        plan.set_title(f"{name}: {len(rows)} groups ({which})", fontsize=8.5)
        _std_panel(std_ax, rows)
        _scale_panel(scale_ax, rows)
        std_axes.append((plan, std_ax, scale_ax))
    handles, labels = {}, {}
    for axes in std_axes:
        for ax in axes:
            for handle, label in zip(*ax.get_legend_handles_labels()):
                handles.setdefault(label, handle)
    from matplotlib.lines import Line2D

    segments = [(Line2D([], [], color="#555555", lw=1.8), "axis 1 \u00b11 std dev (plan view)"),
                (Line2D([], [], color="#555555", lw=1.0, ls=":"), "axis 2 \u00b11 std dev (plan view)")]
    entries = list(handles.items()) + [(label, handle) for handle, label in segments]
    fig.legend([handle for _, handle in entries], [label for label, _ in entries], loc="outside lower center",
               ncol=3, frameon=False)
    if title:
        fig.suptitle(title)
    save_figure(fig, path, metadata=metadata)


def channel_banks(terrain, samples: int = 200) -> list[np.ndarray]:
    """Plan-view bank lines (n = +-halfwidth) and the centreline of a terrain, as (K, 2) polylines."""
    s = np.linspace(0.0, terrain.length, samples)
    lines = []
    for side in (-1.0, 0.0, 1.0):
        x, y = terrain.from_channel(s, side * terrain.halfwidth(s))
        lines.append(np.column_stack([x, y]))
    return lines
