"""Divergence-free SPH (Bender & Koschier, SCA 2015 / TVCG 2017): the two Jacobi solves.

Densities are relative (rho / rho_0). With fluid particle volume V, Akinci boundary volumes
Psi_b and grad W_ij = grad_i W(x_i - x_j):

- factor alpha_i = 1 / ( |sum_j V grad W_ij + sum_b Psi_b grad W_ib|^2 + sum_j |V grad W_ij|^2 )
- density change  D_i = sum_j V (v_i - v_j) . grad W_ij + v_i . sum_b Psi_b grad W_ib (static boundary)
- pressure step   v_i -= dt ( sum_j (kappa_i + kappa_j) V grad W_ij + kappa_i sum_b Psi_b grad W_ib )

Constant-density solve: kappa_i = max(rho_i + dt D_i - 1, 0) alpha_i / dt^2 until the mean
compression error is below the tolerance. Divergence-free solve: kappa_i = max(D_i, 0)
alpha_i / dt (zero for particles with too few neighbours) until dt * mean(max(D_i, 0)) is
below its tolerance. Positions do not move during either solve, so the products V grad W_ij
are computed once per step and stored per neighbour pair, and the boundary enters every
iteration only through the per-particle vector sum_b Psi_b grad W_ib.

Every per-particle sum runs over a fixed neighbour order and every reduction is serial, so
results do not depend on the thread count.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from riverstudy.sph.kernels import cubic_kernel, cubic_kernel_derivative

DENSITY = 0
DIVERGENCE = 1
WARM_START_LIMIT_DENSITY = 0.00025  # largest kappa dt^2 [m^2] reused by a warm start (SPlisHSPlasH)
WARM_START_LIMIT_DIVERGENCE = 0.5  # largest kappa dt [m^2/s] reused by a warm start (SPlisHSPlasH)
FACTOR_EPSILON = 1e-5  # denominators below this (isolated particles) get alpha = 0, as in SPlisHSPlasH


@njit(cache=True, parallel=True, fastmath=True)
def density_factor_and_gradients(positions, fluid_offsets, fluid_indices, boundary_positions, boundary_offsets,
                                 boundary_indices, boundary_volumes, fluid_volume, support_radius,
                                 density, pair_gradients, boundary_gradient, alpha):
    """One pass over each particle's neighbours: rho_i / rho_0 (density (N,), the sum of
    ``riverstudy.sph.density.relative_density`` in its order), V grad W_ij per pair
    (pair_gradients (P, 3)), sum_b Psi_b grad W_ib (N, 3) and alpha (N,).

    Fused because both need each pair's distance: one square root and one load of the
    neighbour's position per pair instead of two.
    """
    self_term = fluid_volume * cubic_kernel(0.0, support_radius)
    tiny = 1e-12 * support_radius  # below this the gradient is zero, as in cubic_kernel_gradient
    for i in prange(positions.shape[0]):
        xi = positions[i, 0]
        yi = positions[i, 1]
        zi = positions[i, 2]
        total = 0.0
        gx = 0.0
        gy = 0.0
        gz = 0.0
        squares = 0.0
        for k in range(fluid_offsets[i], fluid_offsets[i + 1]):
            j = fluid_indices[k]
            rx = xi - positions[j, 0]
            ry = yi - positions[j, 1]
            rz = zi - positions[j, 2]
            distance = np.sqrt(rx * rx + ry * ry + rz * rz)
            total += cubic_kernel(distance, support_radius)
            if distance > tiny and distance < support_radius:
                scale = fluid_volume * cubic_kernel_derivative(distance, support_radius) / distance
            else:
                scale = 0.0
            wx = scale * rx
            wy = scale * ry
            wz = scale * rz
            pair_gradients[k, 0] = wx
            pair_gradients[k, 1] = wy
            pair_gradients[k, 2] = wz
            gx += wx
            gy += wy
            gz += wz
            squares += wx * wx + wy * wy + wz * wz
        boundary = 0.0
        bx = 0.0
        by = 0.0
        bz = 0.0
        for k in range(boundary_offsets[i], boundary_offsets[i + 1]):
            b = boundary_indices[k]
            rx = xi - boundary_positions[b, 0]
            ry = yi - boundary_positions[b, 1]
            rz = zi - boundary_positions[b, 2]
            distance = np.sqrt(rx * rx + ry * ry + rz * rz)
            volume = boundary_volumes[b]
            boundary += volume * cubic_kernel(distance, support_radius)
            if distance > tiny and distance < support_radius:
                scale = volume * cubic_kernel_derivative(distance, support_radius) / distance
                bx += scale * rx
                by += scale * ry
                bz += scale * rz
        density[i] = self_term + fluid_volume * total + boundary
        boundary_gradient[i, 0] = bx
        boundary_gradient[i, 1] = by
        boundary_gradient[i, 2] = bz
        gx += bx
        gy += by
        gz += bz
        denominator = gx * gx + gy * gy + gz * gz + squares
        alpha[i] = 1.0 / denominator if denominator > FACTOR_EPSILON else 0.0


@njit(cache=True, parallel=True, fastmath=True)
def solver_error(velocities, density, alpha, pair_gradients, boundary_gradient, fluid_offsets, fluid_indices,
                 neighbour_counts, min_neighbours, dt, mode, kappa):
    """Per-particle error of the current velocities, and the next Jacobi kappa; returns (mean, max).

    mode DENSITY: residual s = rho_i + dt D_i - 1; mode DIVERGENCE: s = dt D_i (0 below
    ``min_neighbours``: free-surface particles), so kappa = s alpha / dt^2 = D_i alpha / dt and
    both solves share one kernel. Error and kappa use max(s, 0): stiffness only ever grows
    within a solve, which keeps the Jacobi iteration monotone (letting it fall back diverges).
    """
    n = velocities.shape[0]
    error = np.empty(n)
    inv_dt2 = 1.0 / (dt * dt)
    for i in prange(n):
        vx = velocities[i, 0]
        vy = velocities[i, 1]
        vz = velocities[i, 2]
        change = vx * boundary_gradient[i, 0] + vy * boundary_gradient[i, 1] + vz * boundary_gradient[i, 2]
        for k in range(fluid_offsets[i], fluid_offsets[i + 1]):
            j = fluid_indices[k]
            change += ((vx - velocities[j, 0]) * pair_gradients[k, 0] + (vy - velocities[j, 1]) * pair_gradients[k, 1]
                       + (vz - velocities[j, 2]) * pair_gradients[k, 2])
        if mode == DENSITY:
            residual = density[i] + dt * change - 1.0
        else:
            residual = dt * change if neighbour_counts[i] >= min_neighbours else 0.0
        error[i] = max(residual, 0.0)
        kappa[i] = error[i] * alpha[i] * inv_dt2
    total = 0.0
    largest = 0.0
    for i in range(n):  # serial: the same sum for every thread count
        total += error[i]
        largest = max(largest, error[i])
    return (total / n if n else 0.0), largest


@njit(cache=True, parallel=True, fastmath=True)
def apply_pressure(velocities, kappa, kappa_total, pair_gradients, boundary_gradient, fluid_offsets,
                   fluid_indices, dt):
    """v_i -= dt (sum_j (kappa_i + kappa_j) V grad W_ij + kappa_i sum_b Psi_b grad W_ib); kappa_total += kappa."""
    for i in prange(velocities.shape[0]):
        ki = kappa[i]
        ax = ki * boundary_gradient[i, 0]
        ay = ki * boundary_gradient[i, 1]
        az = ki * boundary_gradient[i, 2]
        for k in range(fluid_offsets[i], fluid_offsets[i + 1]):
            s = ki + kappa[fluid_indices[k]]
            ax += s * pair_gradients[k, 0]
            ay += s * pair_gradients[k, 1]
            az += s * pair_gradients[k, 2]
        velocities[i, 0] -= dt * ax
        velocities[i, 1] -= dt * ay
        velocities[i, 2] -= dt * az
        kappa_total[i] += ki


@njit(cache=True, parallel=True, fastmath=True)
def non_pressure_velocities(positions, velocities, density, fluid_offsets, fluid_indices, fluid_volume,
                            support_radius, viscosity, gravity, dt):
    """v* = v + dt g + XSPH smoothing viscosity * sum_j (V / rho_j) (v_j - v_i) W_ij (a new array)."""
    n = velocities.shape[0]
    out = np.empty_like(velocities)
    for i in prange(n):
        sx = 0.0
        sy = 0.0
        sz = 0.0
        if viscosity > 0.0:
            for k in range(fluid_offsets[i], fluid_offsets[i + 1]):
                j = fluid_indices[k]
                dx = positions[i, 0] - positions[j, 0]
                dy = positions[i, 1] - positions[j, 1]
                dz = positions[i, 2] - positions[j, 2]
                w = fluid_volume / density[j] * cubic_kernel(np.sqrt(dx * dx + dy * dy + dz * dz), support_radius)
                sx += w * (velocities[j, 0] - velocities[i, 0])
                sy += w * (velocities[j, 1] - velocities[i, 1])
                sz += w * (velocities[j, 2] - velocities[i, 2])
        out[i, 0] = velocities[i, 0] + dt * gravity[0] + viscosity * sx
        out[i, 1] = velocities[i, 1] + dt * gravity[1] + viscosity * sy
        out[i, 2] = velocities[i, 2] + dt * gravity[2] + viscosity * sz
    return out


@njit(cache=True, parallel=True, fastmath=True)
def advect(positions, velocities, dt):
    """x += dt v in place; returns the largest speed (NaN if any velocity is not finite)."""
    n = positions.shape[0]
    speed = np.empty(n)
    for i in prange(n):
        vx = velocities[i, 0]
        vy = velocities[i, 1]
        vz = velocities[i, 2]
        positions[i, 0] += dt * vx
        positions[i, 1] += dt * vy
        positions[i, 2] += dt * vz
        speed[i] = np.sqrt(vx * vx + vy * vy + vz * vz)
    largest = 0.0
    for i in range(n):
        s = speed[i]
        if not np.isfinite(s):
            return np.nan
        largest = max(largest, s)
    return largest


@dataclass
class SolveResult:
    iterations: int
    error: float  # mean error after the last iteration (relative density / per-step divergence)
    max_error: float
    converged: bool


def jacobi_solve(mode: int, velocities, density, alpha, pair_gradients, boundary_gradient, fluid_offsets,
                 fluid_indices, neighbour_counts, min_neighbours: int, dt: float, tolerance: float,
                 min_iterations: int, max_iterations: int, kappa_total, warm_start: float,
                 warm_start_compressed_only: bool = True) -> SolveResult:
    """One DFSPH solve (constant density or divergence-free) on ``velocities`` in place.

    ``kappa_total`` carries the summed stiffness between steps, stored time-step free
    (kappa dt^2 for the density solve, kappa dt for the divergence solve, as in SPlisHSPlasH);
    on entry it holds the previous step's value, a ``warm_start`` fraction of which is the
    first Jacobi iterate where the particle is still compressed (everywhere without
    ``warm_start_compressed_only``, the experiment of benchmarks/tank_noise.py); on exit it holds this
    step's total. Iterations count pressure applications (one neighbour pass each for the
    pressure update and the error).
    """
    n = velocities.shape[0]
    kappa = np.empty(n)
    store = dt * dt if mode == DENSITY else dt
    previous = kappa_total / store
    kappa_total[:] = 0.0
    error, largest = solver_error(velocities, density, alpha, pair_gradients, boundary_gradient,
                                  fluid_offsets, fluid_indices, neighbour_counts, min_neighbours, dt, mode, kappa)
    if warm_start > 0.0:
        # Stiffness never falls within a solve, so a warm start left over from a violent
        # step would stay applied: cap it as SPlisHSPlasH does (its limits, in its units).
        limit = WARM_START_LIMIT_DENSITY / (dt * dt) if mode == DENSITY else WARM_START_LIMIT_DIVERGENCE / dt
        start = warm_start * np.minimum(previous, limit)
        kappa = np.where(kappa > 0.0, start, 0.0) if warm_start_compressed_only else start
    iterations = 0
    while (error > tolerance or iterations < min_iterations) and iterations < max_iterations:
        apply_pressure(velocities, kappa, kappa_total, pair_gradients, boundary_gradient, fluid_offsets,
                       fluid_indices, dt)
        error, largest = solver_error(velocities, density, alpha, pair_gradients, boundary_gradient,
                                      fluid_offsets, fluid_indices, neighbour_counts, min_neighbours, dt, mode,
                                      kappa)
        iterations += 1
    kappa_total *= store
    return SolveResult(iterations, float(error), float(largest), bool(error <= tolerance))
