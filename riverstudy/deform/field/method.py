"""Method A (paper section 3): a Laplace-smoothed displacement field from terrain correspondences.

Corresponding point pairs (p0 on the base terrain, p1 on the deformed one) give displacements
d = p1 - p0. They are assigned to the nodes of a regular lattice enclosing terrains and water
(nearest node, or a trilinear splat onto the cell's 8 corners), those nodes are fixed
(Dirichlet), and every other node solves the discrete Laplace equation with the standard
7-point stencil, the outer faces being natural (Neumann) boundaries. The paper's method is
reproduced as printed: the field interpolates between terrain points and extrapolates into
the water above them; its weaknesses are part of the study.

This module holds ``FieldSettings``, assigns correspondences, evaluates the field and moves
particles; the lattice is ``lattice.py``, the Laplace solve ``laplace.py`` (conjugate gradients
with the V-cycle of ``multigrid.py``, or a sparse LU for small lattices).

Displacements and their gradient between nodes come from trilinear interpolation; the
Jacobian I + grad(v) is the exact derivative of the piecewise-trilinear map that moves the
particles, so det(I + grad(v)) - 1 is the map's actual local volume change.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numba import njit, prange

from riverstudy.config import default_config
from riverstudy.deform.field.lattice import Lattice
from riverstudy.io.paths import missing_reason

SPLAT_MODES = ("nearest", "trilinear")
CORRESPONDENCE_COLUMNS = ("x0", "y0", "z0", "x1", "y1", "z1")


@dataclass(frozen=True)
class FieldSettings:
    """The ``method_a`` config section (lengths in metres) and the study seed that samples the pairs."""

    lattice_spacing: float
    lattice_padding: float
    max_lattice_nodes: int
    correspondences: int  # pairs sampled on the two terrain surfaces
    correspondence_band: float  # the sampled pairs cover the channel plus this band on each side
    correspondence_file: str | None  # CSV x0,y0,z0,x1,y1,z1 instead of sampled pairs
    splat: str  # "nearest" | "trilinear"
    solver: str  # "cg" | "direct"
    cg_preconditioner: str  # "multigrid" | "jacobi"
    cg_tolerance: float
    cg_max_iterations: int
    direct_max_unknowns: int
    seed: int  # study.seed

    @classmethod
    def from_config(cls, method_a: dict, seed: int) -> "FieldSettings":
        m = method_a
        return cls(
            lattice_spacing=float(m["lattice_spacing"]), lattice_padding=float(m["lattice_padding"]),
            max_lattice_nodes=int(m["max_lattice_nodes"]), correspondences=int(m["correspondences"]),
            correspondence_band=float(m["correspondence_band"]), correspondence_file=m["correspondence_file"],
            splat=m["splat"], solver=m["solver"], cg_preconditioner=m["cg_preconditioner"],
            cg_tolerance=float(m["cg_tolerance"]), cg_max_iterations=int(m["cg_max_iterations"]),
            direct_max_unknowns=int(m["direct_max_unknowns"]), seed=int(seed),
        )

    @classmethod
    def defaults(cls, seed: int = 0, **keys) -> "FieldSettings":
        """The config's ``method_a`` (schema defaults), with ``keys`` overridden and validated."""
        config = default_config({"method_a": keys, "study": {"seed": seed}})
        return cls.from_config(config["method_a"], config["study"]["seed"])

    @property
    def correspondence_source(self) -> str:
        """Where the pairs come from, as the provenance records it: ``file:<path>`` or ``sampled``."""
        return "sampled" if self.correspondence_file is None else f"file:{self.correspondence_file}"


# --------------------------------------------------------------------- correspondences
def check_correspondences(p0: np.ndarray, p1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Validate pairs: equal (N, 3) shapes, N >= 1, all finite. Returns float64 copies."""
    p0 = np.asarray(p0, dtype=np.float64)
    p1 = np.asarray(p1, dtype=np.float64)
    if p0.ndim != 2 or p0.shape[1:] != (3,) or p0.shape != p1.shape:
        raise ValueError(
            f"correspondence arrays must both be (N, 3); got p0 {p0.shape} and p1 {p1.shape}"
        )
    if len(p0) == 0:
        raise ValueError("no correspondences: at least one point pair is needed to fix the field")
    bad = np.flatnonzero(~(np.isfinite(p0).all(axis=1) & np.isfinite(p1).all(axis=1)))
    if len(bad):
        raise ValueError(
            f"{len(bad)} correspondence pair(s) contain NaN or inf, at pair index(es) {_preview(bad)}"
        )
    return p0, p1


def _preview(indices: np.ndarray, limit: int = 20) -> str:
    shown = ", ".join(str(int(i)) for i in indices[:limit])
    return shown + (f", ... ({len(indices) - limit} more)" if len(indices) > limit else "")


def read_correspondence_csv(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """Pairs from a CSV with columns x0,y0,z0,x1,y1,z1 (``#`` comment lines allowed)."""
    import pandas as pd

    path = Path(path)
    missing = missing_reason(path)
    if missing:
        raise FileNotFoundError(f"{path}: correspondence file {missing}")
    try:
        table = pd.read_csv(path, comment="#", skipinitialspace=True)
    except pd.errors.EmptyDataError as err:
        raise ValueError(f"{path}: correspondence file is empty: no correspondences") from err
    except (pd.errors.ParserError, UnicodeDecodeError) as err:
        raise ValueError(f"{path}: not a readable CSV file: {err}") from err
    except OSError as err:  # a directory, no permission, an I/O error
        raise ValueError(f"{path}: correspondence file is unreadable: {err}") from err
    table.columns = [str(c).strip() for c in table.columns]
    missing = [c for c in CORRESPONDENCE_COLUMNS if c not in table.columns]
    if missing:
        raise ValueError(
            f"{path}: missing column(s) {', '.join(missing)}; a correspondence file needs the columns "
            f"{','.join(CORRESPONDENCE_COLUMNS)} (found: {','.join(table.columns)})"
        )
    if len(table) == 0:
        raise ValueError(f"{path}: no correspondences (the file has a header but no rows)")
    values = table[list(CORRESPONDENCE_COLUMNS)].apply(pd.to_numeric, errors="coerce").to_numpy(np.float64)
    bad = np.flatnonzero(~np.isfinite(values).all(axis=1))
    if len(bad):
        raise ValueError(
            f"{path}: {len(bad)} row(s) hold NaN, inf or non-numbers: data row(s) {_preview(bad + 1)} "
            "(1-based, header and comment lines not counted)"
        )
    return values[:, :3].copy(), values[:, 3:].copy()


def corner_weights(lattice: Lattice, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Trilinear weights of points (inside the lattice box) on the 8 corners of their cells:
    (flat node index, weight, point index), one entry per corner of non-zero weight."""
    u = lattice.lattice_coordinates(points)
    base = np.minimum(np.floor(u).astype(np.int64), np.asarray(lattice.shape) - 2)
    frac = u - base
    flats, weight_list = [], []
    for corner in np.ndindex(2, 2, 2):
        offset = np.asarray(corner)
        weight_list.append(np.prod(np.where(offset == 1, frac, 1.0 - frac), axis=1))
        flats.append(np.ravel_multi_index(tuple((base + offset).T), lattice.shape))
    flat, weights = np.concatenate(flats), np.concatenate(weight_list)
    rows = np.tile(np.arange(len(u)), 8)
    keep = weights > 0.0
    return flat[keep], weights[keep], rows[keep]


def assign_correspondences(
    lattice: Lattice,
    p0: np.ndarray,
    p1: np.ndarray,
    splat: str = "nearest",
) -> tuple[np.ndarray, np.ndarray]:
    """Fix lattice nodes to the displacements p1 - p0, placed at p0.

    ``nearest``: each pair fixes its nearest node; several pairs on one node are averaged.
    ``trilinear``: each pair reaches the 8 corners of its cell with the trilinear weights;
    a node's value is the weight-averaged displacement of the pairs reaching it (corners
    with weight zero, e.g. for a pair exactly on a node, are not fixed by that pair).
    Returns (fixed_mask (nx, ny, nz) bool, fixed_values (nx, ny, nz, 3), zero where free).
    """
    if splat not in SPLAT_MODES:
        raise ValueError(f"splat mode {splat!r} is not allowed; allowed: {', '.join(SPLAT_MODES)}")
    p0, p1 = check_correspondences(p0, p1)
    inside = lattice.contains(p0)
    if not inside.all():
        outside = np.flatnonzero(~inside)
        raise ValueError(
            f"{len(outside)} of {len(p0)} correspondence point(s) lie outside the lattice box "
            f"{lattice.describe_box()} (pair index(es) {_preview(outside)}); enlarge method_a.lattice_padding "
            "or check the correspondences"
        )
    displacement = p1 - p0
    if splat == "nearest":
        u = lattice.lattice_coordinates(p0)
        flat = np.ravel_multi_index(tuple(np.rint(u).astype(np.int64).T), lattice.shape)
        weights = np.ones(len(p0))
    else:
        flat, weights, rows = corner_weights(lattice, p0)
        displacement = displacement[rows]
    total_weight = np.bincount(flat, weights=weights, minlength=lattice.n_nodes)
    fixed = total_weight > 0.0
    values = np.zeros((lattice.n_nodes, 3))
    for axis in range(3):
        sums = np.bincount(flat, weights=weights * displacement[:, axis], minlength=lattice.n_nodes)
        values[fixed, axis] = sums[fixed] / total_weight[fixed]
    return fixed.reshape(lattice.shape), values.reshape(lattice.shape + (3,))


# ------------------------------------------------------------------------ evaluation
@njit(cache=True)
def _axis_coordinate(position, origin, spacing, size):
    """(cell, fraction in it, derivative factor, clamped) along one axis; clamped points are
    moved onto the lattice face and see a constant field outwards (derivative factor 0)."""
    u = (position - origin) / spacing
    slope = 1.0 / spacing
    outside = False
    if u < 0.0:
        u, slope, outside = 0.0, 0.0, True
    elif u > size - 1.0:
        u, slope, outside = size - 1.0, 0.0, True
    cell = min(int(np.floor(u)), size - 2)
    return cell, u - cell, slope, outside


@njit(cache=True, parallel=True)
def _sample_trilinear(field, origin, spacing, points, displacement, jacobian, clamped):
    for p in prange(points.shape[0]):
        i0, tx, sx, out_x = _axis_coordinate(points[p, 0], origin[0], spacing, field.shape[0])
        j0, ty, sy, out_y = _axis_coordinate(points[p, 1], origin[1], spacing, field.shape[1])
        k0, tz, sz, out_z = _axis_coordinate(points[p, 2], origin[2], spacing, field.shape[2])
        clamped[p] = out_x or out_y or out_z
        for c in range(3):
            displacement[p, c] = 0.0
            for a in range(3):
                jacobian[p, c, a] = 0.0
        for corner in range(8):
            ox, oy, oz = corner & 1, (corner >> 1) & 1, (corner >> 2) & 1
            wx = tx if ox else 1.0 - tx
            wy = ty if oy else 1.0 - ty
            wz = tz if oz else 1.0 - tz
            weight = wx * wy * wz
            # derivatives of the corner weight along x, y, z
            dx = (1.0 if ox else -1.0) * sx * wy * wz
            dy = (1.0 if oy else -1.0) * sy * wx * wz
            dz = (1.0 if oz else -1.0) * sz * wx * wy
            for c in range(3):
                value = field[i0 + ox, j0 + oy, k0 + oz, c]
                displacement[p, c] += weight * value
                jacobian[p, c, 0] += dx * value
                jacobian[p, c, 1] += dy * value
                jacobian[p, c, 2] += dz * value


@njit(cache=True, parallel=True)
def _move_particles(positions, velocities, displacement, gradient, new_positions, new_velocities, volume_change):
    """x + d, u + grad(d) u and det(I + grad d) - 1, the last expanded (trace + principal
    minors + det) so small deformations keep their relative accuracy."""
    for p in prange(positions.shape[0]):
        for c in range(3):
            new_positions[p, c] = positions[p, c] + displacement[p, c]
            mapped = 0.0
            for a in range(3):
                mapped += gradient[p, c, a] * velocities[p, a]
            new_velocities[p, c] = velocities[p, c] + mapped
        g = gradient[p]
        trace = g[0, 0] + g[1, 1] + g[2, 2]
        minors = (g[0, 0] * g[1, 1] - g[0, 1] * g[1, 0]) + (g[0, 0] * g[2, 2] - g[0, 2] * g[2, 0]) \
            + (g[1, 1] * g[2, 2] - g[1, 2] * g[2, 1])
        determinant = g[0, 0] * (g[1, 1] * g[2, 2] - g[1, 2] * g[2, 1]) \
            - g[0, 1] * (g[1, 0] * g[2, 2] - g[1, 2] * g[2, 0]) \
            + g[0, 2] * (g[1, 0] * g[2, 1] - g[1, 1] * g[2, 0])
        volume_change[p] = trace + minors + determinant


def interpolate(field: np.ndarray, lattice: Lattice, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Trilinear displacement (N, 3), its gradient (N, 3, 3) [component, axis] and a clamped mask.

    A point outside the lattice is evaluated at its nearest point of the lattice box (the
    field extends constantly outwards, so the gradient along a clamped axis is zero).
    """
    field = np.ascontiguousarray(field, dtype=np.float64)
    if field.shape != lattice.shape + (3,):
        raise ValueError(f"field shape {field.shape} does not match the lattice {lattice.shape + (3,)}")
    points = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
    displacement = np.empty((len(points), 3))
    jacobian = np.empty((len(points), 3, 3))
    clamped = np.empty(len(points), dtype=np.bool_)
    _sample_trilinear(field, lattice.origin, float(lattice.spacing), points, displacement, jacobian, clamped)
    return displacement, jacobian, clamped


@dataclass(frozen=True)
class DeformedParticles:
    positions: np.ndarray  # (N, 3)
    velocities: np.ndarray  # (N, 3)
    volume_change: np.ndarray  # (N,) det(I + grad v) - 1
    clamped: np.ndarray  # (N,) bool: evaluated at the nearest point of the lattice box


def deform_frame(field: np.ndarray, lattice: Lattice, positions: np.ndarray, velocities: np.ndarray) -> DeformedParticles:
    """Move particles by the field and map velocities by its Jacobian (I + grad v).

    Written as x + v(x) and u + grad(v) u so that a zero field returns the inputs bit for bit.
    """
    positions = np.asarray(positions, dtype=np.float64)
    velocities = np.asarray(velocities, dtype=np.float64)
    if positions.shape != velocities.shape or positions.ndim != 2 or positions.shape[1:] != (3,):
        raise ValueError(f"positions {positions.shape} and velocities {velocities.shape} must both be (N, 3)")
    displacement, gradient, clamped = interpolate(field, lattice, positions)
    new_positions = np.empty_like(displacement)
    new_velocities = np.empty_like(displacement)
    volume_change = np.empty(len(displacement))
    _move_particles(np.ascontiguousarray(positions), np.ascontiguousarray(velocities), displacement, gradient,
                    new_positions, new_velocities, volume_change)
    return DeformedParticles(new_positions, new_velocities, volume_change, clamped)


class StreamingSummary:
    """``summarize`` of values arriving frame by frame, in memory independent of the frame count.

    The sample size ``total`` is known up front (the frame sizes are in the file), so the 1st
    and 99th percentiles need only the ``1% + 2`` smallest and largest values: those are kept
    (``np.partition`` after each frame) and the percentiles are interpolated exactly as
    ``np.percentile`` does over the whole sample. Mean and variance are merged per frame
    (Chan et al.'s pairwise update), so the memory is 2% of one value per particle-frame
    instead of all of them.
    """

    def __init__(self, total: int):
        self.total = int(total)
        self.count = 0
        self.mean = 0.0
        self.m2 = 0.0  # sum of squared deviations from the mean
        # ranks np.percentile interpolates between, for p1 (from below) and p99 (from above)
        self._keep = min(self.total, int(np.floor(0.01 * max(self.total - 1, 0))) + 2)
        self._low = np.empty(0)
        self._high = np.empty(0)

    def add(self, values: np.ndarray) -> None:
        values = np.asarray(values, dtype=np.float64).ravel()
        if values.size == 0:
            return
        if self.count + values.size > self.total:
            raise ValueError(f"more values ({self.count + values.size}) than the announced total {self.total}")
        count, mean = values.size, float(values.mean())
        delta = mean - self.mean
        merged = self.count + count
        self.m2 += float(((values - mean) ** 2).sum()) + delta * delta * self.count * count / merged
        self.mean += delta * count / merged
        self.count = merged
        keep = self._keep
        low, high = np.concatenate([self._low, values]), np.concatenate([self._high, values])
        self._low = np.partition(low, keep - 1)[:keep] if len(low) > keep else low
        self._high = np.partition(high, len(high) - keep)[-keep:] if len(high) > keep else high

    def _percentile(self, q: float) -> float:
        position = q / 100.0 * (self.count - 1)
        lower = int(np.floor(position))
        if q < 50:
            ordered = np.sort(self._low)
            below, above = ordered[lower], ordered[min(lower + 1, len(ordered) - 1)]
        else:
            ordered = np.sort(self._high)
            offset = self.count - len(ordered)
            below, above = ordered[lower - offset], ordered[min(lower + 1 - offset, len(ordered) - 1)]
        return float(below + (above - below) * (position - lower))

    def result(self) -> dict[str, float | None]:
        if self.count == 0:
            return summarize(np.empty(0))
        if self.count != self.total:
            raise ValueError(f"{self.count} values summarised but {self.total} were announced")
        return {
            "mean": float(self.mean),
            "std": float(np.sqrt(max(self.m2, 0.0) / self.count)),
            "p1": self._percentile(1.0),
            "p99": self._percentile(99.0),
            "min": float(self._low.min()),
            "max": float(self._high.max()),
        }


def summarize(values: np.ndarray) -> dict[str, float | None]:
    """mean, std, p1, p99, min, max of a sample (all None, JSON null, for an empty one)."""
    values = np.asarray(values, dtype=np.float64)
    if values.size == 0:
        return {key: None for key in ("mean", "std", "p1", "p99", "min", "max")}
    p1, p99 = np.percentile(values, [1, 99])
    return {
        "mean": float(values.mean()),
        "std": float(values.std()),
        "p1": float(p1),
        "p99": float(p99),
        "min": float(values.min()),
        "max": float(values.max()),
    }
