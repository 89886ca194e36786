"""Time the water-surface reconstruction of one high-res frame (what Figures 6 and 7 cost per panel).

    PYTHONPATH=. python benchmarks/surface_speed.py [--config workflows/config/paper.yaml]

Builds channel water at the config's high resolution on its first deformed terrain (a slab
over the channel's whole length, 0.7 of its width, 0.1 m deep), then times the volume-fraction
deposit and the iso-surface separately and reports the grid size (memory: 8 bytes a voxel for
the field, 4 for the image copy).
"""

import argparse
import time

import numpy as np

from riverstudy.config import load_config
from riverstudy.metrics.shape import occupancy_support_radius, volume_fraction
from riverstudy.metrics.synthetic import channel_slab
from riverstudy.terrain.from_config import terrain_from_config
from riverstudy.viz.surface import field_image, surface_grid, surface_settings


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="workflows/config/paper.yaml")
    args = parser.parse_args()
    config = load_config(args.config)
    deformation = next(iter(config["deformations"]))
    terrain = terrain_from_config(config, deformation)
    radius = config["simulation"]["resolutions"]["high"]
    width = 1.4 * float(terrain.halfwidth(np.array([0.0]))[0])
    water = channel_slab(terrain, radius, width, 0.1, (terrain.emitter.s, terrain.outlet_s))
    settings = surface_settings(config["render"], radius)
    support = occupancy_support_radius(radius, settings["cell_size"], settings["support_voxels"])
    grid = surface_grid(water, settings["cell_size"], support, settings["max_voxels"])
    volume_fraction(grid, water[:10], radius, support)  # compile outside the timing
    start = time.perf_counter()
    field = volume_fraction(grid, water, radius, support)
    deposit = time.perf_counter() - start
    start = time.perf_counter()
    surface = field_image(grid, field).contour([settings["level"]], scalars="fraction", method="flying_edges")
    surface = surface.triangulate().smooth_taubin(n_iter=settings["smoothing_iterations"])
    contour = time.perf_counter() - start
    print(f"{len(water):,} particles (r = {radius} m), grid {grid.shape} = {grid.size / 1e6:.1f} M voxels "
          f"({grid.size * 12 / 1e6:.0f} MB): deposit {deposit:.2f} s, iso-surface + smoothing {contour:.2f} s, "
          f"{surface.n_cells:,} triangles")


if __name__ == "__main__":
    main()
