"""Cubic spline SPH kernel W and its gradient (SPlisHSPlasH's ``CubicKernel``), support radius 4 r.

Conventions (design.md): particle radius r, spacing 2 r, support radius h = 4 r. A fluid
particle's volume is ``FLUID_VOLUME_FACTOR * (2 r)^3`` with the factor 1 of SPlisHSPlasH 2.x:
on a cubic lattice of spacing 2 r the kernel sum is 1 / (2 r)^3, so water sampled on that
lattice starts at rest density, and results compare one to one with SPlisHSPlasH.

All functions are Numba ``njit`` scalars usable inside other kernels:

- ``cubic_kernel(distance, support_radius) -> W``  [1/m^3]
- ``cubic_kernel_derivative(distance, support_radius) -> dW/dr``  [1/m^4], <= 0
- ``cubic_kernel_gradient(rx, ry, rz, support_radius) -> (gx, gy, gz)``: grad_i W(x_i - x_j)
  for r = x_i - x_j; it points from i towards j (W decreases with distance), is odd in r
  and is zero at r = 0 and beyond the support.
"""

from __future__ import annotations

import math

from numba import njit

SUPPORT_PER_RADIUS = 4.0  # support radius / particle radius
FLUID_VOLUME_FACTOR = 1.0  # fluid particle volume / (2 r)^3 (SPlisHSPlasH 2.x; some older versions use 0.8)


def support_radius_of(particle_radius: float) -> float:
    return SUPPORT_PER_RADIUS * float(particle_radius)


def fluid_volume_of(particle_radius: float) -> float:
    """Volume V of one fluid particle; its mass is V times the rest density."""
    return FLUID_VOLUME_FACTOR * (2.0 * float(particle_radius)) ** 3


@njit(cache=True, fastmath=True)
def cubic_kernel(distance, support_radius):
    q = distance / support_radius
    k = 8.0 / (math.pi * support_radius * support_radius * support_radius)
    if q <= 0.5:
        return k * (6.0 * q * q * (q - 1.0) + 1.0)
    if q <= 1.0:
        f = 1.0 - q
        return 2.0 * k * f * f * f
    return 0.0


@njit(cache=True, fastmath=True)
def cubic_kernel_derivative(distance, support_radius):
    q = distance / support_radius
    l = 48.0 / (math.pi * support_radius * support_radius * support_radius * support_radius)
    if q <= 0.5:
        return l * q * (3.0 * q - 2.0)
    if q <= 1.0:
        f = 1.0 - q
        return -l * f * f
    return 0.0


@njit(cache=True, fastmath=True)
def cubic_kernel_gradient(rx, ry, rz, support_radius):
    distance = math.sqrt(rx * rx + ry * ry + rz * rz)
    if distance <= 1e-12 * support_radius or distance >= support_radius:
        return 0.0, 0.0, 0.0
    scale = cubic_kernel_derivative(distance, support_radius) / distance
    return scale * rx, scale * ry, scale * rz
