"""Parameter sweeps and stability: error and cost of each method against a swept parameter.

Input: the sweep results table of ``riverstudy sweep-table``, one row per (sweep point, label):
the swept parameters as columns (``SWEEP_PARAMETERS``), the summary columns of ``riverstudy
summarize`` (``label``, ``terrain``, ``is_noise_floor``, the ``*_x_floor`` multiples,
``wall_time_s``, ``breaks_down``), and optionally ``varied`` (the parameter a row's point
changes from the study config, ``default`` for the study's own point, names joined by ``+``
when several change), ``method`` (else the part of ``label`` after the terrain, without
``@key=value`` overrides) and ``reason`` (why the method breaks down there, e.g. degenerate
method-B groups; empty where it holds). Noise-floor rows are left out; terrains are named
without their ``@key=value`` overrides, so one line follows a method across a sweep.

Which rows belong to a parameter's sweep: those whose ``varied`` names it alone, plus the
default point; without a ``varied`` column, those where every other swept parameter is at its
most common value (its default: each sweep moves one parameter away from the defaults).
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from riverstudy.io.tables import as_bool, read_table
from riverstudy.study.sweeps import PARAMETER_NAMES, SWEEP_KEYS
from matplotlib.lines import Line2D

from riverstudy.viz.plots import (BREAKDOWN_STYLE, FLOOR_STYLE, TIMES, axis_name, dodge, error_name, family_lines,
                                  figure, legend_below, method_order, method_style, plain_log_ticks, save_figure,
                                  style_legend)

SWEEP_PARAMETERS = tuple(SWEEP_KEYS)  # the swept keys (riverstudy.study.sweeps), in the study's order
VARIED = "varied"
DEFAULT_POINT = "default"
BROKEN_COLOR = "black"  # not a method colour: the marks stay readable on every line
MEDIUM_REFERENCE = "medium-res"  # the medium-res re-simulation (sweeps.medium_reference): a reference line


def read_sweep(path, columns=()) -> pd.DataFrame:
    """The sweep table, ``prepare``d for the figures."""
    return prepare(read_sweep_table(path, columns))


def read_sweep_table(path, columns=()) -> pd.DataFrame:
    """The sweep table as written (noise-floor rows included), with ``columns`` and a sweep parameter."""
    table = read_table(path, ["label"] + list(columns))
    if not any(p in table.columns for p in SWEEP_PARAMETERS):
        raise ValueError(f"{path}: no sweep parameter column (any of {list(SWEEP_PARAMETERS)}); "
                         f"has {list(table.columns)}")
    return table


def prepare(table: pd.DataFrame) -> pd.DataFrame:
    """Drop noise-floor rows; fill method, terrain (base name), reason (text), breaks_down (bool)."""
    table = table.copy()
    if "is_noise_floor" in table.columns:
        table = table[~as_bool(table["is_noise_floor"])].copy()
    if "method" not in table.columns:
        table["method"] = table["label"].astype(str).str.split("/", n=1).str[-1].str.split("@").str[0]
    table["method"] = table["method"].astype(str)
    table["terrain"] = terrain_family(table)
    table["reason"] = table["reason"].fillna("").astype(str).str.strip() if "reason" in table.columns else ""
    table["breaks_down"] = as_bool(table["breaks_down"]) if "breaks_down" in table.columns else False
    return table


def terrain_family(table: pd.DataFrame) -> pd.Series:
    """Each row's terrain family: its terrain's (or label's) name before any '@' of a sweep point."""
    if "terrain" in table.columns:
        return table["terrain"].fillna("").astype(str).str.split("@").str[0]
    return table["label"].astype(str).str.split("/", n=1).str[0].str.split("@").str[0]


def swept_parameters(table: pd.DataFrame) -> list[str]:
    """Parameters the table varies (named in ``sweep``, or taking more than one value)."""
    present = [p for p in SWEEP_PARAMETERS if p in table.columns]
    if VARIED in table.columns:
        named = set(table[VARIED].dropna().astype(str)) - {DEFAULT_POINT}
        unknown = sorted({name for names in named for name in names.split("+")} - set(present))
        if unknown:
            raise ValueError(f"sweep table names parameter(s) {unknown} that it has no column for "
                             f"(columns: {present})")
        return [p for p in present if p in named]
    return [p for p in present if table[p].dropna().nunique() > 1]


def _mode(values: pd.Series):
    known = values.dropna()
    return known.mode().iloc[0] if len(known) else np.nan


def sweep_rows(table: pd.DataFrame, parameter: str) -> pd.DataFrame:
    """The rows of ``parameter``'s sweep, sorted by its value."""
    if parameter not in table.columns:
        raise ValueError(f"sweep table has no column {parameter!r}")
    if VARIED in table.columns:
        rows = table[table[VARIED].astype(str).isin([parameter, DEFAULT_POINT])]
    else:
        keep = pd.Series(True, index=table.index)
        for other in swept_parameters(table):
            if other == parameter:
                continue
            default = _mode(table[other])
            keep &= table[other].isna() | np.isclose(table[other].astype(float), float(default))
        rows = table[keep]
    return rows[rows[parameter].notna()].sort_values(parameter)


def _log_scale_fits(values: np.ndarray) -> bool:
    values = values[np.isfinite(values)]
    return len(values) > 1 and values.min() > 0 and values.max() / values.min() >= 10.0


def _styles(table: pd.DataFrame):
    """(colour, marker) per method and a line style per terrain family."""
    return method_style(method_order(table["method"])), family_lines(table["terrain"])


def _lines(ax, rows: pd.DataFrame, x: str, y: str, methods, families, log_x: bool = False) -> set[str]:
    """One line per (terrain, method) that the sweep moves (a method at one value only, e.g. A in a
    method-B parameter's sweep, is left out, unless the sweep has one value only: then each
    method is its point): colour and marker the method's, line style the family's, each method
    offset a little along x (``dodge``) so coinciding lines stay apart. Returns the methods drawn."""
    drawn = set()
    single = rows[x].nunique() < 2
    span = (float(rows[x].min()), float(rows[x].max())) if len(rows) else (0.0, 1.0)
    order = list(methods)
    for (terrain, method), line in rows.groupby(["terrain", "method"], sort=False):
        if line[x].nunique() < 2 and not single:
            continue
        values = line[y].to_numpy(dtype=float)
        values = np.where(np.isfinite(values) & (values > 0), values, np.nan)  # log axes: unshowable -> gap
        color, marker = methods[method]
        shifted = line[x] if single else dodge(line[x].to_numpy(dtype=float), order.index(method), len(order), span,
                                               log_x)
        ax.plot(shifted, values, ls=families[terrain], marker=marker, ms=4, color=color)
        drawn.add(method)
    if single and len(rows):
        ax.set_xticks(sorted(rows[x].unique()))
    return drawn


def _reference_lines(breakdown_multiple: float) -> list:
    return [(Line2D([], [], **FLOOR_STYLE), "noise floor"),
            (Line2D([], [], **BREAKDOWN_STYLE), f"breakdown: {breakdown_multiple:g}{TIMES} floor")]


def sweep_figure(path, table: pd.DataFrame, errors: list[str], breakdown_multiple: float, title: str = "",
                 metadata: dict | None = None) -> list[str]:
    """Rows: swept parameters; columns: each error (x floor, log) and the wall time. Returns the parameters."""
    missing = [c for c in list(errors) + ["wall_time_s"] if c not in table.columns]
    if missing:
        raise ValueError(f"sweep table lacks column(s) {missing}")
    parameters = swept_parameters(table)
    if not parameters:
        raise ValueError(f"sweep table varies none of {list(SWEEP_PARAMETERS)}")
    methods, families = _styles(table)
    columns = list(errors) + ["wall_time_s"]
    fig, axes = figure(len(parameters), len(columns), 1.45 * len(parameters) + 1.0)  # 5 rows: one page
    drawn = set()
    for index, (row_axes, parameter) in enumerate(zip(axes, parameters)):
        rows = sweep_rows(table, parameter)
        for ax, column in zip(row_axes, columns):
            if index == 0:  # each column's measure named once, above it
                ax.set_title("wall time" if column == "wall_time_s" else axis_name(column))
            log_x = _log_scale_fits(rows[parameter].to_numpy(dtype=float))
            drawn |= _lines(ax, rows, parameter, column, methods, families, log_x)
            ax.set_yscale("log")
            plain_log_ticks(ax, "y")
            if log_x:
                ax.set_xscale("log")
                plain_log_ticks(ax, "x")
            if column == "wall_time_s":
                ax.set_ylabel("[s]")
            else:
                ax.axhline(1.0, **FLOOR_STYLE)
                ax.axhline(breakdown_multiple, **BREAKDOWN_STYLE)
                ax.set_ylabel(f"[{TIMES} noise floor]")
            ax.set_xlabel(PARAMETER_NAMES.get(parameter, parameter))
            ax.grid(True, which="both", alpha=0.3)
    fig.align_ylabels(axes[:, 0])
    handles, labels = style_legend({m: style for m, style in methods.items() if m in drawn}, families,
                                   _reference_lines(breakdown_multiple))
    legend_below(fig, handles, labels, columns=5)
    if title:
        fig.suptitle(title)
    save_figure(fig, path, metadata=metadata)
    return parameters


# ------------------------------------------------------------------------------- stability
STABILITY_BASELINES = ("floor", "unchanged")  # sweeps.stability_baseline


def unchanged_baselines(rows: pd.DataFrame, error: str) -> dict[tuple[str, str], float]:
    """{(terrain family, method): the error's floor multiple at strength 0}, the unchanged terrain:
    what the method costs before any deformation. A family without a strength-0 point is an error."""
    baselines = {}
    for (terrain, method), line in rows.groupby(["terrain", "method"], sort=False):
        unchanged = line[line["strength"] == 0.0]
        if unchanged.empty:
            raise ValueError(f"sweeps.stability_baseline = 'unchanged' needs a strength-0 point (the unchanged "
                             f"terrain) for family {terrain!r}, method {method!r}; the sweep's strengths there: "
                             f"{sorted(line['strength'].unique().tolist())}; allowed: {', '.join(STABILITY_BASELINES)}")
        baselines[(terrain, method)] = float(unchanged[error].iloc[0])
    return baselines


def breakdown_points(rows: pd.DataFrame, error: str, threshold: float, parameter: str = "strength",
                     own_error_only: bool = False, baselines: dict | None = None) -> pd.DataFrame:
    """Per row: whether the method broke down there, and why.

    ``limit`` is the multiple above which the row's error breaks down. In order: a non-empty
    ``reason`` (e.g. degenerate groups) given by the sweep; no result
    (NaN error); an infinite error; the error above ``threshold`` noise floors; the summary's
    ``breaks_down`` (another error above the threshold). With ``own_error_only`` only the
    error itself decides (NaN, infinite, above the threshold): one panel per error.
    ``baselines`` ({(terrain, method): multiple}, ``unchanged_baselines``) raise each method's
    threshold to ``threshold`` times the larger of the floor and its own error on the unchanged
    terrain: it breaks down where the deformation makes it that much worse than both.
    """
    out = []
    for row in rows.to_dict("records"):
        value = float(row[error]) if row[error] is not None else float("nan")
        # the interval of the multiple (summary *_lo, *_hi; the value itself without one): the error
        # breaks down only where the interval's lower end is above the threshold (significantly)
        low, high = (float(row.get(f"{error}{end}", value)) for end in ("_lo", "_hi"))
        base = max(1.0, baselines.get((row["terrain"], row["method"]), 1.0)) if baselines else 1.0
        if not math.isfinite(base):
            base = 1.0  # an infinite or missing error at strength 0 gives no baseline: the floor's
        limit = threshold * base
        if row["reason"] and not own_error_only:
            reason = row["reason"]
        elif math.isnan(value):
            reason = "no result (NaN error)"
        elif math.isinf(value):
            reason = "infinite error"
        elif low > limit:
            reason = (f"{error_name(error)} > {threshold:g} x floor" if base == 1.0 else
                      f"{error_name(error)} > {threshold:g} x its unchanged-terrain error ({limit:.3g} x floor)")
        elif row["breaks_down"] and not own_error_only:
            reason = f"another error > {threshold:g} x floor"
        else:
            reason = ""
        out.append({"label": row["label"], "terrain": row["terrain"], "method": row["method"],
                    parameter: row[parameter], "error_name": error, "error": value, "error_lo": low,
                    "error_hi": high, "limit": limit, "broken": bool(reason), "reason": reason})
    return pd.DataFrame(out, columns=["label", "terrain", "method", parameter, "error_name", "error", "error_lo",
                                      "error_hi", "limit", "broken", "reason"])


def first_breakdown(points: pd.DataFrame, parameter: str = "strength") -> dict[str, float]:
    """Smallest ``parameter`` value at which each 'terrain/method' (per error, if several) broke down."""
    broken = points[points["broken"]]
    several = "error_name" in points.columns and points["error_name"].nunique() > 1
    keys = ["terrain", "method"] + (["error_name"] if several else [])
    return {"/".join(str(k) for k in key): float(group[parameter].min()) for key, group in broken.groupby(keys)}


BRACKET_POINTS = 2  # an onset is bracketed by this many holding points below it and broken points from it on
BRACKET_COLUMNS = ["terrain", "method", "error_name", "onset", "last_holding", "holding_below", "broken_from_onset",
                   "points_from_onset", "bracketed", "verdict"]


def onset_bracket(panel: pd.DataFrame, parameter: str = "strength") -> dict:
    """Where one (family, method)'s error breaks down and how well the sweep brackets it.

    The onset is the smallest ``parameter`` at which the error broke down; ``last_holding`` the
    largest one below it at which it held. It is ``bracketed`` when at least ``BRACKET_POINTS``
    points below the onset hold and at least as many from the onset on are broken (a breakdown
    that comes and goes between tested points is not). The verdict says it in words: 'breaks
    down at 2 (holds at 1.5)', 'broken from the first point (0.5)', 'broken on the unchanged
    terrain (0)' (strength 0 already fails: the method's own error, not the deformation's) or
    'holds to 3'.
    """
    values = panel.sort_values(parameter)
    broken = values.loc[values["broken"], parameter]
    if broken.empty:
        top = values[parameter].max()
        return {"onset": float("nan"), "last_holding": float(top), "holding_below": int(len(values)),
                "broken_from_onset": 0, "points_from_onset": 0, "bracketed": len(values) >= BRACKET_POINTS,
                "verdict": f"holds to {top:g}"}
    onset = float(broken.min())
    below = values[values[parameter] < onset]
    after = values[values[parameter] >= onset]
    holding_below, broken_after = int(len(below)), int(after["broken"].sum())
    bracketed = holding_below >= BRACKET_POINTS and broken_after >= BRACKET_POINTS and bool(after["broken"].all())
    if below.empty and parameter == "strength" and onset == 0.0:
        # strength 0 is the unchanged terrain: no deformation to break down under; the error there
        # is what the method costs before any deformation, so it has no onset to bracket
        verdict = "broken on the unchanged terrain (0)"
        last = float("nan")
    elif below.empty:
        verdict = f"broken from the first point ({onset:g})"
        last = float("nan")
    else:
        last = float(below[parameter].max())
        verdict = f"{onset:g} (holds at {last:g})"
    return {"onset": onset, "last_holding": last, "holding_below": holding_below, "broken_from_onset": broken_after,
            "points_from_onset": int(len(after)), "bracketed": bracketed, "verdict": verdict}


def breakdown_brackets(points: pd.DataFrame, parameter: str = "strength") -> pd.DataFrame:
    """``onset_bracket`` of every (terrain family, method, error): one row each (``BRACKET_COLUMNS``)."""
    rows = []
    for (terrain, method, error), panel in points.groupby(["terrain", "method", "error_name"], sort=False):
        rows.append({"terrain": terrain, "method": method, "error_name": error} | onset_bracket(panel, parameter))
    return pd.DataFrame(rows, columns=BRACKET_COLUMNS)


def breakdown_onsets(points: pd.DataFrame, parameter: str = "strength") -> pd.DataFrame:
    """One row per (terrain family, method), one column per error: the verdict of ``onset_bracket``,
    the smallest ``parameter`` at which that error broke down with the largest holding one below
    it, or 'holds to <largest tested>'."""
    rows = []
    for (terrain, method), group in points.groupby(["terrain", "method"], sort=False):
        row = {"terrain": terrain, "method": method}
        for error, panel in group.groupby("error_name", sort=False):
            row[error] = onset_bracket(panel, parameter)["verdict"]
        rows.append(row)
    # families in the sweep's order, methods in the figures' order (A, A+, B, ...) within each
    families = list(dict.fromkeys(points["terrain"]))
    rank = {method: index for index, method in enumerate(method_order(points["method"]))}
    rows.sort(key=lambda row: (families.index(row["terrain"]), rank[row["method"]]))
    return pd.DataFrame(rows)


OWN_LIMIT_TICK = (0.05, 0.10)  # where the tick of a method's own limit sits right of the data, x the strength span


def _stability_panel(ax, points: pd.DataFrame, error: str, breakdown_multiple: float, methods, families) -> None:
    shown = points["error"].to_numpy(dtype=float)
    finite = shown[np.isfinite(shown) & (shown > 0)]
    top = max(float(finite.max()) if len(finite) else 1.0, breakdown_multiple) * 3.0
    bottom = min(float(finite.min()) if len(finite) else 1.0, 1.0) / 3.0
    span = (float(points["strength"].min()), float(points["strength"].max())) if len(points) else (0.0, 1.0)
    order = list(methods)
    for (terrain, method), line in points.groupby(["terrain", "method"], sort=False):
        line = line.sort_values("strength")
        values = line["error"].to_numpy(dtype=float)
        plotted = np.where(np.isfinite(values) & (values > 0), values, np.nan)
        color, marker = methods[method]
        x = dodge(line["strength"].to_numpy(dtype=float), order.index(method), len(order), span)  # apart, not on top
        reference = method == MEDIUM_REFERENCE  # the honest cheap alternative: drawn as a reference line
        ax.plot(x, plotted, ls=families[terrain], marker=marker, ms=4, color=color,
                lw=2.2 if reference else 1.5, alpha=0.6 if reference else 1.0)
        low, high = (line[end].to_numpy(dtype=float) for end in ("error_lo", "error_hi"))
        spread = np.isfinite(low) & np.isfinite(high) & (low > 0) & (high > low)
        if spread.any():  # the interval of the multiple (seed pairs of the floor, replicates)
            ax.vlines(x[spread], low[spread], high[spread], color=color, lw=0.9, alpha=0.7)
        limit = float(line["limit"].iloc[0])
        if limit > breakdown_multiple:  # a method's own limit (unchanged baseline): a tick right of the data
            width = span[1] - span[0] or 1.0
            ax.hlines(limit, span[1] + OWN_LIMIT_TICK[0] * width, span[1] + OWN_LIMIT_TICK[1] * width, color=color,
                      lw=2.4, alpha=0.8)
            ax.set_xlim(right=span[1] + (OWN_LIMIT_TICK[1] + 0.02) * width)
        broken = line["broken"].to_numpy()
        y = np.where(np.isfinite(values[broken]) & (values[broken] > 0), values[broken], top / 1.5)
        ax.scatter(x[broken], y, marker="x", s=36, linewidths=1.2, color=BROKEN_COLOR, zorder=4)
        for x_value, y_value, reason in zip(x[broken], y, line["reason"].to_numpy()[broken]):
            if reason.startswith("no result") or reason == "infinite error":
                ax.annotate(reason, (x_value, y_value), textcoords="offset points", xytext=(-6, -2), fontsize=6,
                            color=BROKEN_COLOR, ha="right", va="center")
    ax.axhline(breakdown_multiple, **BREAKDOWN_STYLE)
    ax.axhline(1.0, **FLOOR_STYLE)
    if points["strength"].nunique() == 1:
        ax.set_xticks(sorted(points["strength"].unique()))
    ax.set_yscale("log")
    plain_log_ticks(ax, "y")
    ax.set_ylim(bottom, top)
    ax.set_xlabel(PARAMETER_NAMES["strength"])
    ax.set_ylabel(f"{axis_name(error)} [{TIMES} floor]")
    ax.set_title(axis_name(error))
    ax.grid(True, which="both", alpha=0.3)


def stability_figure(path, table: pd.DataFrame, errors: list[str] | str, breakdown_multiple: float, title: str = "",
                     metadata: dict | None = None, baseline: str = "floor") -> pd.DataFrame:
    """One panel per error (x floor, log) against deformation strength, one line per (family, method),
    breakdowns marked by that error alone; colour and marker say the method, line style the terrain
    family, both in the legend. ``baseline`` 'floor': a point breaks down above ``breakdown_multiple``
    noise floors; 'unchanged': above that multiple of the larger of the floor and the method's own
    error on the unchanged terrain (strength 0). Returns the points of every panel (column ``error_name``)."""
    if baseline not in STABILITY_BASELINES:
        raise ValueError(f"sweeps.stability_baseline = {baseline!r}; allowed: {', '.join(STABILITY_BASELINES)}")
    errors = [errors] if isinstance(errors, str) else list(errors)
    missing = [error for error in errors if error not in table.columns]
    if missing:
        raise ValueError(f"sweep table lacks column(s) {missing} (render.stability_errors)")
    rows = sweep_rows(table, "strength")
    if rows.empty:
        raise ValueError("sweep table has no deformation-strength rows")
    methods, families = _styles(rows)
    columns = min(len(errors), 2)
    panel_rows = math.ceil(len(errors) / columns)
    fig, axes = figure(panel_rows, columns, 2.5 * panel_rows + 0.9)
    panels = []
    for ax, error in zip(axes.flat, errors):
        baselines = unchanged_baselines(rows, error) if baseline == "unchanged" else None
        points = breakdown_points(rows, error, breakdown_multiple, own_error_only=True, baselines=baselines)
        _stability_panel(ax, points, error, breakdown_multiple, methods, families)
        panels.append(points)
    for ax in list(axes.flat)[len(errors):]:
        ax.set_visible(False)
    broken = Line2D([], [], ls="none", marker="x", color=BROKEN_COLOR, markeredgewidth=1.2)
    own = ([(Line2D([], [], color="0.4", lw=2.4), f"a method's own limit: {breakdown_multiple:g}{TIMES} its error "
                                                   "at strength 0 (tick at the right)")]
           if baseline == "unchanged" else [])
    handles, labels = style_legend(methods, families, _reference_lines(breakdown_multiple) + own +
                                   [(broken, "broken down (no result: drawn at the top)")])
    legend_below(fig, handles, labels, columns=4)
    if title:
        fig.suptitle(title)
    save_figure(fig, path, metadata=metadata)
    return pd.concat(panels, ignore_index=True)
