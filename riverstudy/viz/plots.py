"""Matplotlib charts: speed versus accuracy with the Pareto front, sweeps, stability maps.

Every chart is drawn at the size it is shown: ``FIGURE_WIDTH`` inches wide (the write-up's
text width, on paper and on screen) at ``DPI``, with the fonts of ``STYLE`` (7-9 pt at that
size). Each method keeps one colour and one marker in every chart (``method_style``); a
second distinction - the terrain family - is the line style (``FAMILY_LINES``). Legends are
placed outside the axes (``legend_below``), never over the data.
"""

from __future__ import annotations

import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # off-screen: figures are files, never windows
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402

from riverstudy.io.atomic import atomic_output  # noqa: E402
from riverstudy.metrics.pareto import pareto_front  # noqa: E402
from riverstudy.viz.metadata import write_png_metadata  # noqa: E402

FIGURE_WIDTH = 6.8  # inches: the text width of the write-up (A4 with its margins; 1020 px on screen)
DPI = 150
STYLE = {
    "font.size": 8.0, "axes.titlesize": 8.5, "axes.labelsize": 8.0, "xtick.labelsize": 7.5,
    "ytick.labelsize": 7.5, "legend.fontsize": 7.5, "figure.titlesize": 9.5, "lines.linewidth": 1.3,
    "lines.markersize": 4.5, "legend.handlelength": 2.8, "axes.titlepad": 4.0,
}
plt.rcParams.update(STYLE)


def save_figure(fig, path: str | os.PathLike, dpi: int = DPI, metadata: dict[str, str] | None = None) -> None:
    """Save atomically and close; ``metadata`` (``viz.metadata.figure_metadata``) goes into a PNG's text chunks."""
    try:
        with atomic_output(path) as tmp:
            fig.savefig(tmp, dpi=dpi, bbox_inches="tight", pad_inches=0.04)
            if metadata and Path(path).suffix.lower() == ".png":
                write_png_metadata(tmp, metadata)
    finally:
        plt.close(fig)


def figure(rows: int, columns: int, height: float, **kwargs):
    """A figure of ``FIGURE_WIDTH`` x ``height`` inches with a grid of axes, laid out by
    matplotlib's constrained layout (titles, labels and outside legends never overlap the axes)."""
    return plt.subplots(rows, columns, figsize=(FIGURE_WIDTH, height), squeeze=False, layout="constrained", **kwargs)


# readable names of the summary's noise-floor multiples (riverstudy.metrics.summary.FLOOR_COLUMNS)
ERROR_NAMES = {
    "chamfer_x_floor": "Chamfer distance",
    "hausdorff_x_floor": "Hausdorff distance (percentile)",
    "iou_error_x_floor": "1 - IoU per frame",
    "iou_time_averaged_error_x_floor": "1 - IoU of the mean flow",
    "width_ratio_mad_x_floor": "width-ratio deviation",
    "depth_ratio_mad_x_floor": "depth-ratio deviation",
    "velocity_error_x_floor": "velocity-field error",
    "kinetic_energy_error_x_floor": "kinetic-energy error",
    "flow_velocity_ratio_mad_x_floor": "flow-velocity deviation along s",
    "volume_profile_error_x_floor": "water misplaced along s",
    "volume_deficit_max_x_floor": "largest water deficit of a reach",
    "sliced_wasserstein_x_floor": "sliced Wasserstein (positions)",
    "sliced_wasserstein_phase_x_floor": "sliced Wasserstein (positions + velocities)",
    "flicker_occupancy_error_x_floor": "flicker (occupancy change)",
    "flicker_acceleration_error_x_floor": "flicker (particle acceleration)",
    "worst_x_floor": "worst error",
}


BREAKDOWN_STYLE = {"color": "black", "ls": "-.", "lw": 1.1}
FLOOR_STYLE = {"color": "grey", "ls": ":", "lw": 1.0}
TIMES = "\u00d7"  # the multiplication sign: "[× floor]"


def error_name(column: str) -> str:
    return ERROR_NAMES.get(column, column)


def axis_name(column: str) -> str:
    """``error_name`` as an axis label reads it (with a true minus sign)."""
    return error_name(column).replace("1 - ", "1 \u2212 ")


# leading digits that may be labelled on a log axis, densest first: as many as fit without
# neighbours colliding ("8 9 10" on a short axis becomes "5 10")
LOG_LABEL_SETS = [(1, 2, 3, 4, 5, 6, 7, 8, 9), (1, 2, 3, 5), (1, 2, 5), (1, 3), (1,)]
# without the axis length: by how many decades the axis spans (x labels, wider than tall, count
# 1.6 decades more)
X_LABEL_DECADES = 1.6
_SPAN_LIMITS = [0.45, 1.0, 1.8, 3.5, float("inf")]


def tick_text(value: float) -> str:
    return f"{value / 1000:g}k" if value >= 10000 else f"{value:g}"


def _labelled(low: float, high: float, digits) -> list[float]:
    exponents = range(int(np.floor(np.log10(low))), int(np.ceil(np.log10(high))) + 1)
    return [m * 10.0 ** e for e in exponents for m in digits if low <= m * 10.0 ** e <= high * (1 + 1e-9)]


def _fits(ticks: list[float], low: float, high: float, axis: str, length: float) -> bool:
    """Whether the labels of ``ticks`` keep apart on an axis ``length`` inches long."""
    size = plt.rcParams[f"{axis}tick.labelsize"]
    size = size if isinstance(size, (int, float)) else plt.rcParams["font.size"]
    inches = size / 72.0
    positions = (np.log10(ticks) - np.log10(low)) / np.log10(high / low) * length
    for (a, b), gap in zip(zip(ticks, ticks[1:]), np.diff(positions)):
        need = (0.6 * inches * 0.5 * (len(tick_text(a)) + len(tick_text(b))) + 0.6 * inches) if axis == "x" \
            else 1.5 * inches
        if gap < need:
            return False
    return True


def log_labels(low: float, high: float, axis: str = "y", length: float | None = None) -> tuple[int, ...]:
    """The leading digits whose ticks are labelled on a log axis from ``low`` to ``high``: with the
    axis ``length`` (inches), the densest set whose labels do not collide; without, by span."""
    if not (low > 0 and high > low):
        return (1,)
    if length:
        for digits in LOG_LABEL_SETS:
            if _fits(_labelled(low, high, digits), low, high, axis, length):
                return digits
        return LOG_LABEL_SETS[-1]
    decades = np.log10(high / low) + (X_LABEL_DECADES if axis == "x" else 0.0)
    return next(digits for limit, digits in zip(_SPAN_LIMITS, LOG_LABEL_SETS) if decades < limit)


def plain_log_ticks(ax, axis: str = "y") -> None:
    """Tick labels of a log axis as plain numbers (2, 5, 10, not powers of ten), as many as fit
    the axis without colliding (``log_labels``); the other ticks stay unlabelled. Minor labels sit
    level with the major ones."""
    from matplotlib.ticker import FuncFormatter

    target = ax.yaxis if axis == "y" else ax.xaxis

    def label(value, _):
        if value <= 0:
            return ""
        low, high = sorted(target.get_view_interval())
        box = ax.get_position()
        width, height = ax.figure.get_size_inches()
        length = box.width * width if axis == "x" else box.height * height
        exponent = np.floor(np.log10(value) + 1e-9)
        leading = int(round(value / 10.0 ** exponent))
        if leading in log_labels(low, high, axis, length) and np.isclose(value, leading * 10.0 ** exponent):
            return tick_text(value)
        return ""

    target.set_major_formatter(FuncFormatter(label))
    target.set_minor_formatter(FuncFormatter(label))
    rc = plt.rcParams
    ax.tick_params(axis=axis, which="minor", pad=rc[f"{axis}tick.major.size"] + rc[f"{axis}tick.major.pad"]
                   - rc[f"{axis}tick.minor.size"])


def legend_below(fig, handles, labels, columns: int = 4, title: str | None = None):
    """One legend for the whole figure, below its panels (constrained layout makes room for it)."""
    if not handles:
        return None
    return fig.legend(handles, labels, loc="outside lower center", ncol=max(1, min(columns, len(labels))),
                      frameon=False, title=title, title_fontsize=7.5)


def shared_legend(fig, axes, columns: int = 4) -> None:
    """One legend below the panels for the entries of all of them (each entry once)."""
    entries = {}
    for ax in axes:
        for handle, label in zip(*ax.get_legend_handles_labels()):
            entries.setdefault(label, handle)
    legend_below(fig, list(entries.values()), list(entries.keys()), columns)


GROUP_COLORS = ["#4c72b0", "#dd8452", "#55a868", "#c44e52", "#8172b3", "#937860", "#da8bc3", "#8c8c8c"]
# every method and baseline keeps its colour and marker in every chart (A and A+ differ in hue
# and marker, so two coinciding series still show both)
METHOD_STYLES = {
    "A": ("#1f5fa8", "o"), "A+": ("#5fb8e6", "D"), "B": ("#d9701e", "s"), "B+": ("#c0392b", "P"),
    "B-flow": ("#3a9d4a", "^"), "C": ("#b8336a", "p"), "C+": ("#e377c2", "h"), "low-res": ("#7b5ea7", "v"), "medium-res": ("#8c6d46", "X"),
    "ground truth": ("#000000", "*"), "noise floor": ("#8c8c8c", "."),
}
OTHER_MARKERS = ["h", "<", ">", "p", "d", "8"]
FAMILY_LINES = ["-", "--", ":", "-."]


def display_name(label: str) -> str:
    """'bend/B@groups=3' -> 'B@groups=3': the label without its terrain."""
    return str(label).split("/", 1)[-1]


def method_order(labels) -> list[str]:
    """Labels in the order of ``METHOD_STYLES`` (A, A+, B, ...), unknown ones after, as given."""
    rank = {name: index for index, name in enumerate(METHOD_STYLES)}
    labels = list(dict.fromkeys(str(label) for label in labels))
    return sorted(labels, key=lambda label: (rank.get(display_name(label), len(rank)), labels.index(label)))


def dodge(x: np.ndarray, index: int, count: int, span: tuple[float, float], log: bool = False,
          share: float = 0.012) -> np.ndarray:
    """``x`` shifted for the ``index``-th of ``count`` series by ``share`` of the axis ``span`` per
    step (centred; in log space on a log axis), so series that coincide stay visible side by side."""
    if count < 2:
        return np.asarray(x, dtype=float)
    step = (index - 0.5 * (count - 1)) * share
    low, high = span
    if log and low > 0 and high > 0:
        return np.asarray(x, dtype=float) * (high / low) ** step
    return np.asarray(x, dtype=float) + step * (high - low)


def method_style(names) -> dict[str, tuple[str, str]]:
    """(colour, marker) of each distinct method name or label: the fixed ones of ``METHOD_STYLES``
    (by the name without its terrain: 'bend/A' is A, 'bend/B@groups=3' is not B), others in
    order of first appearance."""
    styles, others = {}, 0
    for name in dict.fromkeys(str(name) for name in names):
        if display_name(name) in METHOD_STYLES:
            styles[name] = METHOD_STYLES[display_name(name)]
        else:
            styles[name] = (GROUP_COLORS[others % len(GROUP_COLORS)], OTHER_MARKERS[others % len(OTHER_MARKERS)])
            others += 1
    return styles


def family_lines(names) -> dict[str, str]:
    """A line style per terrain family, in order of first appearance."""
    return {name: FAMILY_LINES[i % len(FAMILY_LINES)] for i, name in enumerate(dict.fromkeys(map(str, names)))}


def style_legend(methods: dict[str, tuple[str, str]], families: dict[str, str] | None = None, extra=()):
    """Legend handles and labels that say what colour and line style mean: one entry per method
    (its colour and marker), one per terrain family (its line style, in grey) when there are
    several, then ``extra`` (handle, label) pairs."""
    handles, labels = [], []
    for name, (color, marker) in methods.items():
        handles.append(Line2D([], [], color=color, marker=marker, ls="-", lw=1.3))
        labels.append(name)
    if families and len(families) > 1:
        for name, line in families.items():
            handles.append(Line2D([], [], color="#555555", ls=line, lw=1.3))
            labels.append(f"terrain family: {name}")
    for handle, label in extra:
        handles.append(handle)
        labels.append(label)
    return handles, labels


def group_colors(names) -> dict[str, str]:
    """A fixed colour per distinct name, in order of first appearance."""
    unique = list(dict.fromkeys(str(name) for name in names))
    return {name: GROUP_COLORS[i % len(GROUP_COLORS)] for i, name in enumerate(unique)}


def plottable(cost: np.ndarray, error: np.ndarray) -> np.ndarray:
    """Points a log-log chart can show: finite, positive cost and error."""
    return np.isfinite(cost) & np.isfinite(error) & (cost > 0) & (error > 0)


def speed_accuracy(path, labels, cost, errors: dict[str, np.ndarray], floor_multiple: float | None = None,
                   reference_cost: float | dict[str, float] | None = None, title: str = "", groups=None,
                   metadata: dict[str, str] | None = None, intervals=None) -> None:
    """Write the chart of ``speed_accuracy_figure`` (same arguments) to ``path``."""
    fig = speed_accuracy_figure(labels, cost, errors, floor_multiple, reference_cost, title, groups, intervals)
    save_figure(fig, path, metadata=metadata)


def speed_accuracy_figure(labels, cost, errors: dict[str, np.ndarray], floor_multiple: float | None = None,
                          reference_cost: float | dict[str, float] | None = None, title: str = "", groups=None,
                          intervals: dict[str, tuple[np.ndarray, np.ndarray]] | None = None):
    """One panel per error measure: error (noise-floor units) against wall time, Pareto front marked;
    ``intervals`` {error: (low, high)} (the summary's *_lo, *_hi) are drawn as vertical bars.

    Points are coloured and marked by method (``method_style``); ``groups`` (e.g. the terrain of
    each point) gets its own Pareto front and, with ``reference_cost`` as {group: cost}, its own
    ground-truth cost line, in the group's line style (points of a second group are hollow).
    Points that a log-log chart cannot show (NaN, infinite or zero error, unknown cost) are
    listed above the panel.
    """
    labels = [str(label) for label in labels]
    cost = np.asarray(cost, dtype=float)
    grouped = groups is not None
    groups = np.array([str(g) for g in groups] if grouped else [""] * len(labels))
    lines = family_lines(groups)
    styles = method_style(display_name(label) for label in method_order(labels))
    if not isinstance(reference_cost, dict):
        reference_cost = {"": reference_cost} if reference_cost else {}
    columns = min(len(errors), 3)
    rows = int(np.ceil(len(errors) / columns))
    fig, axes = figure(rows, columns, 2.55 * rows + 1.0)
    for ax, (name, error) in zip(axes.flat, errors.items()):
        error = np.asarray(error, dtype=float)
        shown = plottable(cost, error)
        for index, group in enumerate(lines):
            members = shown & (groups == group)
            for label, x, y in zip(np.array(labels)[members], cost[members], error[members]):
                color, marker = styles[display_name(label)]
                ax.scatter([x], [y], color=color if index == 0 else "none", edgecolors=color, marker=marker, s=30,
                           linewidths=1.1, zorder=3)
            if intervals and name in intervals:
                low, high = (np.asarray(end, dtype=float) for end in intervals[name])
                bars = members & np.isfinite(low) & np.isfinite(high) & (low > 0) & (high > low)
                if bars.any():
                    ax.vlines(cost[bars], low[bars], high[bars], color="#555555", lw=0.8, alpha=0.7, zorder=2,
                              gid=f"interval:{name}")
            front = pareto_front(np.where(members, cost, np.nan), np.where(members, error, np.nan))
            if len(front):
                ax.step(cost[front], error[front], where="post", color="#333333", ls=lines[group], lw=1.0, alpha=0.8,
                        zorder=2, gid=f"pareto:{group}")
            if reference_cost.get(group):
                ax.axvline(reference_cost[group], color="#777777", ls=lines[group], lw=0.9)
        ax.axhline(1.0, **FLOOR_STYLE)
        if floor_multiple:
            ax.axhline(floor_multiple, **BREAKDOWN_STYLE)
        hidden = [f"{label} ({'no cost' if not np.isfinite(x) or x <= 0 else f'{y:g}'})"
                  for label, x, y, ok in zip(labels, cost, error, shown) if not ok]
        if hidden:
            ax.set_title("not shown: " + ", ".join(hidden), fontsize=6.5, loc="left", wrap=True)
        ax.set_xscale("log")
        ax.set_yscale("log")
        plain_log_ticks(ax, "x")
        plain_log_ticks(ax, "y")
        ax.set_xlabel("wall time [s]")
        ax.set_ylabel(f"{axis_name(name)} [{TIMES} floor]")
        ax.grid(True, which="both", alpha=0.3)
    for ax in list(axes.flat)[len(errors):]:
        ax.set_visible(False)
    if title:
        fig.suptitle(title)
    extra = []
    for index, group in enumerate(lines):
        name = f" ({group})" if len(lines) > 1 else ""
        extra.append((Line2D([], [], color="#333333", ls=lines[group], lw=1.0), f"Pareto front{name}"))
        if reference_cost.get(group):
            extra.append((Line2D([], [], color="#777777", ls=lines[group], lw=0.9), f"high-res re-simulation{name}"))
    if len(lines) > 1:
        extra += [(Line2D([], [], ls="none", marker="o", color="#555555"), f"filled: {list(lines)[0]}"),
                  (Line2D([], [], ls="none", marker="o", color="none", markeredgecolor="#555555"),
                   "hollow: " + ", ".join(list(lines)[1:]))]
    extra.append((Line2D([], [], **FLOOR_STYLE), "noise floor"))
    if floor_multiple:
        extra.append((Line2D([], [], **BREAKDOWN_STYLE), f"breakdown: {floor_multiple:g}{TIMES} floor"))
    handles = [Line2D([], [], ls="none", color=color, marker=marker) for color, marker in styles.values()]
    names = list(styles)
    handles += [handle for handle, _ in extra]
    names += [name for _, name in extra]
    legend_below(fig, handles, names, columns=4)
    return fig
