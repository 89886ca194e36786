"""Speed versus accuracy of every method and baseline, from the study summary table.

Error is in noise-floor units (1 = two equally valid high-res simulations differ this much),
cost the wall time of producing the result on the same machine in the same workflow run; the
ground-truth re-simulation's cost and the breakdown multiple are drawn as lines.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from riverstudy.viz.plots import speed_accuracy


def candidates(summary: pd.DataFrame, terrains=None, source: str = "summary") -> pd.DataFrame:
    """The compared labels (noise-floor rows dropped), of ``terrains`` if given."""
    rows = summary[~summary["is_noise_floor"]]
    if terrains:
        unknown = sorted(set(terrains) - set(rows["terrain"]))
        if unknown:
            raise ValueError(f"{source}: terrain(s) {unknown} not in the table (has {sorted(set(rows['terrain']))})")
        rows = rows[rows["terrain"].isin(terrains)]
    if rows.empty:
        raise ValueError(f"{source}: no compared label to plot")
    return rows


def truth_costs(rows: pd.DataFrame) -> dict[str, float]:
    """Ground-truth re-simulation wall time per terrain (the first known value of each)."""
    costs = {}
    for terrain, group in rows.groupby("terrain", sort=False):
        known = group["truth_wall_time_s"].dropna()
        if len(known):
            costs[str(terrain)] = float(known.iloc[0])
    return costs


def accuracy_figure(path, summary: pd.DataFrame, errors: list[str], breakdown_multiple: float, terrains=None,
                    title: str = "", metadata: dict | None = None, source: str = "summary") -> pd.DataFrame:
    """Write the chart; return the rows plotted."""
    missing = [column for column in errors if column not in summary.columns]
    if missing:
        raise ValueError(f"{source}: error column(s) {missing} not in the table (render.accuracy_errors)")
    rows = candidates(summary, terrains, source)
    speed_accuracy(path, rows["label"].tolist(), rows["wall_time_s"].to_numpy(dtype=float),
                   {column: rows[column].to_numpy(dtype=float) for column in errors},
                   floor_multiple=breakdown_multiple, reference_cost=truth_costs(rows),
                   title=title, groups=rows["terrain"].tolist(), metadata=metadata, intervals=intervals(rows, errors))
    return rows


def intervals(rows: pd.DataFrame, errors) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """{error: (low, high)} of the errors whose interval columns (*_lo, *_hi) the summary has."""
    return {column: tuple(rows[f"{column}{end}"].to_numpy(dtype=float) for end in ("_lo", "_hi"))
            for column in errors if {f"{column}_lo", f"{column}_hi"} <= set(rows.columns)}
