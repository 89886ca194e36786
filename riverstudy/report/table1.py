"""The paper's Table 1 next to ours: time to produce the deformed results, and the speed-ups.

The paper (Oba, Sato, Dobashi, section 5, Table 1) reports the time to generate and save a
63-frame cache in Houdini on an Intel Core i7-8565U (1.8 GHz, 16 GB): method A 3 s, method B
34 s (target simulation + fitting), high-resolution re-simulation 124 s. Those numbers are
the paper's and are kept here as constants; ours come from the study summary (``wall_time_s``
of each label, ``truth_wall_time_s`` of the re-simulation, all from Snakemake benchmarks on
one machine in one run) and, for method B's split into target simulation and fit, from the
stage timings named in the summary's ``cost_stages``.
"""

from __future__ import annotations

import logging

import numpy as np
import pandas as pd

from riverstudy.metrics.timing import speedup

log = logging.getLogger(__name__)

PAPER_FRAMES = 63
PAPER_MACHINE = "Houdini, Intel Core i7-8565U 1.8 GHz, 16 GB"
# (method part of the label, row name, the paper's time in seconds)
PAPER_ROWS = [
    ("A", "Fig. 7(a): method A", 3.0),
    ("B", "Fig. 7(b): method B (target simulation + fit)", 34.0),
]
PAPER_RESIMULATION = ("Fig. 7(c): high-res re-simulation", 124.0)
# rows shown with their stages below them: the paper's "target simulation + fit", and C's target + transport
SPLIT_LABELS = ("B", "C")
# stage-name prefix (riverstudy's workflow benchmark names) -> what the stage does
STAGE_NAMES = [
    ("sim_low_", "low-res target simulation"),
    ("sim_medium_", "medium-res simulation"),
    ("sim_high_", "high-res simulation"),
    ("field_", "vector field: build and apply"),
    ("pca_", "per-group PCA fit and apply"),
    ("transfer_", "transport onto the target and apply"),
    ("corr_", "incompressibility correction"),
]
# corrected variant -> the method it corrects; the difference of their times is the correction's cost
CORRECTED = {"A+": "A", "B+": "B", "C+": "C"}
COST_REFERENCE = "B"  # the correction's cost goal is stated against method B's total cost
EXTRA_NAMES = {
    "B-flow": "method B-flow (groups by arc length)",
    "A+": "method A + correction (in A's process)",
    "B+": "method B + correction (in B's process)",
    "C": "method C (the reference carried onto the target, mass for mass)",
    "C+": "method C + correction (C's stored output corrected)",
    "low-res": "low-res simulation as is",
    "medium-res": "medium-res re-simulation",
}
COLUMNS = ["result", "label", "time_s", "speedup", "share_of_b_percent", "paper_time_s", "paper_speedup", "frames",
           "paper_frames"]


def stage_name(stage: str) -> str:
    for prefix, name in STAGE_NAMES:
        if stage.startswith(prefix):
            return name
    return stage


def _method(label: str) -> str:
    return label.split("/", 1)[-1]


def table1(summary: pd.DataFrame, stage_timings: pd.DataFrame | None, terrain: str,
           frames: int | None = None, split: list[tuple[str, float]] | None = None) -> pd.DataFrame:
    """Table 1 rows for ``terrain``: the paper's three results, B's stages, then our extra variants (C's stages).

    ``summary`` is the study summary (non-noise-floor rows of ``terrain`` are used), ``frames``
    our frame count (default: the summary's ``frames`` of each row). Method B's stages are
    ``split`` ((name, wall time s) in order) when given, else the stages named in its
    ``cost_stages`` looked up in ``stage_timings``, as are method C's; a split that does not add
    up to the method's wall time is logged.
    """
    rows = summary[(summary["terrain"].astype(str) == terrain) & ~summary["is_noise_floor"]]
    if rows.empty:
        raise ValueError(f"summary has no compared label for terrain {terrain!r} "
                         f"(terrains: {sorted(set(summary['terrain'].astype(str)))})")
    by_method = {_method(label): row for label, row in zip(rows["label"], rows.to_dict("records"))}
    truth_times = rows["truth_wall_time_s"].dropna()
    truth_time = float(truth_times.iloc[0]) if len(truth_times) else float("nan")
    paper_truth = PAPER_RESIMULATION[1]
    timings = {} if stage_timings is None else dict(zip(stage_timings["stage"].astype(str),
                                                        stage_timings["wall_time_s"].astype(float)))

    def our_frames(row) -> float:
        if frames is not None:
            return float(frames)
        return float(row["frames"]) if row is not None and "frames" in row else float("nan")

    table = []

    def add(result, label, time, paper_time=float("nan"), with_speedup=True, row=None, share=float("nan")):
        table.append({
            "result": result, "label": label, "time_s": time,
            "speedup": speedup(truth_time, time) if with_speedup else float("nan"), "share_of_b_percent": share,
            "paper_time_s": paper_time,
            "paper_speedup": speedup(paper_truth, paper_time) if with_speedup else float("nan"),
            "frames": our_frames(row), "paper_frames": PAPER_FRAMES if np.isfinite(paper_time) else float("nan"),
        })

    def add_stages(method, row, given):
        if row is None or method not in SPLIT_LABELS:
            return
        parts = given if given is not None else _named_stages(row, stage_timings, timings, f"{terrain}/{method}")
        for stage, seconds in parts:
            add(f"of which: {stage_name(stage)}", stage, seconds, with_speedup=False, row=row)
        total = sum(seconds for _, seconds in parts)
        if parts and not np.isclose(total, float(row["wall_time_s"]), rtol=0.01):
            log.warning("%s/%s: its stages add up to %.3g s, its wall time is %.3g s", terrain, method, total,
                        float(row["wall_time_s"]))

    for method, name, paper_time in PAPER_ROWS:
        row = by_method.get(method)
        if row is None:
            log.warning("terrain %s: no %s/%s in the summary: its Table 1 row is empty", terrain, terrain, method)
        add(name, f"{terrain}/{method}", float(row["wall_time_s"]) if row else float("nan"), paper_time, row=row)
        add_stages(method, row, split if method == "B" else None)
    truth_row = next(iter(by_method.values()))
    add(PAPER_RESIMULATION[0], f"{terrain}/ground truth", truth_time, paper_truth, row=truth_row)
    for method, row in by_method.items():
        if method in {m for m, _, _ in PAPER_ROWS}:
            continue
        add(EXTRA_NAMES.get(method, method), row["label"], float(row["wall_time_s"]), row=row)
        add_stages(method, row, None)
        corrected = CORRECTED.get(method)
        if corrected in by_method and COST_REFERENCE in by_method:
            cost = float(row["wall_time_s"]) - float(by_method[corrected]["wall_time_s"])
            share = 100.0 * cost / float(by_method[COST_REFERENCE]["wall_time_s"])
            add(f"of which: the correction ({method} - {corrected})", f"{terrain}/{method} - {corrected}", cost,
                with_speedup=False, row=row, share=share)
    return pd.DataFrame(table, columns=COLUMNS)


def _named_stages(row: dict, stage_timings, timings: dict[str, float], label: str) -> list[tuple[str, float]]:
    """(stage, wall time) of the stages a label's ``cost_stages`` names; none without timings."""
    if stage_timings is None:
        log.warning("no stage timings given: %s is not split into its stages", label)
        return []
    stages = [s for s in str(row.get("cost_stages", "") or "").split("+") if s and s != "nan"]
    missing = [stage for stage in stages if stage not in timings]
    if missing:
        raise ValueError(f"{label} costs stage(s) {missing}, which the stage timings lack (stages: {sorted(timings)}); "
                         "give the split as benchmark files instead (table1 --stage NAME=TSV)")
    return [(stage, timings[stage]) for stage in stages]


DISPLAY_COLUMNS = {
    "result": "result", "label": "label", "time_s": "our time [s]", "speedup": "our speed-up",
    "share_of_b_percent": "correction / method B [%]",
    "paper_time_s": "paper time [s]", "paper_speedup": "paper speed-up", "frames": "our frames",
    "paper_frames": "paper frames",
}


def caption(terrain: str, frames: int) -> str:
    return (f"Time to produce each deformed result on terrain '{terrain}' ({frames} frames) and the speed-up over "
            f"the high-res re-simulation, next to the paper's Table 1 ({PAPER_FRAMES} frames; {PAPER_MACHINE}). "
            "Method B's time is the low-res target simulation plus the fit; the reference run is stored once "
            "and not counted.")
