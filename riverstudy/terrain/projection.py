"""Numba kernels for channel coordinates: foot points of many points on the centerline.

Every metric and the flow-aligned grouping call this for every particle of every frame,
so it is compiled; ``RiverTerrain.to_channel`` is the orchestration around it.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange


@njit(cache=True, inline="always")
def _frame_at(s, cl_s, cl_points, cl_tangent):
    """Centerline point and unit tangent at arc length s (straight beyond the ends).

    The same linear interpolation as ``np.interp`` over the samples, so the result agrees
    with ``RiverTerrain.centerline_frame`` to rounding.
    """
    last = cl_s.shape[0] - 1
    inside = min(max(s, cl_s[0]), cl_s[last])
    i = np.searchsorted(cl_s, inside, side="right") - 1
    i = min(max(i, 0), last - 1)
    w = (inside - cl_s[i]) / (cl_s[i + 1] - cl_s[i])
    tx = (1.0 - w) * cl_tangent[i, 0] + w * cl_tangent[i + 1, 0]
    ty = (1.0 - w) * cl_tangent[i, 1] + w * cl_tangent[i + 1, 1]
    norm = np.sqrt(tx * tx + ty * ty)
    tx /= norm
    ty /= norm
    px = (1.0 - w) * cl_points[i, 0] + w * cl_points[i + 1, 0] + (s - inside) * tx
    py = (1.0 - w) * cl_points[i, 1] + w * cl_points[i + 1, 1] + (s - inside) * ty
    return px, py, tx, ty


@njit(cache=True, parallel=True)
def project_to_centerline(xy, nearest, cl_s, cl_points, cl_tangent, seg_dir, seg_length,
                          max_refinements, tolerance, max_jump):
    """(s, n) of points ``xy`` given the index of their nearest centerline sample.

    First the foot point on the polyline (the two segments at the nearest sample), then a
    fixed-point refinement of (p - C(s)) . T(s) = 0 against the smooth interpolated frame;
    the refinement is dropped where it wanders off (beyond the bend radius it need not
    converge) and the polyline foot point stands.
    """
    count = xy.shape[0]
    last_segment = seg_length.shape[0] - 1
    s_out = np.empty(count)
    n_out = np.empty(count)
    for k in prange(count):
        x = xy[k, 0]
        y = xy[k, 1]
        best_distance = np.inf
        best_s = 0.0
        for candidate in (nearest[k] - 1, nearest[k]):
            segment = min(max(candidate, 0), last_segment)
            dx = seg_dir[segment, 0]
            dy = seg_dir[segment, 1]
            rx = x - cl_points[segment, 0]
            ry = y - cl_points[segment, 1]
            t = rx * dx + ry * dy
            if segment > 0 and t < 0.0:
                t = 0.0
            if segment < last_segment and t > seg_length[segment]:
                t = seg_length[segment]
            ox = rx - t * dx
            oy = ry - t * dy
            distance = np.sqrt(ox * ox + oy * oy)
            if distance < best_distance:
                best_distance = distance
                best_s = cl_s[segment] + t
        s = best_s
        for _ in range(max_refinements):
            px, py, tx, ty = _frame_at(s, cl_s, cl_points, cl_tangent)
            step = (x - px) * tx + (y - py) * ty
            s += step
            if abs(step) < tolerance:
                break
        if abs(s - best_s) >= max_jump:
            s = best_s
        px, py, tx, ty = _frame_at(s, cl_s, cl_points, cl_tangent)
        s_out[k] = s
        n_out[k] = (x - px) * (-ty) + (y - py) * tx
    return s_out, n_out


@njit(cache=True, inline="always")
def _nearest_one(qx, qy, points, best2):
    """(squared distance, index) of the sample nearest to (qx, qy) among those nearer than sqrt(best2);
    index len(points) if none. From the sample nearest in x the scan goes both ways while a sample
    could still be nearer (its |x_i - qx| below the best distance so far): exact for samples sorted
    by x. Of equally near samples the first is taken."""
    samples = points.shape[0]
    best = samples
    start = min(np.searchsorted(points[:, 0], qx), samples - 1)
    i = start
    while i >= 0:
        dx = qx - points[i, 0]
        if dx > 0 and dx * dx >= best2:
            break
        dy = qy - points[i, 1]
        d2 = dx * dx + dy * dy
        if d2 < best2 or (d2 == best2 and i < best):
            best2, best = d2, i
        i -= 1
    i = start + 1
    while i < samples:
        dx = points[i, 0] - qx
        if dx > 0 and dx * dx >= best2:
            break
        dy = qy - points[i, 1]
        d2 = dx * dx + dy * dy
        if d2 < best2:
            best2, best = d2, i
        i += 1
    return best2, best


@njit(cache=True)
def _nearest_serial(xy, points, bound2, distance, index):
    for k in range(xy.shape[0]):
        d2, best = _nearest_one(xy[k, 0], xy[k, 1], points, bound2)
        if best < points.shape[0]:
            distance[k], index[k] = np.sqrt(d2), best


@njit(cache=True, parallel=True)
def _nearest_parallel(xy, points, bound2, distance, index):
    for k in prange(xy.shape[0]):
        d2, best = _nearest_one(xy[k, 0], xy[k, 1], points, bound2)
        if best < points.shape[0]:
            distance[k], index[k] = np.sqrt(d2), best


PARALLEL_QUERY_POINTS = 20000  # threads pay off only for large queries (the correction asks a few hundred)


def nearest_sorted_sample(xy: np.ndarray, points: np.ndarray, upper_bound: float = np.inf):
    """(distance, index) of the sample of ``points`` (sorted by x, strictly increasing) nearest to each
    of ``xy``; index ``len(points)`` and distance inf where none is nearer than ``upper_bound``
    (``scipy.spatial.cKDTree.query``'s convention). The centerline's samples are sorted by x by
    construction, so this replaces a k-d tree - and importing scipy.spatial, a fixed cost of every
    stage that loads a terrain (``benchmarks/stage_fixed_cost.py``)."""
    xy = np.ascontiguousarray(xy, dtype=np.float64)
    distance = np.full(len(xy), np.inf)
    index = np.full(len(xy), len(points), dtype=np.int64)
    if len(xy) and len(points):
        kernel = _nearest_parallel if len(xy) > PARALLEL_QUERY_POINTS else _nearest_serial
        kernel(xy, np.ascontiguousarray(points, dtype=np.float64), float(upper_bound) ** 2, distance, index)
    return distance, index
