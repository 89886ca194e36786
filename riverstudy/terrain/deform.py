"""Deformed terrains and their exact correspondence with the base terrain.

A deformed terrain is the base description with changed parameters,
``params = base + strength * change`` (plus added bends scaled by strength), so strength 0
is the base terrain and sweeps move smoothly towards "very different" terrains. Points
correspond through channel coordinates: s is rescaled by the ratio of channel lengths and
n by the ratio of half widths inside the channel (shifted by the change of half width
outside it, so the map is continuous at the banks); the height follows the new surface.
"""

from __future__ import annotations

import copy

import numpy as np

from riverstudy.terrain.generate import RiverTerrain


def deformed_params(base: dict, deformation: dict) -> dict:
    """Terrain parameters of a deformation spec ``{strength, change, add_bends}``."""
    strength = float(deformation.get("strength", 1.0))
    params = copy.deepcopy(base)
    for key, delta in deformation.get("change", {}).items():
        if isinstance(delta, list):
            params[key] = [b + strength * d for b, d in zip(params[key], delta)]
        else:
            params[key] = params[key] + strength * delta
    for bend in deformation.get("add_bends", []):
        params["bends"] = params["bends"] + [dict(bend, amplitude=strength * bend["amplitude"])]
    return params


def _map_lateral(n: np.ndarray, halfwidth_from: np.ndarray, halfwidth_to: np.ndarray) -> np.ndarray:
    inside = np.abs(n) <= halfwidth_from
    scaled = n * (halfwidth_to / halfwidth_from)
    shifted = np.sign(n) * (np.abs(n) + halfwidth_to - halfwidth_from)
    return np.where(inside, scaled, shifted)


def correspondence_map(base: RiverTerrain, deformed: RiverTerrain, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Map surface points (x, y, H0(x, y)) of the base terrain onto the deformed surface.

    Returns (..., 3) points (x1, y1, H1(x1, y1)).
    """
    s, n = base.to_channel(x, y)
    s_new = s * (deformed.length / base.length)
    n_new = _map_lateral(n, base.halfwidth(s), deformed.halfwidth(s_new))
    return deformed.surface_point(s_new, n_new)


def sample_correspondences(
    base: RiverTerrain,
    deformed: RiverTerrain,
    count: int,
    band: float,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray]:
    """``count`` corresponding point pairs (p0 on the base surface, p1 on the deformed one).

    Points are uniform in channel coordinates over the channel plus ``band`` on each side,
    where the water is and the field matters; (N, 3) arrays.
    """
    if count < 1:
        raise ValueError(f"correspondence count must be >= 1, got {count}")
    s = rng.uniform(0.0, base.length, count)
    reach = base.halfwidth(s) + band
    n = rng.uniform(-1.0, 1.0, count) * reach
    x, y = base.from_channel(s, n)
    p0 = np.column_stack([x, y, base.height(x, y)])
    p1 = correspondence_map(base, deformed, x, y)
    return p0, p1
