"""The scaling study's tables: accuracy and cost per level, the ground truth's convergence, the cost model.

Reads every level's summary (``riverstudy summarize`` with ``--sweep-point high_radius=r``), the
comparisons of every label and of each level's ground truth with the *finest* level's ground truth,
the simulation diagnostics (particle counts) and the benchmarks of the stages each level re-runs,
and writes:

- ``scaling``: one row per level and label — cost, speed-up, errors as noise-floor multiples of the
  level's own floor, and the errors against the finest ground truth in absolute units (mm and as a
  fraction of the channel width, since a level's spacing unit shrinks with it);
- ``convergence``: per terrain and level, the level's ground truth against the finest's next to the
  level's seed-to-seed floor; ``convergence_order``: the observed order of each (log-log slope);
- ``cost_fit``: every stage's wall time and peak memory, and every result's cost, fitted against the
  particle count as fixed cost + a·N^b (``riverstudy.metrics.scaling``), projected to
  ``scaling.projection_counts``;
- ``crossover``: the particle count (and radius) at which each of ``scaling.speedup_targets`` is reached;
- ``projected_levels``: what the cluster levels (``scaling.cluster_levels``) not run would cost, by the
  fits, at the particle count the levels' N ∝ r^q relation gives them.

A fit the data cannot determine is a row with its reason in ``status``, never numbers.
"""

from __future__ import annotations

import argparse
import logging
import re

import numpy as np
import pandas as pd

from riverstudy.io.atomic import atomic_outputs
from riverstudy.io.tables import read_table, write_table
from riverstudy.metrics.columns import COMPARISON_COLUMNS
from riverstudy.metrics.scaling import IllPosedFit, crossover, fit_cost, observed_order, project
from riverstudy.metrics.summary import label_metrics, read_summary
from riverstudy.metrics.timing import read_benchmark
from riverstudy.stage import (INPUT, NAMED_INPUT, OUTPUT, StageError, add_config_argument, load_stage_config,
                              named_arguments, split_assignment)

log = logging.getLogger(__name__)

LEVEL_COLUMN = "high_radius"
RESIMULATION = "re-simulation"  # the result series of the high-res re-simulation (the ground truth's cost)
TRUTH = "ground truth"  # a level's ground truth, in the comparisons with the finest level's
FLOOR = "noise floor"
_LEVEL_PART = re.compile(r"@high_radius~([^@/]+)")
# (column stem, summary column, kind) of the errors the convergence and the absolute errors report
ERRORS = [("chamfer", "chamfer_m", "distance"), ("iou_error", "iou_time_averaged", "one_minus"),
          ("width", "width_ratio_mad", "distance")]
LEVEL_SUMMARY_COLUMNS = ["label", "terrain", "is_noise_floor", "wall_time_s", "max_rss_mb", "truth_wall_time_s",
                         "speedup", LEVEL_COLUMN, "chamfer_m", "iou_time_averaged", "width_ratio_mad"]
SEED = 20261217  # the parametric bootstrap's seed (fixed: the tables are reproducible)


def configure(parser: argparse.ArgumentParser) -> None:
    add_config_argument(parser)
    parser.add_argument("--levels", nargs="+", required=True, type=INPUT,
                        help="every level's summary ('riverstudy summarize --sweep-point high_radius=r')")
    parser.add_argument("--level-particles", nargs="+", required=True, metavar="RADIUS=DIAGNOSTICS",
                        help="each level's stored reference run's diagnostics CSV (its particle count)")
    parser.add_argument("--level-reference", nargs="*", default=[], metavar="RADIUS=RUN",
                        help="each level's stored reference run (HDF5): how many particle layers deep its last "
                             "frame's water is (scaling.layer_column)")
    parser.add_argument("--versus-finest", nargs="+", required=True, type=NAMED_INPUT, metavar="RADIUS=TABLE",
                        help="per level, the comparison table of each label (and of the level's ground truth) with "
                             "the finest level's ground truth; a table may stand for several levels (a baseline's run "
                             "is the same at every level)")
    parser.add_argument("--stage", nargs="*", default=[], metavar="KIND|RADIUS|BENCHMARK|DIAGNOSTICS",
                        help="a stage's Snakemake benchmark and the diagnostics of the run its particle count is read from")
    parser.add_argument("--out-scaling", required=True, type=OUTPUT, help="per level and label (CSV)")
    parser.add_argument("--out-convergence", required=True, type=OUTPUT, help="the ground truth's convergence (CSV)")
    parser.add_argument("--out-order", required=True, type=OUTPUT, help="observed orders of convergence (CSV)")
    parser.add_argument("--out-cost", required=True, type=OUTPUT, help="the cost model's fits and projections (CSV)")
    parser.add_argument("--out-crossover", required=True, type=OUTPUT, help="particle counts of the speed-up targets (CSV)")
    parser.add_argument("--out-projected", required=True, type=OUTPUT, help="the cluster levels' projected costs (CSV)")


# ---------------------------------------------------------------------------------------- inputs
def particle_count(diagnostics_path) -> int:
    """The particle count of a simulation: the largest of its stored frames (the emitter fills the channel)."""
    table = read_table(diagnostics_path, ["particles"])
    if table.empty:
        raise StageError(f"{diagnostics_path}: simulation diagnostics hold no frames")
    return int(table["particles"].max())


def reference_layers(path, column: float) -> tuple[float, float]:
    """Median and 90th percentile of a run's water depth in particle layers over plan-view columns of
    ``column`` [m], in its last frame (the emitter has filled the channel by then)."""
    from riverstudy.io.particles import ParticleSequenceReader
    from riverstudy.metrics.layers import column_layers

    with ParticleSequenceReader(path) as reader:
        if not len(reader):
            raise StageError(f"{path}: the run holds no frames")
        depth = column_layers(reader.positions(len(reader) - 1), reader.particle_radius, column)
    if not depth.size:
        raise StageError(f"{path}: the last frame holds no water")
    return float(np.median(depth)), float(np.percentile(depth, 90))


def level_radius(option: str, entry: str, text: str) -> float:
    """The level radius ``text`` of ``option``'s argument ``entry``: a positive, finite number of metres."""
    try:
        radius = float(text)
    except ValueError:
        radius = float("nan")
    if not (np.isfinite(radius) and radius > 0.0):
        raise StageError(f"{option} {entry!r}: {text!r} is not a radius in metres (a positive number)")
    return radius


def level_arguments(option: str, items: list[str], form: str) -> dict[float, str]:
    """The ``RADIUS=VALUE`` arguments of ``option`` by level radius; a radius given twice is an error."""
    named: dict[float, str] = {}
    for name, value in named_arguments(option, items, form).items():
        radius = level_radius(option, f"{name}={value}", name)
        if radius in named:
            raise StageError(f"{option}: the level {radius:g} m is given twice")
        named[radius] = value
    return named


def versus_finest_rows(entries: list[str]) -> pd.DataFrame:
    """One row of summary values per ``RADIUS=TABLE`` entry of ``--versus-finest`` (each table read once),
    its level the entry's radius, its method the table's label without terrain and level."""
    tables: dict[str, dict] = {}
    rows = []
    for entry in entries:
        radius, path = split_assignment("--versus-finest", entry, "RADIUS=TABLE")
        level = level_radius("--versus-finest", entry, radius)
        if path not in tables:
            tables[path] = label_metrics(read_table(path, COMPARISON_COLUMNS))
        rows.append(tables[path] | {"method": method_name(tables[path]["label"]), LEVEL_COLUMN: level})
    return pd.DataFrame(rows)


def method_name(label: str) -> str:
    """'bend/A+@high_radius~0.005' -> 'A+' (the method or baseline, without terrain and level)."""
    return _LEVEL_PART.sub("", str(label).split("/", 1)[-1])


def _error(value: float, kind: str) -> float:
    return 1.0 - value if kind == "one_minus" else value


# ---------------------------------------------------------------------------------------- tables
def scaling_rows(summaries: pd.DataFrame, versus_finest: pd.DataFrame, particles: dict[float, int],
                 channel_width: float) -> pd.DataFrame:
    """Per level and label: cost, speed-up, floor multiples at the level, errors against the finest truth."""
    rows = summaries[~summaries["is_noise_floor"]].copy()
    rows.insert(0, "method", rows["label"].map(method_name))
    rows.insert(0, "particles", rows[LEVEL_COLUMN].map(particles))
    finest = versus_finest.set_index(["terrain", "method", LEVEL_COLUMN])
    for stem, column, kind in ERRORS:
        values = [finest[column].get((t, m, r), np.nan) for t, m, r in
                  zip(rows["terrain"], rows["method"], rows[LEVEL_COLUMN])]
        values = np.array([_error(v, kind) for v in values], dtype=np.float64)
        if kind == "distance" and stem == "chamfer":
            rows["chamfer_vs_finest_mm"] = 1000.0 * values
            rows["chamfer_vs_finest_width_fraction"] = values / channel_width
        else:
            rows[f"{stem}_vs_finest"] = values
    keep = ["high_radius", "particles", "terrain", "method", "label", "wall_time_s", "max_rss_mb", "truth_wall_time_s",
            "speedup", "chamfer_x_floor", "width_ratio_mad_x_floor", "iou_time_averaged_error_x_floor",
            "chamfer_vs_finest_mm", "chamfer_vs_finest_width_fraction", "iou_error_vs_finest", "width_vs_finest"]
    return rows[[c for c in keep if c in rows.columns]].sort_values(
        [LEVEL_COLUMN, "terrain", "method"], ascending=[False, True, True]).reset_index(drop=True)


def convergence_rows(summaries: pd.DataFrame, versus_finest: pd.DataFrame, particles: dict[float, int],
                     finest: float, own: float = np.nan, multiple: float = np.inf,
                     layers: dict[float, tuple[float, float]] | None = None) -> pd.DataFrame:
    """Per terrain and level: its ground truth against the finest's, and its seed-to-seed floor.

    ``within_multiple``: the level's truth lies within ``multiple`` times its own floor of the finest
    truth on every error (never the finest itself, which has no difference to judge); with
    ``truth_wall_time_s`` (the level's high-res re-simulation) it says what a converged truth costs.
    ``is_study_level``: the level at ``own``, the study's own high-res radius. ``layers``: per level, the
    median and 90th percentile of its stored reference's depth in particle layers.
    """
    floors = summaries[summaries["is_noise_floor"]].set_index(["terrain", LEVEL_COLUMN])
    truths = versus_finest[versus_finest["method"] == TRUTH].set_index(["terrain", LEVEL_COLUMN])
    truth_times = summaries.groupby(["terrain", LEVEL_COLUMN])["truth_wall_time_s"].max() \
        if "truth_wall_time_s" in summaries else pd.Series(dtype=float)
    rows = []
    for (terrain, radius), floor in floors.iterrows():
        row = {"terrain": terrain, LEVEL_COLUMN: radius, "particles": particles.get(radius, np.nan),
               "is_finest": bool(np.isclose(radius, finest)), "is_study_level": bool(np.isclose(radius, own)),
               "truth_wall_time_s": truth_times.get((terrain, radius), np.nan)}
        row["layers_median"], row["layers_p90"] = (layers or {}).get(radius, (np.nan, np.nan))
        for stem, column, kind in ERRORS:
            scale = 1000.0 if stem == "chamfer" else 1.0
            name = f"{stem}_mm" if stem == "chamfer" else stem
            truth = truths[column].get((terrain, radius), np.nan)
            row[f"truth_{name}"] = scale * _error(truth, kind)
            row[f"floor_{name}"] = scale * _error(floor[column], kind)
            row[f"truth_{stem}_x_floor"] = row[f"truth_{name}"] / row[f"floor_{name}"] if row[f"floor_{name}"] > 0 \
                else np.nan
        multiples = [row[f"truth_{stem}_x_floor"] for stem, _, _ in ERRORS]
        row["within_multiple"] = not row["is_finest"] and bool(np.all(np.isfinite(multiples))) \
            and max(multiples) <= multiple
        rows.append(row)
    return pd.DataFrame(rows).sort_values(["terrain", LEVEL_COLUMN], ascending=[True, False]).reset_index(drop=True)


def order_rows(convergence: pd.DataFrame) -> pd.DataFrame:
    """The observed order of each difference per terrain: the truth's (levels below the finest) and the floor's."""
    rows = []
    for terrain, levels in convergence.groupby("terrain", sort=True):
        for stem, _, _ in ERRORS:
            name = f"{stem}_mm" if stem == "chamfer" else stem
            for quantity, column, used in (("truth vs finest", f"truth_{name}", levels[~levels["is_finest"]]),
                                           ("seed floor", f"floor_{name}", levels)):
                row = {"terrain": terrain, "quantity": quantity, "error": stem, "levels": len(used)}
                try:
                    order = observed_order(used[LEVEL_COLUMN], used[column], f"{terrain} {quantity} {stem}")
                    row |= {"order": order.order, "order_error": order.error, "points": order.points, "status": "ok"}
                except IllPosedFit as err:
                    row |= {"order": np.nan, "order_error": np.nan, "points": 0, "status": str(err)}
                rows.append(row)
    return pd.DataFrame(rows)


def _fit_row(series: str, terrain: str, quantity: str, n, y, projections, draws: int) -> tuple[dict, object]:
    row = {"series": series, "terrain": terrain, "quantity": quantity}
    try:
        fit = fit_cost(n, y, f"{series} {quantity}" + (f" on {terrain}" if terrain else ""))
    except IllPosedFit as err:
        return row | {"status": str(err), "points": int(np.size(n))}, None
    row |= {"status": "ok", "model": fit.model, "fixed": fit.fixed, "fixed_error": fit.fixed_error, "scale": fit.scale,
            "exponent": fit.exponent, "exponent_error": fit.exponent_error, "points": fit.points,
            "distinct_counts": fit.distinct_counts, "n_min": fit.n_min, "n_max": fit.n_max,
            "relative_rms": fit.relative_rms}
    for count in projections:
        estimate = project(fit, count, draws, SEED)
        key = f"at_{count:.0e}".replace("+", "")
        row |= {key: estimate.value, f"{key}_low": estimate.low, f"{key}_high": estimate.high,
                f"{key}_extrapolated": estimate.extrapolated}
    return row, fit


def cost_rows(stages: pd.DataFrame, scaling: pd.DataFrame, projections, draws: int):
    """Fits of every stage kind (pooled over terrains) and of every result's cost per terrain; also
    returns the result fits by (terrain, series) for the crossovers."""
    rows, fits = [], {}
    for kind, table in stages.groupby("kind", sort=True):
        for quantity in ("wall_time_s", "max_rss_mb"):
            known = table[np.isfinite(table[quantity])]
            rows.append(_fit_row(f"stage {kind}", "", quantity, known["particles"], known[quantity], projections,
                                 draws)[0])
    for terrain, table in scaling.groupby("terrain", sort=True):
        truth = table.drop_duplicates(LEVEL_COLUMN)
        row, fits[(terrain, RESIMULATION)] = _fit_row(RESIMULATION, terrain, "wall_time_s", truth["particles"],
                                                      truth["truth_wall_time_s"], projections, draws)
        rows.append(row)
        for method, results in table.groupby("method", sort=False):
            row, fits[(terrain, method)] = _fit_row(method, terrain, "wall_time_s", results["particles"],
                                                    results["wall_time_s"], projections, draws)
            rows.append(row)
    return pd.DataFrame(rows), fits


def crossover_rows(fits: dict, targets: dict[str, float], scaling: pd.DataFrame, draws: int) -> pd.DataFrame:
    """The particle count at which each target speed-up is reached, per terrain, and the radius it means."""
    labels = {"A+": "A+", "B+": "B+", "low": "low-res", "medium": "medium-res"}
    # radius of a particle count: N ≈ k·r^q fitted to the levels (q about -3)
    levels = scaling.drop_duplicates(LEVEL_COLUMN)
    radius_of = (np.polyfit(np.log(levels["particles"]), np.log(levels[LEVEL_COLUMN]), 1) if len(levels) >= 2
                 else None)
    rows = []
    for terrain in sorted(scaling["terrain"].unique()):
        measured = scaling[scaling["terrain"] == terrain]
        for method, target in targets.items():
            name = labels.get(method, method)
            row = {"terrain": terrain, "method": name, "target_speedup": target}
            at = measured[measured["method"] == name]
            best = at.loc[at["speedup"].idxmax()] if len(at) and at["speedup"].notna().any() else None
            row |= {"measured_best_speedup": best["speedup"] if best is not None else np.nan,
                    "measured_at_particles": best["particles"] if best is not None else np.nan,
                    "reached_in_data": bool(best is not None and best["speedup"] >= target)}
            resim, cost = fits.get((terrain, RESIMULATION)), fits.get((terrain, name))
            if resim is None or cost is None:
                missing = RESIMULATION if resim is None else name
                rows.append(row | {"status": f"no cost fit of {missing} on {terrain} (see cost_fit)"})
                continue
            found = crossover(resim, cost, target, draws, SEED)
            row |= {"status": "ok", "cost_model": cost.model, "particles": found.value, "particles_low": found.low, "particles_high": found.high,
                    "extrapolated": found.extrapolated, "draws_reaching": found.reached}
            if radius_of is not None and np.isfinite(found.value):
                slope, intercept = radius_of
                row["high_radius_m"] = float(np.exp(intercept + slope * np.log(found.value)))
            rows.append(row)
    return pd.DataFrame(rows)


def projected_level_rows(fits: dict, radii, scaling: pd.DataFrame, draws: int) -> pd.DataFrame:
    """Each of ``radii`` (levels not run): its particle count from the levels' log-log relation of N and r,
    and every result's fitted wall time there with its interval."""
    levels = scaling.drop_duplicates(LEVEL_COLUMN)
    rows = []
    if len(levels) < 2:
        return pd.DataFrame([{LEVEL_COLUMN: r, "status": "a particle count needs two or more levels run"}
                             for r in radii])
    slope, intercept = np.polyfit(np.log(levels[LEVEL_COLUMN]), np.log(levels["particles"]), 1)
    for radius in sorted(radii, reverse=True):
        count = float(np.exp(intercept + slope * np.log(radius)))
        for (terrain, series), fit in sorted(fits.items()):
            row = {LEVEL_COLUMN: radius, "particles": count, "terrain": terrain, "series": series}
            if fit is None:
                rows.append(row | {"status": "no cost fit (see cost_fit)"})
                continue
            estimate = project(fit, count, draws, SEED)
            rows.append(row | {"status": "ok", "model": fit.model, "wall_time_s": estimate.value, "wall_time_s_low": estimate.low,
                               "wall_time_s_high": estimate.high, "extrapolated": estimate.extrapolated})
    return pd.DataFrame(rows, columns=[LEVEL_COLUMN, "particles", "terrain", "series", "status", "model", "wall_time_s",
                                       "wall_time_s_low", "wall_time_s_high", "extrapolated"])


# ---------------------------------------------------------------------------------------- stage
def _stages(specs: list[str], particles_of) -> pd.DataFrame:
    rows = []
    for spec in specs:
        parts = spec.split("|")
        if len(parts) != 4 or not all(parts):
            raise StageError(f"--stage {spec!r}: expected KIND|RADIUS|BENCHMARK|DIAGNOSTICS")
        kind, radius, benchmark, diagnostics = parts
        level = level_radius("--stage", spec, radius)
        cost = read_benchmark(benchmark)
        rows.append({"kind": kind, LEVEL_COLUMN: level, "particles": particles_of(diagnostics),
                     "wall_time_s": cost.wall_time, "max_rss_mb": cost.max_rss, "benchmark": benchmark})
    return pd.DataFrame(rows, columns=["kind", LEVEL_COLUMN, "particles", "wall_time_s", "max_rss_mb", "benchmark"])


def run(args: argparse.Namespace) -> None:
    config = load_stage_config(args)
    scaling_config = config["scaling"]
    own = config["simulation"]["resolutions"]["high"]
    counts: dict[str, int] = {}

    def particles_of(path: str) -> int:
        if path not in counts:
            counts[path] = particle_count(path)
        return counts[path]

    particles = {r: particles_of(path) for r, path in
                 level_arguments("--level-particles", args.level_particles, "RADIUS=DIAGNOSTICS").items()}
    summaries = pd.concat([read_summary(path, LEVEL_SUMMARY_COLUMNS) for path in args.levels], ignore_index=True)
    summaries[LEVEL_COLUMN] = summaries[LEVEL_COLUMN].astype(float)
    unknown = sorted(set(summaries[LEVEL_COLUMN]) - set(particles))
    if unknown:
        raise StageError(f"--levels: summaries of level(s) {unknown} have no --level-particles entry")
    finest = min(particles)
    versus = versus_finest_rows(args.versus_finest)

    scaling = scaling_rows(summaries, versus, particles, config["terrain"]["channel_width"])
    layers = {r: reference_layers(path, scaling_config["layer_column"]) for r, path in
              level_arguments("--level-reference", args.level_reference, "RADIUS=RUN").items()}
    convergence = convergence_rows(summaries, versus, particles, finest, own, scaling_config["converged_multiple"],
                                   layers)
    orders = order_rows(convergence)
    stages = _stages(args.stage, particles_of)
    draws = scaling_config["bootstrap_draws"]
    costs, fits = cost_rows(stages, scaling, scaling_config["projection_counts"], draws)
    crossovers = crossover_rows(fits, scaling_config["speedup_targets"], scaling, draws)
    not_run = [r for r in scaling_config["cluster_levels"] if r not in particles]
    projected = projected_level_rows(fits, not_run, scaling, draws)

    provenance = dict(stage="scaling-table", config_file=str(args.config), levels=" ".join(args.levels),
                      finest_level=finest)
    with atomic_outputs(args.out_scaling, args.out_convergence, args.out_order, args.out_cost, args.out_crossover,
                        args.out_projected) as (out_scaling, out_convergence, out_order, out_cost, out_crossover,
                                                out_projected):
        write_table(out_scaling, scaling, config, table_kind="scaling", **provenance)
        write_table(out_convergence, convergence, config, table_kind="convergence", **provenance)
        write_table(out_order, orders, config, table_kind="convergence_order", **provenance)
        write_table(out_cost, costs, config, table_kind="cost_fit", **provenance)
        write_table(out_crossover, crossovers, config, table_kind="crossover", **provenance)
        write_table(out_projected, projected, config, table_kind="projected_levels", **provenance)
    log.info("scaling: %d levels, %d results, %d fits (%d ok) -> %s", len(particles), len(scaling), len(costs),
             int((costs["status"] == "ok").sum()), args.out_cost)
