"""What the study finds on one terrain, read off its summary table for the write-up's prose.

The templates state findings in words ("no deformation beats the low-res simulation as is");
the words are chosen by these facts, so a result that changes changes the sentence too.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from riverstudy.metrics.pareto import pareto_front
from riverstudy.study.names import BASELINE_LABELS

# the summary's error columns the findings rank by, with the words for them
ERRORS = {"chamfer_x_floor": "Chamfer distance", "width_ratio_mad_x_floor": "width error"}
LOW_RES = BASELINE_LABELS["low"]
BASELINES = (LOW_RES, BASELINE_LABELS["medium"])


def _name(label: str) -> str:
    """'bend/A' -> 'A'."""
    return str(label).split("/", 1)[1] if "/" in str(label) else str(label)


def terrain_findings(summary: pd.DataFrame, terrain: str) -> dict:
    """Facts about the labels compared on ``terrain`` (methods and baselines; the floor apart).

    Keys: ``labels`` (rows as dicts), ``cheapest`` and ``closest`` (rows), ``fronts`` ({error
    column: names on the Pareto front of wall time against that error, by cost}),
    ``methods_beating_low_res`` (methods at most as costly as the low-res simulation as it is
    and better in every error of ``ERRORS``), ``floor`` (the noise floor's row or None).
    """
    here = summary[summary["terrain"].astype(str) == terrain]
    is_floor = here["is_noise_floor"].astype(str) == "True"
    compared = here[~is_floor].reset_index(drop=True)
    if compared.empty:
        raise KeyError(f"the summary compares nothing on terrain {terrain!r}")
    names = [_name(label) for label in compared["label"]]
    cost = compared["wall_time_s"].to_numpy(dtype=float)
    fronts = {column: [names[i] for i in pareto_front(cost, compared[column].to_numpy(dtype=float))]
              for column in ERRORS}
    low = compared[[name == LOW_RES for name in names]]
    beating = []
    if len(low) == 1:
        low_row = low.iloc[0]
        for name, (_, row) in zip(names, compared.iterrows()):
            if name in BASELINES:
                continue
            cheaper = row["wall_time_s"] <= low_row["wall_time_s"]
            better = all(row[column] < low_row[column] for column in ERRORS)
            if cheaper and better:
                beating.append(name)
    by_cost = compared.iloc[int(np.nanargmin(cost))] if np.isfinite(cost).any() else None
    chamfer = compared["chamfer_x_floor"].to_numpy(dtype=float)
    closest = compared.iloc[int(np.nanargmin(chamfer))] if np.isfinite(chamfer).any() else None
    return {
        "labels": [dict(row, name=name) for name, (_, row) in zip(names, compared.iterrows())],
        "cheapest": None if by_cost is None else dict(by_cost, name=_name(by_cost["label"])),
        "closest": None if closest is None else dict(closest, name=_name(closest["label"])),
        "fronts": fronts,
        "methods_beating_low_res": beating,
        "floor": dict(here[is_floor].iloc[0]) if is_floor.any() else None,
    }
