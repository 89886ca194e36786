"""Cubic spline SPH kernel W and its gradient (SPlisHSPlasH's ``CubicKernel``), support radius 4 r.

Conventions (``docs/conventions.md``): particle radius r, spacing 2 r, support radius h = 4 r.
They are defined here, once, for every package (``spacing_of``, ``support_radius_of``,
``fluid_volume_of``). A fluid particle's volume is ``FLUID_VOLUME_FACTOR * (2 r)^3`` with the
factor 1 of SPlisHSPlasH 2.x: on a cubic lattice of spacing 2 r the kernel sum is 1 / (2 r)^3,
so water sampled on that lattice starts at rest density, and results compare one to one with
SPlisHSPlasH.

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

SPACING_PER_RADIUS = 2.0  # nominal particle spacing / particle radius: the length unit "spacing"
SUPPORT_PER_RADIUS = 4.0  # support radius / particle radius
FLUID_VOLUME_FACTOR = 1.0  # fluid particle volume / (2 r)^3 (SPlisHSPlasH 2.x; some older versions use 0.8)


def spacing_of(particle_radius: float) -> float:
    """The nominal particle spacing 2 r (SPlisHSPlasH's fluid sampling; lengths "in spacings" use it)."""
    return SPACING_PER_RADIUS * float(particle_radius)


def support_radius_of(particle_radius: float) -> float:
    return SUPPORT_PER_RADIUS * float(particle_radius)


def fluid_volume_of(particle_radius: float) -> float:
    """Volume V of one fluid particle; its mass is V times the rest density."""
    return FLUID_VOLUME_FACTOR * spacing_of(particle_radius) ** 3


# Both pieces of the spline in one branch-free form, W = k (2 a^3 - 8 b^3) with
# a = max(1 - q, 0), b = max(1/2 - q, 0): on q <= 1/2 it expands to k (6 q^2 (q - 1) + 1).
# Neighbour distances fall on either side of q = 1/2 at random, so the two-branch form
# mispredicts about every other pair; this one made the density sums about 2x faster.
@njit(cache=True, fastmath=True, inline="always")
def cubic_kernel(distance, support_radius):
    q = distance / support_radius
    k = 8.0 / (math.pi * support_radius * support_radius * support_radius)
    a = max(1.0 - q, 0.0)
    b = max(0.5 - q, 0.0)
    return k * (2.0 * a * a * a - 8.0 * b * b * b)


@njit(cache=True, fastmath=True, inline="always")
def cubic_kernel_derivative(distance, support_radius):
    # d/dr of the form above: (6 k / h) (4 b^2 - a^2) = l q (3 q - 2) on q <= 1/2, -l (1 - q)^2 beyond.
    q = distance / support_radius
    l = 48.0 / (math.pi * support_radius * support_radius * support_radius * support_radius)
    a = max(1.0 - q, 0.0)
    b = max(0.5 - q, 0.0)
    return l * (4.0 * b * b - a * a)


@njit(cache=True, fastmath=True, inline="always")
def cubic_kernel_gradient(rx, ry, rz, support_radius):
    distance = math.sqrt(rx * rx + ry * ry + rz * rz)
    if distance <= 1e-12 * support_radius or distance >= support_radius:
        return 0.0, 0.0, 0.0
    scale = cubic_kernel_derivative(distance, support_radius) / distance
    return scale * rx, scale * ry, scale * rz
