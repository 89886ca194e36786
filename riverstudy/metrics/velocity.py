"""Motion of the water: velocity field on the metrics' voxel grid, kinetic energy, flow profile.

Rendered water is judged by its motion (motion blur, whitewater and foam are driven by
velocities), which the shape metrics do not see. The velocity field is the particles' velocities
averaged per voxel with the same volume-deposit stencil as the occupancy (``shape.
volume_and_momentum``), so it is resolution independent like the volume fraction: a voxel's
velocity is its volume-weighted momentum over its volume fraction, defined where the voxel is
occupied (fraction >= ``metrics.occupancy_threshold``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from riverstudy.metrics.shape import particle_volume


def cell_velocity(fraction: np.ndarray, momentum: np.ndarray, threshold: float) -> tuple[np.ndarray, np.ndarray]:
    """(occupied mask (nx, ny, nz), mean velocity (nx, ny, nz, 3), NaN outside the occupied voxels)."""
    occupied = fraction >= threshold
    velocity = np.full(momentum.shape, np.nan)
    velocity[occupied] = momentum[occupied] / fraction[occupied][:, None]
    return occupied, velocity


@dataclass(frozen=True)
class VelocityFieldError:
    relative_l2: float  # sqrt(sum |u_c - u_t|^2 / sum |u_t|^2) over the voxels both occupy
    cells_mismatch: float  # share of the voxels either occupies that only one does (= 1 - IoU)


def velocity_field_error(occupied: np.ndarray, velocity: np.ndarray, truth_occupied: np.ndarray,
                         truth_velocity: np.ndarray) -> VelocityFieldError:
    """Relative L2 error of a cell velocity field against the truth's on the cells both occupy,
    and the share of occupied cells the comparison cannot see (occupied by one set only).

    NaN where no cell is shared (relative L2) or none occupied (mismatch); a truth at rest
    everywhere it is shared gives inf unless the candidate is at rest too (then 0).
    """
    if occupied.shape != truth_occupied.shape or velocity.shape != truth_velocity.shape:
        raise ValueError(f"velocity fields differ in shape: {velocity.shape} vs {truth_velocity.shape}")
    shared, mismatch = _shared_cells(occupied, truth_occupied)
    if not shared.any():
        return VelocityFieldError(float("nan"), mismatch)
    return VelocityFieldError(_relative_l2(velocity[shared], truth_velocity[shared]), mismatch)


def deposit_velocity_error(occupied: np.ndarray, fraction: np.ndarray, momentum: np.ndarray,
                           truth_occupied: np.ndarray, truth_fraction: np.ndarray,
                           truth_momentum: np.ndarray) -> VelocityFieldError:
    """``velocity_field_error`` of the ``cell_velocity`` fields of two deposits (``occupied``: their
    volume fractions at or above the threshold), the velocities divided out on the shared cells
    only: the same values without building either whole velocity field."""
    if fraction.shape != truth_fraction.shape or momentum.shape != truth_momentum.shape:
        raise ValueError(f"deposits differ in shape: {momentum.shape} vs {truth_momentum.shape}")
    shared, mismatch = _shared_cells(occupied, truth_occupied)
    if not shared.any():
        return VelocityFieldError(float("nan"), mismatch)
    return VelocityFieldError(_relative_l2(momentum[shared] / fraction[shared][:, None],
                                           truth_momentum[shared] / truth_fraction[shared][:, None]), mismatch)


def _shared_cells(occupied: np.ndarray, truth_occupied: np.ndarray) -> tuple[np.ndarray, float]:
    """The cells both occupy, and the share of the cells either occupies that only one does."""
    shared = occupied & truth_occupied
    union = np.count_nonzero(occupied | truth_occupied)
    return shared, float((union - np.count_nonzero(shared)) / union if union else float("nan"))


def _relative_l2(velocity: np.ndarray, truth_velocity: np.ndarray) -> float:
    difference = float(np.sum((velocity - truth_velocity) ** 2))
    reference = float(np.sum(truth_velocity ** 2))
    if reference == 0.0:
        return 0.0 if difference == 0.0 else float("inf")
    return float(np.sqrt(difference / reference))


def kinetic_energy(velocities: np.ndarray, particle_radius: float, rest_density: float) -> float:
    """Total kinetic energy 1/2 m sum |v|^2 [J], each particle of mass rho0 (2r)^3 (its rest volume), so
    sets of different resolution holding the same water and motion have the same energy."""
    velocities = np.asarray(velocities, dtype=np.float64)
    mass = rest_density * particle_volume(particle_radius)
    return float(0.5 * mass * np.sum(velocities * velocities))


def energy_ratio(candidate: float, truth: float) -> float:
    """Candidate / truth kinetic energy; NaN for a truth at rest."""
    return float(candidate / truth) if truth > 0 else float("nan")


def flow_velocity(velocities: np.ndarray, tangent: np.ndarray) -> np.ndarray:
    """Velocity component along the horizontal channel tangent (N, 2) at each particle: downstream speed."""
    velocities = np.asarray(velocities, dtype=np.float64)
    return velocities[:, 0] * tangent[:, 0] + velocities[:, 1] * tangent[:, 1]


def binned_mean(s: np.ndarray, values: np.ndarray, s_edges: np.ndarray, min_particles: int) -> np.ndarray:
    """Mean of ``values`` per s-bin; NaN where a bin holds fewer than ``min_particles`` particles."""
    bins = len(s_edges) - 1
    index = np.searchsorted(s_edges, s, side="right") - 1
    inside = (index >= 0) & (index < bins)
    count = np.bincount(index[inside], minlength=bins)
    total = np.bincount(index[inside], weights=np.asarray(values, dtype=np.float64)[inside], minlength=bins)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(count >= max(min_particles, 1), total / count, np.nan)
