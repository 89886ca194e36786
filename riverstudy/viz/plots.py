"""Matplotlib charts: speed versus accuracy with the Pareto front, sweeps, stability maps."""

from __future__ import annotations

import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # off-screen: figures are files, never windows
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from riverstudy.io.atomic import atomic_output  # noqa: E402
from riverstudy.metrics.pareto import pareto_front  # noqa: E402
from riverstudy.viz.metadata import write_png_metadata  # noqa: E402


def save_figure(fig, path: str | os.PathLike, dpi: int = 150, metadata: dict[str, str] | None = None) -> None:
    """Save atomically and close; ``metadata`` (``viz.metadata.figure_metadata``) goes into a PNG's text chunks."""
    try:
        with atomic_output(path) as tmp:
            fig.savefig(tmp, dpi=dpi, bbox_inches="tight")
            if metadata and Path(path).suffix.lower() == ".png":
                write_png_metadata(tmp, metadata)
    finally:
        plt.close(fig)


# readable names of the summary's noise-floor multiples (riverstudy.metrics.summary.FLOOR_COLUMNS)
ERROR_NAMES = {
    "chamfer_x_floor": "Chamfer distance",
    "hausdorff_x_floor": "Hausdorff distance (percentile)",
    "iou_error_x_floor": "1 - IoU per frame",
    "iou_time_averaged_error_x_floor": "1 - IoU of the mean flow",
    "width_ratio_mad_x_floor": "width-ratio deviation",
    "depth_ratio_mad_x_floor": "depth-ratio deviation",
    "worst_x_floor": "worst error",
}


BREAKDOWN_STYLE = {"color": "black", "ls": "-.", "lw": 1.1}
FLOOR_STYLE = {"color": "grey", "ls": ":", "lw": 1.0}


def error_name(column: str) -> str:
    return ERROR_NAMES.get(column, column)


def plain_log_ticks(ax, axis: str = "y") -> None:
    """Tick labels of a log axis as plain numbers (2, 5, 10, not powers of ten): every tick on
    axes spanning under a factor 20, else decades and the 2s and 5s between them."""
    from matplotlib.ticker import FuncFormatter

    target = ax.yaxis if axis == "y" else ax.xaxis

    def minor(value, _):
        low, high = sorted(target.get_view_interval())
        if value <= 0:
            return ""
        leading = value / 10.0 ** np.floor(np.log10(value) + 1e-9)
        if (low > 0 and high / low < 20.0) or np.isclose(leading, 2.0) or np.isclose(leading, 5.0):
            return f"{value:g}"
        return ""

    target.set_major_formatter(FuncFormatter(lambda value, _: f"{value:g}"))
    target.set_minor_formatter(FuncFormatter(minor))


def shared_legend(fig, axes) -> None:
    """One legend below the panels for the entries of all of them (each entry once)."""
    entries = {}
    for ax in axes:
        for handle, label in zip(*ax.get_legend_handles_labels()):
            entries.setdefault(label, handle)
    if entries:
        fig.legend(list(entries.values()), list(entries.keys()), loc="lower center", ncol=min(4, len(entries)),
                   fontsize=8, frameon=False, bbox_to_anchor=(0.5, -0.02))


GROUP_COLORS = ["#4c72b0", "#dd8452", "#55a868", "#c44e52", "#8172b3", "#937860", "#da8bc3", "#8c8c8c"]


def group_colors(names) -> dict[str, str]:
    """A fixed colour per distinct name, in order of first appearance."""
    unique = list(dict.fromkeys(str(name) for name in names))
    return {name: GROUP_COLORS[i % len(GROUP_COLORS)] for i, name in enumerate(unique)}


def plottable(cost: np.ndarray, error: np.ndarray) -> np.ndarray:
    """Points a log-log chart can show: finite, positive cost and error."""
    return np.isfinite(cost) & np.isfinite(error) & (cost > 0) & (error > 0)


def speed_accuracy(path, labels, cost, errors: dict[str, np.ndarray], floor_multiple: float | None = None,
                   reference_cost: float | dict[str, float] | None = None, title: str = "", groups=None,
                   metadata: dict[str, str] | None = None) -> None:
    """Write the chart of ``speed_accuracy_figure`` (same arguments) to ``path``."""
    fig = speed_accuracy_figure(labels, cost, errors, floor_multiple, reference_cost, title, groups)
    save_figure(fig, path, metadata=metadata)


def speed_accuracy_figure(labels, cost, errors: dict[str, np.ndarray], floor_multiple: float | None = None,
                          reference_cost: float | dict[str, float] | None = None, title: str = "", groups=None):
    """One panel per error measure: error (noise-floor units) against wall time, Pareto front marked.

    ``groups`` (e.g. the terrain of each point) colours the points; each group gets its own
    Pareto front and, with ``reference_cost`` as {group: cost}, its own ground-truth cost line.
    Points that a log-log chart cannot show (NaN, infinite or zero error, unknown cost) are
    listed above the panel.
    """
    labels = [str(label) for label in labels]
    cost = np.asarray(cost, dtype=float)
    grouped = groups is not None
    groups = np.array([str(g) for g in groups] if grouped else [""] * len(labels))
    colors = group_colors(groups)
    if not isinstance(reference_cost, dict):
        reference_cost = {"": reference_cost} if reference_cost else {}
    fig, axes = plt.subplots(1, len(errors), figsize=(6.0 * len(errors), 4.8), squeeze=False)
    for ax, (name, error) in zip(axes[0], errors.items()):
        error = np.asarray(error, dtype=float)
        shown = plottable(cost, error)
        for group, color in colors.items():
            members = shown & (groups == group)
            ax.scatter(cost[members], error[members], color=color, zorder=3, label=group or None)
            front = pareto_front(np.where(members, cost, np.nan), np.where(members, error, np.nan))
            if len(front):
                ax.step(cost[front], error[front], where="post", color=color, lw=1.5, alpha=0.8, zorder=2, gid=f"pareto:{group}",
                        label=f"Pareto front{' ' + group if group else ''}")
            if reference_cost.get(group):
                ax.axvline(reference_cost[group], color=color if group else "black", ls="--", lw=1,
                           label=f"high-res re-simulation{' ' + group if group else ''}")
        for label, x, y, ok in zip(labels, cost, error, shown):
            if ok:
                short = label.split("/", 1)[-1] if grouped else label  # the colour names the terrain
                ax.annotate(short, (x, y), textcoords="offset points", xytext=(5, 4), fontsize=8)
        ax.axhline(1.0, **FLOOR_STYLE, label="noise floor (two equally valid simulations)")
        if floor_multiple:
            ax.axhline(floor_multiple, **BREAKDOWN_STYLE, label=f"breakdown: {floor_multiple:g} x floor")
        hidden = [f"{label} ({'no cost' if not np.isfinite(x) or x <= 0 else f'{y:g}'})"
                  for label, x, y, ok in zip(labels, cost, error, shown) if not ok]
        if hidden:
            ax.set_title("not shown: " + ", ".join(hidden), fontsize=7, loc="left", wrap=True)
        ax.set_xscale("log")
        ax.set_yscale("log")
        plain_log_ticks(ax, "x")
        plain_log_ticks(ax, "y")
        ax.set_xlabel("wall time [s] (same machine, same workflow run)")
        ax.set_ylabel(f"{error_name(name)} [x noise floor]")
        ax.grid(True, which="both", alpha=0.3)
    if title:
        fig.suptitle(title)
    fig.tight_layout(rect=(0, 0.1, 1, 1))
    shared_legend(fig, axes[0])
    return fig
