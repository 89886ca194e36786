"""Synthetic inputs for the figure tests: channel water, particle files, study tables."""

from __future__ import annotations

import numpy as np

from riverstudy.io.particles import ParticleSequenceWriter
from riverstudy.metrics.shape import rest_spacing
from riverstudy.terrain.generate import RiverTerrain


def channel_water(terrain: RiverTerrain, particle_radius: float, depth: float, s_range=None) -> np.ndarray:
    """Water at rest filling the channel up to ``depth`` above the centreline bed (rest-spacing lattice)."""
    spacing = rest_spacing(particle_radius)
    s_lo, s_hi = s_range if s_range is not None else (terrain.emitter.s, terrain.outlet_s)
    xs = np.arange(*terrain.x_range, spacing) + 0.5 * spacing
    ys = np.arange(*terrain.y_range, spacing) + 0.5 * spacing
    x, y = (grid.ravel() for grid in np.meshgrid(xs, ys))
    s, n = terrain.to_channel(x, y)
    keep = (s >= s_lo) & (s <= s_hi) & (np.abs(n) <= terrain.halfwidth(s))
    x, y, s = x[keep], y[keep], s[keep]
    ground = terrain.height(x, y)
    level = terrain.bed_height(s) + depth
    layers = np.arange(int(np.ceil(depth / spacing)) + 1) * spacing + 0.5 * spacing
    z = terrain.bed_height(s)[:, None] + layers[None, :]
    wet = (z > ground[:, None]) & (z < level[:, None])
    rows, cols = np.nonzero(wet)
    return np.column_stack([x[rows], y[rows], z[rows, cols]])


def write_sequence(path, frames, particle_radius: float, frame_rate: float = 20.0) -> None:
    """An H5Part file with one frame per (N, 3) positions array (water flowing along +x)."""
    with ParticleSequenceWriter(path, {"seed": 1, "config": "x: 1"}, particle_radius=particle_radius,
                                frame_rate=frame_rate) as writer:
        for index, positions in enumerate(frames):
            count = len(positions)
            velocities = np.tile([0.3, 0.0, 0.0], (count, 1))
            writer.write_frame(index / frame_rate, positions, velocities, np.full(count, 1000.0), np.arange(count))


# ------------------------------------------------------------------------------ study tables
def write_csv(path, table, comment: str = "synthetic table for the figure tests") -> None:
    """A CSV with a '#' provenance line, as the metrics stages write them."""
    with open(path, "w", newline="") as handle:
        handle.write(f"# note: {comment}\n")
        table.to_csv(handle, index=False)


# (method, wall time s, chamfer x floor, width x floor, iou x floor, cost stages) per terrain
SUMMARY_METHODS = [
    ("A", 4.0, 6.0, 5.0, 7.0, "field_{t}"),
    ("B", 40.0, 2.5, 3.0, 2.0, "sim_low_{t}+pca_B_{t}"),
    ("B-flow", 41.0, 2.0, 1.5, 1.8, "sim_low_{t}+pca_B-flow_{t}"),
    ("A+", 9.0, 4.0, 4.5, 5.0, "field_A-plus_{t}"),
    ("B+", 46.0, 1.8, 2.0, 1.6, "sim_low_{t}+pca_B-plus_{t}"),
    ("low-res", 30.0, 8.0, float("inf"), 9.0, "sim_low_{t}"),
    ("medium-res", 70.0, 1.5, 1.4, 1.3, "sim_medium_{t}"),
]
TRUTH_SECONDS = {"bend": 160.0, "narrow": 150.0}
STAGE_SECONDS = {"sim_low": 30.0, "pca_B": 10.0, "pca_B-flow": 11.0, "field": 4.0, "field_A-plus": 9.0,
                 "pca_B-plus": 16.0, "sim_medium": 70.0}


def synthetic_summary(breakdown_multiple: float = 4.0) -> "pd.DataFrame":
    import pandas as pd

    rows = []
    for terrain, truth in TRUTH_SECONDS.items():
        scale = 1.0 if terrain == "bend" else 1.3
        for method, wall, chamfer, width, iou, stages in SUMMARY_METHODS:
            wall = wall * (1.0 if terrain == "bend" else 0.9)
            worst = max(chamfer, width, iou) * scale
            rows.append({"terrain": terrain, "label": f"{terrain}/{method}", "is_noise_floor": False, "frames": 6,
                         "chamfer_x_floor": chamfer * scale, "width_ratio_mad_x_floor": width * scale,
                         "iou_time_averaged_error_x_floor": iou * scale, "worst_x_floor": worst,
                         "breaks_down": worst > breakdown_multiple, "cost_stages": stages.format(t=terrain),
                         "wall_time_s": wall, "truth_wall_time_s": truth, "speedup": truth / wall})
        rows.append({"terrain": terrain, "label": f"{terrain}/noise floor", "is_noise_floor": True, "frames": 6,
                     "chamfer_x_floor": 1.0, "width_ratio_mad_x_floor": 1.0, "iou_time_averaged_error_x_floor": 1.0,
                     "worst_x_floor": 1.0, "breaks_down": False, "cost_stages": "",
                     "wall_time_s": float("nan"), "truth_wall_time_s": truth, "speedup": float("nan")})
    return pd.DataFrame(rows)


def synthetic_stage_timings() -> "pd.DataFrame":
    import pandas as pd

    rows = []
    for terrain in TRUTH_SECONDS:
        factor = 1.0 if terrain == "bend" else 0.9
        for stage, seconds in STAGE_SECONDS.items():
            rows.append((f"{stage}_{terrain}", seconds * factor, 500.0))
        rows.append((f"sim_high_{terrain}", TRUTH_SECONDS[terrain], 900.0))
    return pd.DataFrame(rows, columns=["stage", "wall_time_s", "max_rss_mb"])


def synthetic_profile(label: str, terrain: str, width_ratio, depth_ratio, truth_width: float = 0.3,
                      s_max: float = 1.0) -> "pd.DataFrame":
    """A width profile table (metrics PROFILE_COLUMNS) with the given ratios per s-bin."""
    import pandas as pd

    width_ratio, depth_ratio = np.asarray(width_ratio, float), np.asarray(depth_ratio, float)
    edges = np.linspace(0.0, s_max, len(width_ratio) + 1)
    rows = []
    spacing = 0.0186
    for b in range(len(width_ratio)):
        values = {"width_candidate": truth_width * width_ratio[b], "width_truth": truth_width,
                  "width_ratio": width_ratio[b], "depth_candidate": 0.1 * depth_ratio[b], "depth_truth": 0.1,
                  "depth_ratio": depth_ratio[b], "frames": 6}
        for metric, value in values.items():
            units = ("1",) if metric.endswith("ratio") else ("count",) if metric == "frames" else ("m", "spacing")
            for unit in units:
                rows.append((label, terrain, b, 0.5 * (edges[b] + edges[b + 1]), edges[b], edges[b + 1], metric,
                             value / spacing if unit == "spacing" else value, unit))
    return pd.DataFrame(rows, columns=["label", "terrain", "s_bin", "s", "s_lo", "s_hi", "metric", "value", "unit"])


def synthetic_sweep(with_varied_column: bool = True) -> "pd.DataFrame":
    """Sweep results as ``riverstudy sweep-table`` writes them: methods A and B on bend, the
    strength and groups swept one at a time around the default point (strength 1, 16 groups),
    labels and terrains carrying their '@key=value' overrides, a noise-floor row per point.

    A's error grows 1.5x per unit strength from 2 (crosses 4 between strength 1 and 2); B has
    no result at strength 3 and degenerate groups (reason given) at strength 2.5.
    """
    import pandas as pd

    defaults = {"strength": 1.0, "target_radius": 0.02, "groups": 16.0, "lattice_spacing": 0.04,
                "correspondences": 2000.0}
    rows = []

    def point_rows(varied, methods, **changes):
        values = defaults | changes
        overrides = "".join(f"@{key}={value:g}" for key, value in changes.items() if key != "strength")
        terrain = "bend" + "".join(f"@strength={value:g}" for key, value in changes.items() if key == "strength")
        for method, error, wall, reason in methods + [("noise floor", 1.0, float("nan"), "")]:
            row = {"label": f"{terrain}/{method}{overrides if method != 'noise floor' else ''}", "terrain": terrain,
                   "is_noise_floor": method == "noise floor", **values, "worst_x_floor": error,
                   "chamfer_x_floor": error * 0.8, "width_ratio_mad_x_floor": error * 0.6,
                   "iou_time_averaged_error_x_floor": error * 0.7, "wall_time_s": wall,
                   "breaks_down": bool(np.isfinite(error) and error > 4.0), "reason": reason}
            if with_varied_column:
                row = {"varied": varied} | row
            rows.append(row)

    def errors(strength):
        a = 2.0 * 1.5 ** strength if strength else 0.9
        b = {3.0: float("nan")}.get(strength, 1.2 + 0.4 * strength)
        return [("A", a, 4.0, ""), ("B", b, 40.0, "degenerate groups: too_few" if strength == 2.5 else "")]

    point_rows("default", errors(1.0))
    for strength in (0.0, 0.5, 2.0, 3.0):
        point_rows("strength", errors(strength), strength=strength)
    point_rows("strength", errors(2.5)[1:], strength=2.5)  # only B was run there
    for groups in (4.0, 8.0, 32.0):
        point_rows("groups", [("A", 3.0, 4.0, ""), ("B", 1.6 + 4.0 / groups, 38.0 + groups / 8, "")], groups=groups)
    return pd.DataFrame(rows)
