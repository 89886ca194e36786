"""A channel centerline as a 2D polyline, and the channel coordinates (s, n) it defines.

s is the arc length along the polyline from its first point, n the signed lateral offset,
positive to the left of the direction of travel. The procedural terrains
(``RiverTerrain``) build theirs from the meander formula; a user's scene gives one as points
(``Centerline(points)``, e.g. read from a CSV), which is all method B-flow and a
centreline correspondence need.
"""

from __future__ import annotations

import numpy as np
from riverstudy.terrain.projection import PARALLEL_QUERY_POINTS, nearest_sorted_sample, project_to_centerline
PROJECTION_MAX_REFINEMENTS = 60
PROJECTION_TOLERANCE = 1e-12  # metres


class Centerline:
    """The polyline through ``points`` (M, 2), M >= 2, in the direction of the flow."""

    def __init__(self, points: np.ndarray):
        points = np.asarray(points, dtype=np.float64)
        if points.ndim != 2 or points.shape[1] != 2 or len(points) < 2:
            raise ValueError(f"a centerline needs at least 2 points (M, 2); got an array of shape {points.shape}")
        if not np.isfinite(points).all():
            raise ValueError("centerline points contain NaN or inf")
        segments = np.diff(points, axis=0)
        seg_length = np.linalg.norm(segments, axis=1)
        if np.any(seg_length <= 0.0):
            raise ValueError(f"centerline points {np.flatnonzero(seg_length <= 0.0)[:5].tolist()} repeat the next "
                             "point: a centerline needs distinct consecutive points")
        self.points = points
        self.s = np.concatenate([[0.0], np.cumsum(seg_length)])
        self.length = float(self.s[-1])
        tangent = np.gradient(points, self.s, axis=0)
        tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
        self.tangent = tangent
        self.normal = np.column_stack([-tangent[:, 1], tangent[:, 0]])  # left of the flow
        self.seg_dir = segments / seg_length[:, None]
        self.seg_length = seg_length
        # A procedural river's samples are sorted by x: an exact scan finds the nearest one without a
        # k-d tree (and without importing scipy.spatial, a fixed cost of every stage that loads a
        # terrain); a user's centerline may turn back in x: a k-d tree, built on first use.
        self._sorted_by_x = bool(np.all(np.diff(points[:, 0]) > 0.0))
        self._tree = None

    def query(self, xy: np.ndarray, distance_upper_bound: float = np.inf) -> tuple[np.ndarray, np.ndarray]:
        """Nearest centerline sample (distance, index) of points xy (N, 2); beyond ``distance_upper_bound``
        distance inf and index len(points), as ``scipy.spatial.cKDTree.query`` gives them."""
        if self._sorted_by_x:
            return nearest_sorted_sample(xy, self.points, distance_upper_bound)
        if self._tree is None:
            from scipy.spatial import cKDTree

            self._tree = cKDTree(self.points)
        # Threads pay off only for large queries: starting them costs about 0.5 ms, as much as
        # a thousand single-thread lookups (the correction asks for a few hundred per call).
        return self._tree.query(xy, workers=-1 if len(xy) > PARALLEL_QUERY_POINTS else 1,
                                distance_upper_bound=distance_upper_bound)

    def nearest_sample(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Index of the centerline sample nearest to each point (x, y), flattened."""
        return self.query(np.column_stack([np.ravel(x), np.ravel(y)]).astype(np.float64))[1]

    def to_channel(self, x: np.ndarray, y: np.ndarray, near: np.ndarray | None = None
                   ) -> tuple[np.ndarray, np.ndarray]:
        """Channel coordinates (s, n) of points (x, y): foot point on the centerline polyline.

        Points beyond the ends get s < 0 or s > L along the end tangents. ``near`` (flattened,
        one per point) is the ``nearest_sample`` of points within a few millimetres, if known:
        the refinement below reaches the same foot point from it, and the tree search, most
        of the cost, is saved.
        """
        xy = np.column_stack([np.ravel(x), np.ravel(y)]).astype(np.float64)
        nearest = self.nearest_sample(x, y) if near is None else np.ravel(near)
        # The refinement makes the round trip point -> (s, n) -> point exact to rounding
        # against the smooth frame that from_channel uses.
        s, n = project_to_centerline(
            xy, nearest.astype(np.int64), self.s, self.points, self.tangent, self.seg_dir,
            self.seg_length, PROJECTION_MAX_REFINEMENTS, PROJECTION_TOLERANCE, 10.0 * self.seg_length.max(),
        )
        shape = np.shape(x)
        return s.reshape(shape), n.reshape(shape)

    def centerline_frame(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Centerline point, unit tangent and unit left normal (all 2D) at arc lengths s."""
        s = np.ravel(np.asarray(s, dtype=np.float64))
        inside = np.clip(s, 0.0, self.length)
        point = np.column_stack([np.interp(inside, self.s, self.points[:, k]) for k in range(2)])
        tangent = np.column_stack([np.interp(inside, self.s, self.tangent[:, k]) for k in range(2)])
        tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
        # Beyond the ends the centerline continues straight along the end tangent.
        point = point + (s - inside)[:, None] * tangent
        normal = np.column_stack([-tangent[:, 1], tangent[:, 0]])
        return point, tangent, normal

    def from_channel(self, s: np.ndarray, n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        shape = np.shape(s)
        point, _, normal = self.centerline_frame(s)
        xy = point + np.ravel(n)[:, None] * normal
        return xy[:, 0].reshape(shape), xy[:, 1].reshape(shape)
