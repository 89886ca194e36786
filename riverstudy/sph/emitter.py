"""Inflow and outflow: a layer emitter on a cross-section, and removal at outlet and domain edges.

The emitter holds a lattice of points (spacing 2 r) on a rectangle spanned by its lateral
axis and the vertical, kept only where the rectangle lies above the terrain. It emits a
particle, moving at the inflow speed along the tangent, from every lattice point that the
water in front (the previous layer) has left by almost a spacing, so emitted water never
overlaps the water ahead of it, however the flow in front backs up. Each emitted particle gets a seeded random
offset (``jitter`` spacings at most per axis): two runs that differ only by the seed are
two equally valid simulations.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

EMIT_GAP = 0.9  # spacings from any particle a lattice point needs to emit
# Only particles within this many spacings of the emitter plane (along the tangent) can be
# within EMIT_GAP of a candidate (candidates lie within ``jitter`` <= 0.5 spacings of it).
NEAR_BAND = 2.0
KEEP = 0
OUTLET = 1
ESCAPED = 2


class LayerEmitter:
    def __init__(self, center, tangent, lateral, width: float, height: float, spacing: float, speed: float,
                 jitter: float, seed: int, surface_height=None, clearance: float | None = None):
        self.center = np.asarray(center, dtype=np.float64)
        self.tangent = np.asarray(tangent, dtype=np.float64) / np.linalg.norm(tangent)
        self.lateral = np.asarray(lateral, dtype=np.float64) / np.linalg.norm(lateral)
        self.up = np.cross(self.tangent, self.lateral)
        self.up /= np.linalg.norm(self.up)
        self.spacing = float(spacing)
        self.speed = float(speed)
        self.jitter = float(jitter)
        self.rng = np.random.default_rng(seed)
        columns = max(int(np.floor(width / spacing + 1e-9)), 1)
        rows = max(int(np.floor(height / spacing + 1e-9)), 1)
        n = (np.arange(columns) - 0.5 * (columns - 1)) * spacing
        clearance = spacing if clearance is None else float(clearance)
        z = clearance + np.arange(rows) * spacing
        nn, zz = np.meshgrid(n, z)
        template = self.center + nn.reshape(-1, 1) * self.lateral + zz.reshape(-1, 1) * self.up
        if surface_height is not None:
            # Only the part of the cross-section above the terrain emits, ``clearance`` above
            # it: water closer to boundary samples starts compressed and is pushed off hard.
            ground = surface_height(template[:, 0], template[:, 1])
            template = template[template[:, 2] - ground >= clearance * (1.0 - 1e-6)]
        if len(template) == 0:
            raise ValueError(
                f"emitter cross-section (width {width} m, height {height} m) lies entirely below the terrain; "
                "raise terrain.emitter.height or width_fraction"
            )
        self.template = template

    @property
    def layer_size(self) -> int:
        return len(self.template)

    @property
    def flow_rate(self) -> float:
        """Nominal volume flux [m^3/s] of layers of lattice volume spacing^3."""
        return self.layer_size * self.spacing**2 * self.speed

    def emit(self, positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """New particles (K', 3) and their velocities for the lattice points with room to emit.

        A point emits when no particle is closer than ``EMIT_GAP`` spacings, so a layer follows
        the previous one as soon as that has moved on and points blocked by backed-up water
        wait; each candidate gets a fresh seeded jitter every call.
        """
        offsets = self.rng.uniform(-self.jitter, self.jitter, self.template.shape) * self.spacing
        candidates = self.template + offsets
        if len(positions):
            candidates = candidates[room_to_emit(candidates, np.ascontiguousarray(positions, dtype=np.float64),
                                                 self.center, self.tangent, NEAR_BAND * self.spacing,
                                                 EMIT_GAP * self.spacing)]
        velocities = np.tile(self.speed * self.tangent, (len(candidates), 1))
        return candidates, velocities


@njit(cache=True)
def room_to_emit(candidates, positions, center, tangent, band, gap):
    """Mask (K,) of the candidates with no particle closer than ``gap``; only particles within
    ``band`` of the emitter plane (along ``tangent``) are tested.

    Every step asks this, and most steps most candidates are blocked by the layer in front:
    the test of a candidate stops at its first particle that is too close (the dense
    candidate x particle distance table it replaces took 9 % of a river run).
    """
    n = positions.shape[0]
    near = np.empty(n, dtype=np.int64)
    count = 0
    for i in range(n):
        along = ((positions[i, 0] - center[0]) * tangent[0] + (positions[i, 1] - center[1]) * tangent[1]
                 + (positions[i, 2] - center[2]) * tangent[2])
        if abs(along) < band:
            near[count] = i
            count += 1
    gap2 = gap * gap
    free = np.ones(candidates.shape[0], dtype=np.bool_)
    for c in range(candidates.shape[0]):
        for q in range(count):
            j = near[q]
            dx = candidates[c, 0] - positions[j, 0]
            dy = candidates[c, 1] - positions[j, 1]
            dz = candidates[c, 2] - positions[j, 2]
            if dx * dx + dy * dy + dz * dz < gap2:
                free[c] = False
                break
    return free


@njit(cache=True, parallel=True)
def removal_codes(positions, lower, upper, outlet_point, outlet_normal, outlet_reach):
    """KEEP, OUTLET (beyond the outlet plane, normal pointing downstream, and within ``outlet_reach``
    of the outlet point horizontally across the plane) or ESCAPED (outside the box).

    The reach matters for channels that bend back: an upstream reach can lie beyond the outlet's
    plane far to its side, and its water must stay. Only the horizontal offset counts: the
    outlet point's height is arbitrary (the river scene puts it at z = 0).
    """
    n = positions.shape[0]
    codes = np.zeros(n, dtype=np.int8)
    reach2 = outlet_reach * outlet_reach
    for i in prange(n):
        x = positions[i, 0]
        y = positions[i, 1]
        z = positions[i, 2]
        ox = x - outlet_point[0]
        oy = y - outlet_point[1]
        oz = z - outlet_point[2]
        beyond = ox * outlet_normal[0] + oy * outlet_normal[1] + oz * outlet_normal[2]
        across_x = ox - beyond * outlet_normal[0]
        across_y = oy - beyond * outlet_normal[1]
        if beyond > 0.0 and across_x * across_x + across_y * across_y <= reach2:
            codes[i] = OUTLET
        elif not (lower[0] <= x <= upper[0] and lower[1] <= y <= upper[1] and lower[2] <= z <= upper[2]):
            codes[i] = ESCAPED
    return codes
