"""What the study finds on one terrain, read off its summary table for the write-up's prose.

The templates state findings in words ("no deformation beats the low-res simulation as is");
the words are chosen by these facts, so a result that changes changes the sentence too.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from riverstudy.io.tables import as_bool
from riverstudy.metrics.pareto import pareto_front
from riverstudy.study.names import BASELINE_LABELS

# the summary's error columns the findings rank by, with the words for them
ERRORS = {"chamfer_x_floor": "Chamfer distance", "width_ratio_mad_x_floor": "width error"}
LOW_RES = BASELINE_LABELS["low"]
CARRIED, MOVED = "C", "A"  # method C carries the stored water onto the low-res target; A moves it without one
PLACEMENT = "volume_profile_error_x_floor"  # the share of the water misplaced along the river, x floor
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
    rows = {name: dict(row) for name, (_, row) in zip(names, compared.iterrows())}
    return {
        "carried": carried_against_target(rows, beating),
        "labels": [dict(row, name=name) for name, row in rows.items()],
        "cheapest": None if by_cost is None else dict(by_cost, name=_name(by_cost["label"])),
        "closest": None if closest is None else dict(closest, name=_name(closest["label"])),
        "fronts": fronts,
        "methods_beating_low_res": beating,
        "floor": dict(here[is_floor].iloc[0]) if is_floor.any() else None,
    }


def carried_against_target(rows: dict[str, dict], beating: list[str]) -> dict | None:
    """Method C against the low-res simulation it is carried onto, for the write-up's 'why'.

    C starts from the low-res target (its cost includes the target's run) and puts the stored
    water where the target's is, so the target's placement of water along the river is the best C
    can do there, and whatever C gains must come from the stored run's detail. Keys: ``beats``
    (C is at most as costly and better in every error of ``ERRORS``), ``cost_ratio`` (C's wall
    time over the target's), ``target_s`` and ``own_s`` (C's wall time split into the target's
    run and the rest), ``better`` / ``worse`` ({error words: (C's, the target's multiple)}),
    ``placement`` ((C's, the target's) ``PLACEMENT`` multiple, or None) and ``width_between``
    ((A's, C's, the target's) width multiple when C's lies between A's and the target's, else
    None). None when the summary lacks C or the low-res simulation.
    """
    carried, target = rows.get(CARRIED), rows.get(LOW_RES)
    if carried is None or target is None:
        return None
    cost, target_cost = float(carried["wall_time_s"]), float(target["wall_time_s"])
    compared = {words: (float(carried[column]), float(target[column])) for column, words in ERRORS.items()}
    placement = (float(carried[PLACEMENT]), float(target[PLACEMENT])) if PLACEMENT in carried else None
    width = "width_ratio_mad_x_floor"
    moved = rows.get(MOVED)
    between = None
    if moved is not None:
        values = (float(moved[width]), float(carried[width]), float(target[width]))
        if min(values[0], values[2]) < values[1] < max(values[0], values[2]):
            between = values
    return {
        "beats": CARRIED in beating,
        "cost_ratio": cost / target_cost if target_cost > 0 else float("nan"),
        "target_s": target_cost,
        "own_s": cost - target_cost,
        "better": {words: pair for words, pair in compared.items() if pair[0] < pair[1]},
        "worse": {words: pair for words, pair in compared.items() if not pair[0] < pair[1]},
        "placement": placement if placement and all(np.isfinite(placement)) else None,
        "width_between": between,
    }


def onset_counts(brackets: pd.DataFrame, points: int = 2) -> dict:
    """How well a stability sweep brackets its onsets, read off its brackets table
    (``viz.sweep_plot.breakdown_brackets``): of the onsets above strength 0 (``onsets``), how many
    are ``bracketed`` (``points`` holding points below, every point from the onset on broken), how
    many ``come_and_go`` (a point above the onset holds again), how many have fewer than ``points``
    tested points below (``few_below``) or from the onset on (``few_above``, the top of the range);
    ``unchanged``: errors broken already at strength 0; ``holding``: errors that never break down.
    A cell may fall short in more than one way."""
    onset = brackets["onset"].astype(float)
    deformed = brackets[onset > 0]
    return {
        "cells": int(len(brackets)),
        "holding": int(onset.isna().sum()),
        "unchanged": int((onset == 0).sum()),
        "onsets": int(len(deformed)),
        "bracketed": int(as_bool(deformed["bracketed"]).sum()),
        "come_and_go": int((deformed["broken_from_onset"] < deformed["points_from_onset"]).sum()),
        "few_below": int((deformed["holding_below"] < points).sum()),
        "few_above": int((deformed["points_from_onset"] < points).sum()),
    }
