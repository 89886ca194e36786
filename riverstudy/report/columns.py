"""What a reader sees as the header of a table column: words and units, not code names.

The tables (CSV) keep their column names; the write-up shows ``header(column)``. The
accuracy table of the summary is split in two for the page: ``SUMMARY_MAIN`` (errors as
multiples of the noise floor, cost) and ``SUMMARY_APPENDIX`` (the errors in their own units).
"""

from __future__ import annotations

# "×" is a multiple: "[× floor]" reads "times the noise floor" (a no-break space keeps it on one line)
HEADERS = {
    "label": "result",
    "terrain": "terrain",
    "method": "method",
    "chamfer_spacing": "Chamfer [spacings]",
    "chamfer_m": "Chamfer [m]",
    "hausdorff_spacing": "Hausdorff-95 [spacings]",
    "hausdorff_m": "Hausdorff-95 [m]",
    "iou": "IoU per frame",
    "iou_time_averaged": "IoU of the mean flow",
    "width_ratio_mad": "width error (mean abs. ratio − 1)",
    "depth_ratio_mad": "depth error (mean abs. ratio − 1)",
    "compression_mean": "mean compression",
    "compression_max": "max. compression",
    "chamfer_x_floor": "Chamfer [×\u00a0floor]",
    "hausdorff_x_floor": "Hausdorff-95 [×\u00a0floor]",
    "iou_error_x_floor": "1 − IoU [×\u00a0floor]",
    "iou_time_averaged_error_x_floor": "1 − IoU of the mean flow [×\u00a0floor]",
    "width_ratio_mad_x_floor": "width error [×\u00a0floor]",
    "depth_ratio_mad_x_floor": "depth error [×\u00a0floor]",
    "worst_x_floor": "worst error [×\u00a0floor]",
    "breaks_down": "breaks down",
    "wall_time_s": "wall time [s]",
    "truth_wall_time_s": "re-simulation wall time [s]",
    "max_rss_mb": "peak memory [MB]",
    "speedup": "speed-up [×]",
    # the scaling study (riverstudy.report.scaling)
    "high_radius": "high-res radius [m]",
    "particles": "particles",
    "chamfer_vs_finest_mm": "Chamfer vs finest truth [mm]",
    "chamfer_vs_finest_width_fraction": "Chamfer vs finest truth [channel widths]",
    "iou_error_vs_finest": "1 − IoU of the mean flow vs finest truth",
    "width_vs_finest": "width error vs finest truth",
    "truth_chamfer_mm": "truth vs finest: Chamfer [mm]",
    "floor_chamfer_mm": "seed floor: Chamfer [mm]",
    "truth_chamfer_x_floor": "truth vs finest: Chamfer [×\u00a0floor]",
    "truth_iou_error": "truth vs finest: 1 − IoU",
    "floor_iou_error": "seed floor: 1 − IoU",
    "truth_iou_error_x_floor": "truth vs finest: 1 − IoU [×\u00a0floor]",
    "truth_width": "truth vs finest: width error",
    "floor_width": "seed floor: width error",
    "truth_width_x_floor": "truth vs finest: width error [×\u00a0floor]",
    "series": "cost of",
    "quantity": "quantity",
    "status": "fit",
    "fixed": "fixed cost",
    "fixed_error": "± fixed",
    "exponent": "exponent b",
    "exponent_error": "± b",
    "relative_rms": "rel. rms residual",
    "target_speedup": "target speed-up [×]",
    "particles_low": "particles (−1σ)",
    "particles_high": "particles (+1σ)",
    "extrapolated": "extrapolated",
    "high_radius_m": "at radius [m]",
    "measured_best_speedup": "best measured speed-up [×]",
    "wall_time_s_low": "wall time −1σ [s]",
    "wall_time_s_high": "wall time +1σ [s]",
}

# the stability onsets name an error per column; its cells are deformation strengths
ONSET_HEADERS = {
    "terrain": "terrain family",
    "chamfer_x_floor": "Chamfer",
    "hausdorff_x_floor": "Hausdorff-95",
    "iou_error_x_floor": "1 − IoU",
    "iou_time_averaged_error_x_floor": "1 − IoU of the mean flow",
    "width_ratio_mad_x_floor": "width error",
    "depth_ratio_mad_x_floor": "depth error",
    "velocity_error_x_floor": "velocity field",
    "kinetic_energy_error_x_floor": "kinetic energy",
    "flow_velocity_ratio_mad_x_floor": "flow velocity along s",
    "volume_profile_error_x_floor": "water along s",
    "volume_deficit_max_x_floor": "largest deficit",
    "sliced_wasserstein_x_floor": "sliced Wasserstein",
    "sliced_wasserstein_phase_x_floor": "sliced Wasserstein (with velocities)",
    "flicker_occupancy_error_x_floor": "flicker (occupancy)",
    "flicker_acceleration_error_x_floor": "flicker (acceleration)",
    "worst_x_floor": "worst error",
}

SUMMARY_MAIN = ["label", "chamfer_x_floor", "width_ratio_mad_x_floor", "worst_x_floor", "breaks_down",
                "wall_time_s", "speedup"]
SUMMARY_APPENDIX = ["label", "chamfer_spacing", "hausdorff_spacing", "iou", "iou_time_averaged", "width_ratio_mad",
                    "compression_mean"]

HEADER_SETS = {"columns": HEADERS, "onsets": {**HEADERS, **ONSET_HEADERS}}


def header(column: str, headers: str = "columns") -> str:
    """The reader's header of ``column`` (as it is when none is known: Table 1's are already words)."""
    return HEADER_SETS[headers].get(column, column)
