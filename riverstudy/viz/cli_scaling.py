"""The scaling study's figures: the ground truth's convergence and the speed-ups against the particle count.

``--out-convergence``: one panel per error (Chamfer in mm, 1 − IoU of the mean flow, width-ratio
deviation), each level's ground truth against the finest level's (solid) and each level's
seed-to-seed floor (dashed) against the high-res radius, log-log, the observed order in the legend.
``--out-speedup``: every method's and baseline's measured speed-up over the high-res re-simulation
against the stored particle count, the fitted cost model's speed-up (re-simulation fit over the
result's fit) extended to the largest projection count, and the paper's speed-ups of A and B.
"""

from __future__ import annotations

import argparse
import logging

import numpy as np
import pandas as pd

from riverstudy.io.tables import read_table
from riverstudy.report.scaling import RESIMULATION
from riverstudy.report.table1 import PAPER_RESIMULATION, PAPER_ROWS
from riverstudy.stage import INPUT, OUTPUT, add_config_argument, load_stage_config
from riverstudy.viz.metadata import figure_metadata

log = logging.getLogger(__name__)

CONVERGENCE_PANELS = [("chamfer_mm", "chamfer", "Chamfer distance [mm]"),
                      ("iou_error", "iou_error", "1 - IoU of the mean flow"),
                      ("width", "width", "width-ratio deviation")]


def configure(parser: argparse.ArgumentParser) -> None:
    add_config_argument(parser)
    parser.add_argument("--scaling", required=True, type=INPUT, help="tables/scaling.csv")
    parser.add_argument("--convergence", required=True, type=INPUT, help="tables/convergence.csv")
    parser.add_argument("--order", required=True, type=INPUT, help="tables/convergence_order.csv")
    parser.add_argument("--cost", required=True, type=INPUT, help="tables/cost_fit.csv")
    parser.add_argument("--crossover", required=True, type=INPUT, help="tables/crossover.csv")
    parser.add_argument("--out-convergence", required=True, type=OUTPUT, help="convergence figure (PNG)")
    parser.add_argument("--out-speedup", required=True, type=OUTPUT, help="speed-up against particle count (PNG)")


def paper_speedups() -> dict[str, float]:
    """The paper's speed-ups of methods A and B over its re-simulation (its Table 1)."""
    return {method: PAPER_RESIMULATION[1] / time for method, _, time in PAPER_ROWS}


def _order_text(orders: pd.DataFrame, terrain: str, quantity: str, error: str) -> str:
    row = orders[(orders["terrain"] == terrain) & (orders["quantity"] == quantity) & (orders["error"] == error)]
    if row.empty or row["status"].iloc[0] != "ok":
        return "order: -"
    order, spread = float(row["order"].iloc[0]), float(row["order_error"].iloc[0])
    return f"order {order:.2f}" + (f" ± {spread:.2f}" if np.isfinite(spread) else "")


def convergence_figure(path, convergence: pd.DataFrame, orders: pd.DataFrame, metadata: dict | None = None):
    from matplotlib.ticker import NullLocator

    from riverstudy.viz.plots import family_lines, figure, plain_log_ticks, save_figure

    terrains = sorted(convergence["terrain"].unique())
    lines = family_lines(terrains)
    fig, axes = figure(1, len(CONVERGENCE_PANELS), 2.9)
    for ax, (column, error, name) in zip(axes[0], CONVERGENCE_PANELS):
        for terrain in terrains:
            levels = convergence[convergence["terrain"] == terrain].sort_values("high_radius")
            radius = 1000.0 * levels["high_radius"].to_numpy(dtype=float)
            for quantity, prefix, color, marker in (("truth vs finest", "truth", "#1f5fa8", "o"),
                                                    ("seed floor", "floor", "#8c8c8c", "s")):
                values = levels[f"{prefix}_{column}"].to_numpy(dtype=float)
                shown = np.isfinite(values) & (values > 0)
                ax.plot(radius[shown], values[shown], color=color, marker=marker, ls=lines[terrain],
                        label=f"{terrain}: {quantity}, {_order_text(orders, terrain, quantity, error)}")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("high-res particle radius [mm]")
        ax.set_title(name)
        levels = sorted(1000.0 * convergence["high_radius"].unique())
        ax.set_xticks(levels, [f"{r:g}" for r in levels])  # the levels themselves: a narrow log axis has no decade
        ax.xaxis.set_minor_locator(NullLocator())
        plain_log_ticks(ax, "y")
        # below the panel, off the data (its orders are the point of the legend)
        ax.legend(fontsize=6.5, frameon=False, loc="upper center", bbox_to_anchor=(0.5, -0.2))
    save_figure(fig, path, metadata=metadata)


def _fitted(row: pd.Series, n: np.ndarray) -> np.ndarray:
    return float(row["fixed"]) + float(row["scale"]) * n ** float(row["exponent"])


def speedup_figure(path, scaling: pd.DataFrame, cost: pd.DataFrame, crossovers: pd.DataFrame, projections,
                   metadata: dict | None = None):
    from matplotlib.lines import Line2D

    from riverstudy.viz.plots import family_lines, figure, legend_below, method_style, save_figure

    methods = [m for m in dict.fromkeys(scaling["method"])]
    styles = method_style(methods)
    terrains = sorted(scaling["terrain"].unique())
    lines = family_lines(terrains)
    fig, axes = figure(1, 1, 3.6)
    ax = axes[0, 0]
    top = max(max(projections), float(scaling["particles"].max()))
    n = np.logspace(np.log10(scaling["particles"].min()), np.log10(top), 200)
    fitted = cost[cost["status"] == "ok"].set_index(["terrain", "series"]) if "fixed" in cost.columns else None
    for terrain in terrains:
        for method in methods:
            rows = scaling[(scaling["terrain"] == terrain) & (scaling["method"] == method)].sort_values("particles")
            color, marker = styles[method]
            ax.plot(rows["particles"], rows["speedup"], color=color, marker=marker, ls="none")
            if fitted is not None and (terrain, method) in fitted.index and (terrain, RESIMULATION) in fitted.index:
                own = fitted.loc[(terrain, method)]
                # a cost held at its mean (no growth measured) says nothing beyond the measured counts:
                # its speed-up there would be an upper bound, so its line stops at the largest level
                shown = n <= (float(own["n_max"]) * (1 + 1e-9) if own.get("model") == "constant" else np.inf)
                ratio = _fitted(fitted.loc[(terrain, RESIMULATION)], n[shown]) / _fitted(own, n[shown])
                ax.plot(n[shown], ratio, color=color, ls=lines[terrain], lw=1.1)
    extra = []
    for method, value in paper_speedups().items():
        color = styles.get(method, ("#000000", "o"))[0]
        ax.axhline(value, color=color, ls="-.", lw=0.9)
        ax.annotate(f"paper: {method} {value:.3g}×", (n[0], value), textcoords="offset points", xytext=(2, 2),
                    color=color, fontsize=7)
    for row in crossovers.itertuples():  # each target speed-up, and where the fits reach it (±1σ)
        color = styles.get(row.method, ("#000000", "o"))[0]
        ax.axhline(row.target_speedup, color=color, ls=":", lw=0.8)
        if getattr(row, "particles", float("nan")) == getattr(row, "particles", float("nan")):
            low, high = getattr(row, "particles_low", np.nan), getattr(row, "particles_high", np.nan)
            # an interval unbounded above (draws that never reach the target) runs to the axis' end
            high = 1.4 * top if high == np.inf else high
            xerr = ([[max(row.particles - low, 0.0)], [max(high - row.particles, 0.0)]]
                    if np.isfinite(low) and np.isfinite(high) else None)
            ax.errorbar([row.particles], [row.target_speedup], xerr=xerr, color=color, marker="|", ms=10, capsize=3)
    if len(crossovers):
        extra.append((Line2D([], [], color="black", ls=":", lw=0.8, marker="|", ms=8),
                      "target speed-ups; bar: where the fits reach them (±1σ)"))
    ax.set_xlim(0.7 * float(scaling["particles"].min()), 1.4 * top)
    ax.axvline(float(scaling["particles"].max()), color="grey", ls=":", lw=0.9)
    extra.append((Line2D([], [], color="grey", ls=":"), "largest measured level (fits extrapolate beyond)"))
    extra.append((Line2D([], [], color="black", ls="-.", lw=0.9), "the paper's speed-ups (Table 1)"))
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("stored particles N (the reference's largest frame)")
    ax.set_ylabel("speed-up over the high-res re-simulation")
    handles = [Line2D([], [], color=styles[m][0], marker=styles[m][1], ls="-") for m in methods]
    labels = list(methods)
    for terrain in terrains if len(terrains) > 1 else []:
        handles.append(Line2D([], [], color="#555555", ls=lines[terrain]))
        labels.append(f"fit on {terrain}")
    legend_below(fig, handles + [h for h, _ in extra], labels + [t for _, t in extra], columns=4)
    save_figure(fig, path, metadata=metadata)


def run(args: argparse.Namespace) -> None:
    config = load_stage_config(args)
    scaling = read_table(args.scaling, ["terrain", "method", "particles", "speedup", "high_radius"])
    convergence = read_table(args.convergence, ["terrain", "high_radius"])
    orders = read_table(args.order, ["terrain", "quantity", "error", "order", "order_error", "status"])
    cost = read_table(args.cost, ["series", "terrain", "status"])
    cost["terrain"] = cost["terrain"].fillna("").astype(str)
    metadata = figure_metadata(config, "figure-scaling", config_file=args.config, scaling=args.scaling,
                               convergence=args.convergence, cost=args.cost)
    convergence_figure(args.out_convergence, convergence, orders, metadata)
    crossovers = read_table(args.crossover, ["terrain", "method", "target_speedup", "status"])
    speedup_figure(args.out_speedup, scaling, cost, crossovers, config["scaling"]["projection_counts"], metadata)
    log.info("scaling figures -> %s, %s", args.out_convergence, args.out_speedup)
