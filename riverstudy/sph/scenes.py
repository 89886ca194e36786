"""Scene builders: the river (terrain + emitter + outlet) and two validation scenes.

- ``river_scene``: terrain band boundary, inlet plate and domain walls, a layer emitter at
  the terrain's inflow cross-section, an outlet plane at ``terrain.outlet_s``.
- ``tank_scene``: water at rest in a box (hydrostatic validation).
- ``dambreak_scene``: a column of width a and height 2 a against the x = 0 wall, released
  at t = 0; ``surge_front`` measures the front (largest x of water touching the floor).
"""

from __future__ import annotations

import numpy as np

from riverstudy.sph.boundary import akinci_volumes, box_walls, river_walls, terrain_samples
from riverstudy.sph.emitter import LayerEmitter
from riverstudy.sph.kernels import FLUID_VOLUME_FACTOR, spacing_of, support_radius_of
from riverstudy.sph.solver import Scene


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


WALL_CLEARANCE = 2.5  # particle radii between boundaries and the centres of newly placed fluid


def rest_lattice_spacing(particle_radius: float) -> float:
    """Lattice spacing at which fluid particles of volume FLUID_VOLUME_FACTOR (2 r)^3 are at rest density."""
    return spacing_of(particle_radius) * FLUID_VOLUME_FACTOR ** (1.0 / 3.0)


def _box_scene(name: str, box, fluid_upper, fluid_lower, particle_radius: float, spacing_factor: float,
               frames: int, frame_rate: float, lattice_spacing: float | None = None) -> Scene:
    box = np.asarray(box, dtype=np.float64)
    walls = box_walls(np.zeros(3), box, particle_radius, spacing_factor)
    # Fluid centres start WALL_CLEARANCE radii from the walls: closer, the Akinci boundary
    # over-counts density and pushes the first layer off violently at t = 0.
    spacing = spacing_of(particle_radius) if lattice_spacing is None else lattice_spacing
    inset = WALL_CLEARANCE * particle_radius - 0.5 * spacing
    fluid = block_lattice(np.asarray(fluid_lower) + inset, np.minimum(fluid_upper, box - inset), particle_radius,
                          spacing)
    margin = support_radius_of(particle_radius)
    return Scene(
        name=name, particle_radius=particle_radius, boundary_positions=walls,
        boundary_volumes=akinci_volumes(walls, particle_radius),
        lower=np.full(3, -margin), upper=box + margin, fluid_positions=fluid, fluid_velocities=np.zeros_like(fluid),
        start_time=0.0, frame_rate=frame_rate, frames=frames,
    )


def tank_scene(simulation: dict) -> Scene:
    """Hydrostatic tank from ``simulation.scenes.tank``."""
    p = simulation["scenes"]["tank"]
    box = np.asarray(p["box"], dtype=np.float64)
    if p["water_depth"] > box[2]:
        raise ValueError(f"simulation.scenes.tank.water_depth {p['water_depth']} exceeds the box height {box[2]}")
    # Water at rest starts at rest density on an isotropic lattice: settling a sparser lattice
    # would compress it along z only and leave an anisotropic packing.
    return _box_scene("tank", box, [box[0], box[1], p["water_depth"]], np.zeros(3), p["particle_radius"],
                      simulation["boundary_spacing"], p["frames"], p["frame_rate"],
                      rest_lattice_spacing(p["particle_radius"]))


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
    return _box_scene("dambreak", box, column, np.zeros(3), p["particle_radius"], simulation["boundary_spacing"],
                      p["frames"], p["frame_rate"])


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
