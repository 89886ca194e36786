"""Scene builders: the river (terrain + emitter + outlet) and two validation scenes.

- ``river_scene``: terrain band boundary, inlet plate and domain walls, a layer emitter at
  the terrain's inflow cross-section, an outlet plane at ``terrain.outlet_s``.
- ``tank_scene``: water at rest in a box (hydrostatic validation): placed at the walls' rest
  clearance (``wall_fitted_lattice``), then settled before t = 0 (``settle``).
- ``dambreak_scene``: a column of width a and height 2 a against the x = 0 wall, released
  at t = 0; ``surge_front`` measures the front (largest x of water touching the floor).
"""

from __future__ import annotations

import dataclasses
import logging

import numpy as np

from riverstudy.sph.boundary import akinci_volumes, box_walls, rectangle_samples, river_walls, terrain_samples
from riverstudy.sph.emitter import LayerEmitter
from riverstudy.sph.density import sph_density
from riverstudy.sph.kernels import FLUID_VOLUME_FACTOR, SPACING_PER_RADIUS, spacing_of, support_radius_of
from riverstudy.sph.solver import Scene, Simulation, SolverSettings

log = logging.getLogger(__name__)


def block_lattice(lower, upper, particle_radius: float, spacing: float | None = None) -> np.ndarray:
    """Fluid particles on a cubic lattice filling the box [lower, upper], half a spacing from its faces.

    The default spacing 2 r is SPlisHSPlasH's fluid-block sampling; ``rest_lattice_spacing(r)``
    is the spacing at rest density (the same with the default particle volume (2 r)^3).

    """
    lower = np.asarray(lower, dtype=np.float64)
    upper = np.asarray(upper, dtype=np.float64)
    spacing = spacing_of(particle_radius) if spacing is None else float(spacing)
    counts = np.floor((upper - lower) / spacing + 1e-9).astype(int)
    if (counts < 1).any():
        raise ValueError(f"fluid block {lower.tolist()}..{upper.tolist()} is thinner than one spacing {spacing}")
    axes = [lower[k] + 0.5 * spacing + spacing * np.arange(counts[k]) for k in range(3)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)


# Particle radii between the river's inlet plate and the centres of the water its emitter adds
# (closer, the Akinci boundary over-counts density and pushes the new layer off violently).
WALL_CLEARANCE = 2.5


def rest_lattice_spacing(particle_radius: float) -> float:
    """Lattice spacing at which fluid particles of volume FLUID_VOLUME_FACTOR (2 r)^3 are at rest density."""
    return spacing_of(particle_radius) * FLUID_VOLUME_FACTOR ** (1.0 / 3.0)


def wall_layer_density(clearance: float, particle_radius: float, boundary_spacing: float) -> float:
    """Relative density of the first layer of a rest lattice ``clearance`` from a flat wall of
    Akinci samples ``boundary_spacing`` radii apart (the mean over its 4 x 4 central columns:
    at spacing 2 r over samples 1.5 r apart they cover the lattice's offsets against the samples)."""
    # The lattice reaches a support radius beyond those columns, the wall another one beyond
    # that (for the samples' own Akinci volumes).
    spacing = rest_lattice_spacing(particle_radius)
    support = support_radius_of(particle_radius)
    half = 2.0 * spacing + 2.0 * support
    wall = rectangle_samples([-half, -half, 0.0], [2.0 * half, 0.0, 0.0], [0.0, 2.0 * half, 0.0],
                             boundary_spacing * particle_radius)
    ticks = spacing * (np.arange(8) - 3.5)
    fluid = np.stack(np.meshgrid(ticks, ticks, clearance + spacing * np.arange(3), indexing="ij"),
                     axis=-1).reshape(-1, 3)
    density, _ = sph_density(fluid, particle_radius, 1.0, wall, akinci_volumes(wall, particle_radius))
    central = np.all(np.abs(fluid[:, :2]) < 2.0 * spacing, axis=1) & (fluid[:, 2] == clearance)
    return float(density[central].mean())


def wall_rest_clearance(particle_radius: float, boundary_spacing: float) -> float:
    """Distance from a plane of Akinci boundary samples ``boundary_spacing`` radii apart at which
    the first layer of a rest-density lattice has rest density (about 2.2 r at 1.5 r).

    Water placed there is neither pushed off the wall nor falls towards it at t = 0; farther
    away it slumps into the gap, closer the wall over-counts its density.
    """
    from scipy.optimize import brentq

    r = float(particle_radius)
    return float(brentq(lambda c: wall_layer_density(c, r, boundary_spacing) - 1.0, 0.5 * r,
                        SPACING_PER_RADIUS * r + support_radius_of(r), xtol=1e-4 * r))


def _fitted_axis(low: float, high: float, low_wall: bool, high_wall: bool, spacing: float,
                 clearance: float) -> np.ndarray:
    # Centres `clearance` from a wall, half a spacing inside a free face; the spacing stretched
    # (by at most half a spacing over the whole span) so the end layers sit exactly there.
    first = low + (clearance if low_wall else 0.5 * spacing)
    last = high - (clearance if high_wall else 0.5 * spacing)
    if last < first:
        raise ValueError(f"fluid span {low}..{high} is too thin for its walls (clearance {clearance})")
    count = int(round((last - first) / spacing)) + 1
    return np.linspace(first, last, count) if count > 1 else np.array([0.5 * (first + last)])


def wall_fitted_lattice(lower, upper, box, particle_radius: float, boundary_spacing: float) -> np.ndarray:
    """Water filling [lower, upper] inside the open box [0, box] (``box_walls``: floor and four
    sides) at rest: every face on a wall keeps ``wall_rest_clearance`` to the wall's samples,
    every other face, and the top, is a free surface.

    Along x and y the lattice spacing is fitted to the span; along z (floor to free top) it is
    set so each particle still fills one rest volume, V = s_x s_y s_z (the layer count puts the top
    cell face nearest ``upper[2]``).
    """
    lower, upper, box = (np.asarray(a, dtype=np.float64) for a in (lower, upper, box))
    spacing = rest_lattice_spacing(particle_radius)
    clearance = wall_rest_clearance(particle_radius, boundary_spacing)
    walls = np.isclose(lower, 0.0), np.isclose(upper, box)
    if not walls[0][2]:
        raise ValueError(f"a fitted water block stands on the floor (lower z = 0), not at z = {lower[2]}")
    axes = [_fitted_axis(lower[k], upper[k], walls[0][k], walls[1][k], spacing, clearance) for k in range(2)]
    steps = [np.diff(a).mean() if len(a) > 1 else spacing for a in axes]
    step_z = spacing**3 / (steps[0] * steps[1])
    layers = max(int(round((upper[2] - lower[2] - clearance) / step_z + 0.5)), 1)
    axes.append(lower[2] + clearance + step_z * np.arange(layers))
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)


def _box_scene(name: str, box, fluid_upper, particle_radius: float, spacing_factor: float, frames: int,
               frame_rate: float) -> Scene:
    box = np.asarray(box, dtype=np.float64)
    walls = box_walls(np.zeros(3), box, particle_radius, spacing_factor)
    fluid = wall_fitted_lattice(np.zeros(3), fluid_upper, box, particle_radius, spacing_factor)
    margin = support_radius_of(particle_radius)
    return Scene(
        name=name, particle_radius=particle_radius, boundary_positions=walls,
        boundary_volumes=akinci_volumes(walls, particle_radius),
        lower=np.full(3, -margin), upper=box + margin, fluid_positions=fluid, fluid_velocities=np.zeros_like(fluid),
        start_time=0.0, frame_rate=frame_rate, frames=frames,
    )


def settle(scene: Scene, settings: SolverSettings, duration: float, damping_time: float) -> Scene:
    """``scene`` with its water simulated for ``duration`` s with velocities damped at
    ``damping_time`` (s) and then put to rest: nothing is stored from the settling, and the
    scene's own clock still starts at ``scene.start_time``.

    Gravity switched on at rest density is not an equilibrium: the column first falls and
    sloshes while its pressure builds up (the constant-density solve's mean-error criterion
    lets a tall column's upper layers fall during the first steps).
    """
    if duration <= 0.0:
        return scene
    log.info("%s: settling %d particles for %g s (velocities damped at %g s)", scene.name, len(scene.fluid_positions),
             duration, damping_time)
    settling = dataclasses.replace(scene, name=f"{scene.name}-settle", start_time=float(duration), frames=1)
    simulation = Simulation(settling, settings, damping_time=damping_time)
    simulation.run(lambda info: None)
    return dataclasses.replace(scene, fluid_positions=simulation.positions.copy(),
                               fluid_velocities=np.zeros_like(simulation.positions))


def tank_scene(simulation: dict) -> Scene:
    """Hydrostatic tank from ``simulation.scenes.tank``: water at rest density against every wall, settled."""
    p = simulation["scenes"]["tank"]
    box = np.asarray(p["box"], dtype=np.float64)
    if p["water_depth"] > box[2]:
        raise ValueError(f"simulation.scenes.tank.water_depth {p['water_depth']} exceeds the box height {box[2]}")
    scene = _box_scene("tank", box, [box[0], box[1], p["water_depth"]], p["particle_radius"],
                       simulation["boundary_spacing"], p["frames"], p["frame_rate"])
    return settle(scene, SolverSettings.from_config(simulation), p["settle_time"], p["settle_damping_time"])


def tank_water_height(positions: np.ndarray, box, spacing: float) -> float:
    """Height of the water in a tank's interior (2 spacings from the side walls): the mean over
    2-spacing cells in (x, y) of the top particle's centre, plus half a spacing (its cell's top)."""
    box = np.asarray(box, dtype=np.float64)
    interior = np.all((positions[:, :2] > 2 * spacing) & (positions[:, :2] < box[:2] - 2 * spacing), axis=1)
    if not interior.any():
        raise ValueError(f"no water 2 spacings ({2 * spacing} m) from the side walls of the box {box.tolist()}")
    _, cell = np.unique(np.floor(positions[interior, :2] / (2 * spacing)).astype(int), axis=0, return_inverse=True)
    tops = np.full(cell.max() + 1, -np.inf)
    np.maximum.at(tops, cell.ravel(), positions[interior, 2])
    return float(tops.mean() + 0.5 * spacing)


def dambreak_geometry(simulation: dict) -> tuple[np.ndarray, np.ndarray]:
    """Box size (3,) and water column size (3,) of the dam break."""
    p = simulation["scenes"]["dambreak"]
    box = np.asarray(p["box"], dtype=np.float64)
    width = p["column_width"]
    height = 2.0 * width if p["column_height"] is None else p["column_height"]
    depth = box[1] if p["column_depth"] is None else p["column_depth"]
    column = np.array([width, depth, height])
    if (column > box).any():
        raise ValueError(f"simulation.scenes.dambreak: water column {column.tolist()} does not fit the box {box.tolist()}")
    return box, column


def dambreak_scene(simulation: dict) -> Scene:
    """Dam break from ``simulation.scenes.dambreak``: column at the x = 0, y = 0 corner."""
    p = simulation["scenes"]["dambreak"]
    box, column = dambreak_geometry(simulation)
    return _box_scene("dambreak", box, column, p["particle_radius"], simulation["boundary_spacing"], p["frames"],
                      p["frame_rate"])


def surge_front(positions: np.ndarray, particle_radius: float, front_height: float, floor: float = 0.0) -> float:
    """Largest x of water touching the floor (within ``front_height`` spacings of it); 0 if none."""
    touching = positions[:, 2] - floor < front_height * spacing_of(particle_radius)
    return float(positions[touching, 0].max()) if touching.any() else 0.0


def river_boundary(simulation: dict, terrain, particle_radius: float) -> tuple[np.ndarray, np.ndarray, float]:
    """The river run's boundary exactly as the solver sees it: terrain band + walls.

    Returns positions (M, 3), Akinci volumes (M,) over the whole set, and the wall top height.
    Metrics that want the solver's density (``sph_density``) should use these.
    """
    s = simulation
    margin = s["boundary_margin"]
    ground = terrain_samples(terrain, particle_radius, margin, s["boundary_spacing"])
    top = float(ground[:, 2].max()) + s["wall_height"]
    inlet_s = terrain.emitter.s - WALL_CLEARANCE * particle_radius
    walls = river_walls(terrain, particle_radius, margin, top, inlet_s, s["boundary_spacing"])
    boundary = np.concatenate([ground, walls])
    return boundary, akinci_volumes(boundary, particle_radius), top


def river_scene(simulation: dict, terrain, particle_radius: float, seed: int) -> Scene:
    """The river: water enters at ``terrain.emitter`` and leaves at ``terrain.outlet_s``."""
    s = simulation
    spacing = spacing_of(particle_radius)
    emitter_spec = terrain.emitter
    boundary, volumes, top = river_boundary(simulation, terrain, particle_radius)
    support = support_radius_of(particle_radius)
    lower = np.array([terrain.x_range[0], terrain.y_range[0], float(boundary[:, 2].min()) - 2.0 * support])
    upper = np.array([terrain.x_range[1], terrain.y_range[1], top])
    emitter = LayerEmitter(
        emitter_spec.center, emitter_spec.tangent, emitter_spec.lateral, emitter_spec.width, emitter_spec.height,
        spacing, s["emitter_speed"], s["emitter_jitter"], seed, surface_height=terrain.height,
        clearance=WALL_CLEARANCE * particle_radius,
    )
    point, tangent, _ = terrain.centerline_frame(np.array([terrain.outlet_s]))
    return Scene(
        name="river", particle_radius=particle_radius, boundary_positions=boundary, boundary_volumes=volumes,
        lower=lower, upper=upper, fluid_positions=np.zeros((0, 3)), fluid_velocities=np.zeros((0, 3)),
        start_time=s["spinup"], frame_rate=s["frame_rate"], frames=s["frames"], emitter=emitter,
        outlet_point=np.array([point[0, 0], point[0, 1], 0.0]),
        outlet_normal=np.array([tangent[0, 0], tangent[0, 1], 0.0]),
        # the channel's cross-section at the outlet with its boundary band
        outlet_reach=float(terrain.halfwidth(np.array([terrain.outlet_s]))[0]) + s["boundary_margin"],
    )
