"""Study summary: one row per compared label (methods, baselines, the noise floor itself).

Per-frame metrics are averaged over the frames where both sets have water (maxima for the
``*_max`` columns); sequence-level metrics are taken as they are. Shape and width errors are
also given as multiples of the noise floor of the same terrain (the comparison of the two
ground-truth runs that differ only by emitter seed): 1 means "as good as re-simulating".
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import pandas as pd

from riverstudy.io.tables import as_bool, read_table
from riverstudy.metrics.columns import COMPARISON_COLUMNS
from riverstudy.metrics.timing import StageCost, speedup

log = logging.getLogger(__name__)

# (summary column, metric, unit, aggregation over frames)
FRAME_COLUMNS = [
    ("chamfer_m", "chamfer", "m", "mean"),
    ("chamfer_spacing", "chamfer", "spacing", "mean"),
    ("hausdorff_m", "hausdorff", "m", "mean"),
    ("hausdorff_spacing", "hausdorff", "spacing", "mean"),
    ("iou", "iou", "1", "mean"),
    ("volume_ratio", "volume_ratio", "1", "mean"),
    ("width_ratio_mad_per_frame", "width_ratio_mad", "1", "mean"),
    ("width_bins_missing", "width_bins_missing", "count", "mean"),
    ("compression_mean", "compression_mean", "1", "mean"),
    ("compression_max", "compression_max", "1", "max"),
    ("compression_fraction", "compression_fraction", "1", "mean"),
    ("expansion_mean", "expansion_mean", "1", "mean"),
    ("expansion_max", "expansion_max", "1", "max"),
    ("expansion_fraction", "expansion_fraction", "1", "mean"),
    ("interior_fraction", "interior_fraction", "1", "mean"),
    ("velocity_error", "velocity_error", "1", "mean"),
    ("velocity_cells_mismatch", "velocity_cells_mismatch", "1", "mean"),
    ("kinetic_energy_ratio", "kinetic_energy_ratio", "1", "mean"),
    ("kinetic_energy_error", "kinetic_energy_error", "1", "mean"),
    ("flow_velocity_ratio_mad_per_frame", "flow_velocity_ratio_mad", "1", "mean"),
    ("volume_total_ratio", "volume_total_ratio", "1", "mean"),
    ("volume_profile_error_per_frame", "volume_profile_error", "1", "mean"),
    ("volume_deficit_max_per_frame", "volume_deficit_max", "1", "mean"),
    ("sliced_wasserstein_m", "sliced_wasserstein", "m", "mean"),
    ("sliced_wasserstein_spacing", "sliced_wasserstein", "spacing", "mean"),
    ("sliced_wasserstein_phase_m", "sliced_wasserstein_phase", "m", "mean"),
    ("sliced_wasserstein_phase_spacing", "sliced_wasserstein_phase", "spacing", "mean"),
]
# (summary column, metric, unit) of frame = -1 rows
SEQUENCE_COLUMNS = [
    ("iou_time_averaged", "iou_time_averaged", "1"),
    ("volume_ratio_time_averaged", "volume_ratio_time_averaged", "1"),
    ("width_ratio_mad", "width_ratio_mad", "1"),
    ("depth_ratio_mad", "depth_ratio_mad", "1"),
    ("empty_frames", "empty_frames", "count"),
    ("flow_velocity_ratio_mad", "flow_velocity_ratio_mad", "1"),
    ("volume_profile_error", "volume_profile_error", "1"),
    ("volume_deficit_max", "volume_deficit_max", "1"),
    ("volume_excess_max", "volume_excess_max", "1"),
    ("volume_deficit_s", "volume_deficit_s", "m"),
    ("flicker_occupancy_ratio", "flicker_occupancy_ratio", "1"),
    ("flicker_occupancy_error", "flicker_occupancy_error", "1"),
    ("flicker_acceleration_ratio", "flicker_acceleration_ratio", "1"),
    ("flicker_acceleration_error", "flicker_acceleration_error", "1"),
]
# (multiple column, summary column, kind): "distance" errors divide directly; for an IoU the
# error is 1 - IoU.
FLOOR_COLUMNS = [
    ("chamfer_x_floor", "chamfer_m", "distance"),
    ("hausdorff_x_floor", "hausdorff_m", "distance"),
    ("iou_error_x_floor", "iou", "one_minus"),
    ("iou_time_averaged_error_x_floor", "iou_time_averaged", "one_minus"),
    ("width_ratio_mad_x_floor", "width_ratio_mad", "distance"),
    ("depth_ratio_mad_x_floor", "depth_ratio_mad", "distance"),
    ("velocity_error_x_floor", "velocity_error", "distance"),
    ("kinetic_energy_error_x_floor", "kinetic_energy_error", "distance"),
    ("flow_velocity_ratio_mad_x_floor", "flow_velocity_ratio_mad", "distance"),
    ("volume_profile_error_x_floor", "volume_profile_error", "distance"),
    ("volume_deficit_max_x_floor", "volume_deficit_max", "distance"),
    ("sliced_wasserstein_x_floor", "sliced_wasserstein_m", "distance"),
    ("sliced_wasserstein_phase_x_floor", "sliced_wasserstein_phase_m", "distance"),
    ("flicker_occupancy_error_x_floor", "flicker_occupancy_error", "distance"),
    ("flicker_acceleration_error_x_floor", "flicker_acceleration_error", "distance"),
]
# a one-sided error's floor: the larger of the floor pair's value and its partner's (the same measure
# with the two seeds' roles swapped), since which seed is the truth is arbitrary; one-sided alone,
# a pair in which one seed holds more water in every reach would give a floor of 0
ONE_SIDED_FLOORS = {"volume_deficit_max": "volume_excess_max"}
WORST_COLUMN = "worst_x_floor"  # the largest of the metrics.breakdown_errors multiples
VOLUME_CHANGE_PREFIX = "volume_change_"
SUMMARY_COLUMNS = ["terrain", "label", "is_noise_floor", "wall_time_s", "truth_wall_time_s"]  # read_summary requires


def _single(table: pd.DataFrame, column: str) -> str:
    values = table[column].dropna().unique()
    if len(values) != 1:
        raise ValueError(f"a comparison table must hold exactly one {column}, found {list(values)}")
    return str(values[0])


def label_metrics(table: pd.DataFrame) -> dict:
    """The summary values of one comparison table (one label)."""
    missing = [c for c in COMPARISON_COLUMNS if c not in table.columns]
    if missing:
        raise ValueError(f"comparison table lacks column(s) {missing}")
    terrain = table["terrain"].fillna("").astype(str)
    row: dict = {"terrain": _single(table.assign(terrain=terrain), "terrain"), "label": _single(table, "label")}
    per_frame = table[table["frame"] >= 0]
    if "empty_frame" in set(per_frame["metric"]):
        empty = per_frame[per_frame["metric"] == "empty_frame"].set_index("frame")["value"]
        per_frame = per_frame[~per_frame["frame"].map(empty).fillna(0).astype(bool)]
    row["frames"] = int(per_frame["frame"].nunique())
    for column, metric, unit, aggregation in FRAME_COLUMNS:
        values = per_frame[(per_frame["metric"] == metric) & (per_frame["unit"] == unit)]["value"].dropna()
        row[column] = float(getattr(values, aggregation)()) if len(values) else float("nan")
    sequence = table[table["frame"] < 0]
    for column, metric, unit in SEQUENCE_COLUMNS:
        values = sequence[(sequence["metric"] == metric) & (sequence["unit"] == unit)]["value"]
        row[column] = float(values.iloc[0]) if len(values) else float("nan")
    for metric, value in sequence[sequence["metric"].str.startswith(VOLUME_CHANGE_PREFIX)][["metric", "value"]].values:
        row[metric] = float(value)
    return row


def floor_multiple(error: float, floor: float, kind: str) -> float:
    """Error as a multiple of the noise floor's: NaN when either is unknown or both are zero, inf
    for a non-zero error over a zero floor."""
    if kind == "one_minus":
        error, floor = 1.0 - error, 1.0 - floor
    if not (np.isfinite(error) and np.isfinite(floor)):
        return float("nan")
    if floor <= 0:
        return float("inf") if error > 0 else float("nan")
    return float(error / floor)


def breakdown_columns(errors) -> list[str]:
    """The floor multiples of ``metrics.breakdown_errors`` (the criterion), checked against ``FLOOR_COLUMNS``."""
    known = [column for column, _, _ in FLOOR_COLUMNS]
    unknown = [e for e in errors if e not in known]
    if unknown or not errors:
        raise ValueError(f"metrics.breakdown_errors: {list(errors)!r}: unknown or none; allowed: {known}")
    return list(errors)


def floor_error(value: float, kind: str) -> float:
    """The error a summary value stands for: itself for a distance, 1 - value for an IoU."""
    return 1.0 - value if kind == "one_minus" else value


def _floor_pair_error(row: dict, source: str, kind: str) -> float:
    """One floor pair's error of ``source``: for a one-sided measure the larger of both directions."""
    partner = ONE_SIDED_FLOORS.get(source)
    error = floor_error(row[source], kind)
    if partner is not None and np.isfinite(row.get(partner, np.nan)):
        error = max(error, float(row[partner])) if np.isfinite(error) else float(row[partner])
    return error


@dataclass(frozen=True)
class Floor:
    """A terrain's noise floor over its seed pairs: per summary column, the median error and the
    interval (the pairs' ``percentiles``) in error space (``floor_error``)."""

    terrain: str
    pairs: int
    median: dict[str, float]
    low: dict[str, float]
    high: dict[str, float]

    @classmethod
    def of(cls, rows: list[dict], percentiles=(0.0, 100.0)) -> "Floor":
        median, low, high = {}, {}, {}
        for _, source, kind in FLOOR_COLUMNS:
            errors = np.array([_floor_pair_error(row, source, kind) for row in rows], dtype=np.float64)
            errors = errors[np.isfinite(errors)]
            if len(errors) == 0:
                median[source] = low[source] = high[source] = float("nan")
                continue
            median[source] = float(np.median(errors))
            low[source], high[source] = (float(v) for v in np.percentile(errors, list(percentiles)))
        return cls(rows[0]["terrain"], len(rows), median, low, high)

    def multiples(self, errors: np.ndarray, source: str, percentiles) -> tuple[float, float, float]:
        """(multiple of the median floor, its interval's lower and upper end) of one error of a label,
        given per replicate (``errors``; one value without replicates): the median error over the
        median floor, the low percentile of the errors over the floor's high end, the high one over
        its low end."""
        errors = np.asarray(errors, dtype=np.float64)
        errors = errors[np.isfinite(errors)] if np.isfinite(errors).any() else errors[:1]
        median = float(np.median(errors))
        low, high = (float(v) for v in np.percentile(errors, list(percentiles)))
        return (floor_multiple(median, self.median[source], "distance"),
                floor_multiple(low, self.high[source], "distance"),
                floor_multiple(high, self.low[source], "distance"))


def _replicate_row(rows: list[dict]) -> dict:
    """One summary row of a label's replicates: each numeric value their median (NaN-aware)."""
    merged = dict(rows[0])
    for key, value in rows[0].items():
        if isinstance(value, (int, float, np.number)) and not isinstance(value, bool):
            values = np.array([row.get(key, np.nan) for row in rows], dtype=np.float64)
            merged[key] = float(np.nanmedian(values)) if np.isfinite(values).any() else float("nan")
    return merged


def summarize(comparisons: list[pd.DataFrame], noise_floors: list[pd.DataFrame], breakdown_multiple: float,
              costs: dict[str, StageCost] | None = None,
              truth_costs: dict[str, StageCost] | None = None, breakdown_errors=None,
              interval_percentiles=(0.0, 100.0), replicates: list[pd.DataFrame] | None = None) -> pd.DataFrame:
    """One row per label of ``comparisons`` and ``noise_floors``.

    ``costs`` maps labels to their cost; ``truth_costs`` maps terrain names to the cost of the
    ground-truth re-simulation there (key ``""``: every terrain without its own entry).

    A terrain may have several noise floors (pairs of ground-truth seeds): its floor is their
    median, and each floor multiple ``m`` comes with the interval [``m_lo``, ``m_hi``] that the
    pairs' spread (their ``interval_percentiles``) gives it. A label breaks down where the lower
    end of the largest of its ``breakdown_errors`` multiples (``worst_x_floor_lo``; None: every
    one of ``FLOOR_COLUMNS``) exceeds ``breakdown_multiple``: only where it is significant. With a
    single pair the interval is the value itself.

    ``replicates`` are further comparison tables of labels in ``comparisons``, made with other
    seeds of the label's own random inputs: the label's values are then medians over all its
    tables (``replicates`` column: how many), and its intervals span the replicates' spread too.
    """
    criterion = breakdown_columns(breakdown_errors) if breakdown_errors is not None else [
        column for column, _, _ in FLOOR_COLUMNS]
    costs = dict(costs or {})
    truth_costs = dict(truth_costs or {})
    floor_rows: dict[str, list[dict]] = {}
    for table in noise_floors:
        floor = label_metrics(table) | {"is_noise_floor": True}
        floor_rows.setdefault(floor["terrain"], []).append(floor)
    floors = {terrain: Floor.of(rows, interval_percentiles) for terrain, rows in floor_rows.items()}
    rows = [label_metrics(table) | {"is_noise_floor": False} for table in comparisons] + [
        row for terrain_rows in floor_rows.values() for row in terrain_rows]
    replicate_rows: dict[str, list[dict]] = {}
    for table in replicates or []:
        replicate = label_metrics(table) | {"is_noise_floor": False}
        replicate_rows.setdefault(replicate["label"], []).append(replicate)
    unmatched = sorted(set(replicate_rows) - {row["label"] for row in rows if not row["is_noise_floor"]})
    if unmatched:
        raise ValueError(f"replicates of label(s) {unmatched} that no comparison holds")
    labels = [row["label"] for row in rows]
    duplicates = sorted({label for label in labels if labels.count(label) > 1})
    if duplicates:
        raise ValueError(f"labels must be unique across the summary (e.g. prefix the terrain: 'bend/A'); "
                         f"repeated: {duplicates}")
    unknown = sorted(set(costs) - set(labels))
    if unknown:
        raise ValueError(f"costs given for label(s) {unknown} that no comparison holds (labels: {labels})")

    nan = float("nan")
    for index, row in enumerate(rows):
        copies = [row] + replicate_rows.get(row["label"], []) if not row["is_noise_floor"] else [row]
        errors = {source: np.array([floor_error(copy[source], kind) for copy in copies])
                  for _, source, kind in FLOOR_COLUMNS}
        row = rows[index] = _replicate_row(copies) | {"replicates": len(copies)}
        for _, source, _ in FLOOR_COLUMNS:  # each error's own interval over the label's replicate seeds
            values = np.array([copy[source] for copy in copies], dtype=np.float64)
            values = values[np.isfinite(values)]
            row[f"{source}_lo"], row[f"{source}_hi"] = (
                (float(v) for v in np.percentile(values, list(interval_percentiles))) if len(values) else (nan, nan))
        floor = floors.get(row["terrain"])
        if floor is None:
            log.warning("no noise floor for terrain %r: %s has no floor multiples", row["terrain"], row["label"])
        row["floor_pairs"] = floor.pairs if floor else 0
        for column, source, kind in FLOOR_COLUMNS:
            row[column], row[f"{column}_lo"], row[f"{column}_hi"] = (
                floor.multiples(errors[source], source, interval_percentiles) if floor else (nan, nan, nan))
        row.update(worst_multiples(row, criterion, breakdown_multiple))

        cost = costs.get(row["label"])
        truth_cost = truth_costs.get(row["terrain"], truth_costs.get(""))
        row["wall_time_s"] = cost.wall_time if cost else nan
        row["max_rss_mb"] = cost.max_rss if cost else nan
        row["truth_wall_time_s"] = truth_cost.wall_time if truth_cost else nan
        row["speedup"] = speedup(truth_cost.wall_time, cost.wall_time) if (cost and truth_cost) else nan

    table = pd.DataFrame(rows)
    leading = ["terrain", "label", "is_noise_floor", "frames"]
    return table[leading + [c for c in table.columns if c not in leading]]


def worst_multiples(row, criterion: list[str], breakdown_multiple: float) -> dict:
    """``WORST_COLUMN`` (and its interval's ends): the largest of the ``criterion`` multiples of a
    row, and ``breaks_down``: whether that interval's lower end exceeds ``breakdown_multiple``
    (significantly; NaN does not)."""
    worst = {}
    for suffix in ("", "_lo", "_hi"):
        multiples = np.array([row[f"{column}{suffix}"] for column in criterion], dtype=np.float64)
        known = multiples[~np.isnan(multiples)]
        worst[f"{WORST_COLUMN}{suffix}"] = float(known.max()) if len(known) else float("nan")
    worst["breaks_down"] = bool(worst[f"{WORST_COLUMN}_lo"] > breakdown_multiple)
    return worst


def pool_floors(table: pd.DataFrame, groups, breakdown_multiple: float, breakdown_errors=None,
                interval_percentiles=(0.0, 100.0)) -> pd.DataFrame:
    """``table`` (summary rows of several terrains, e.g. a sweep's) with every floor multiple, its
    interval, the worst multiple and ``breaks_down`` taken against the noise floor pooled over each
    group of terrains (``groups``: one key per row, e.g. the terrain family of each strength): the
    group's floor pairs together are its pairs, their median the floor, their spread the interval.

    A sweep point has one seed pair of its own, whose floor of a small error (a flicker ratio, the
    largest deficit of a reach) moves by an order of magnitude from one strength to the next; on
    the assumption that the truth's seed-to-seed noise does not depend on the deformation, the
    family's pairs together pin it down, and a breakdown is called only where the multiple's
    interval over their spread (``interval_percentiles``) lies above ``breakdown_multiple``.
    The floors' own rows are left as they are."""
    table = table.copy()
    groups = pd.Series(np.asarray(groups), index=table.index)
    is_floor = as_bool(table["is_noise_floor"])
    criterion = breakdown_columns(breakdown_errors) if breakdown_errors is not None else [
        column for column, _, _ in FLOOR_COLUMNS]
    pooled = [f"{key}{suffix}" for key in [c for c, _, _ in FLOOR_COLUMNS] + [WORST_COLUMN]
              for suffix in ("", "_lo", "_hi")] + ["breaks_down"]
    for group in groups[is_floor].unique():
        floor = Floor.of(table[is_floor & (groups == group)].to_dict("records"), interval_percentiles)
        for index in table.index[~is_floor & (groups == group)]:
            row = table.loc[index].to_dict()
            for column, source, kind in FLOOR_COLUMNS:
                values = [row.get(f"{source}{end}", np.nan) for end in ("", "_lo", "_hi")]
                errors = np.array([floor_error(float(v), kind) for v in values if np.isfinite(float(v))])
                row[column], row[f"{column}_lo"], row[f"{column}_hi"] = floor.multiples(
                    errors if len(errors) else np.array([np.nan]), source, interval_percentiles)
            row.update(worst_multiples(row, criterion, breakdown_multiple))
            table.loc[index, pooled] = [row[key] for key in pooled]
    return table


def stage_timings(benchmarks: dict[str, StageCost]) -> pd.DataFrame:
    """Every named stage's wall time and peak memory."""
    return pd.DataFrame(
        [(name, cost.wall_time, cost.max_rss) for name, cost in benchmarks.items()],
        columns=["stage", "wall_time_s", "max_rss_mb"],
    )


MARKDOWN_COLUMNS = ["terrain", "label", "chamfer_spacing", "hausdorff_spacing", "iou", "iou_time_averaged",
                    "width_ratio_mad", "compression_mean", "compression_max", "chamfer_x_floor",
                    "width_ratio_mad_x_floor", "breaks_down", "wall_time_s", "speedup"]


def read_summary(path, columns=()) -> pd.DataFrame:
    """The study summary of ``riverstudy summarize`` with ``columns`` required besides the basic ones."""
    table = read_table(path, SUMMARY_COLUMNS + [c for c in columns if c not in SUMMARY_COLUMNS])
    table["terrain"] = table["terrain"].fillna("").astype(str)
    table["is_noise_floor"] = as_bool(table["is_noise_floor"])
    return table
