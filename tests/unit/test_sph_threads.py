"""The solver's per-step thread count: small steps single-threaded, the caller's setting restored."""

import numba
import numpy as np

from riverstudy.config import validate_config
from riverstudy.sph.scenes import dambreak_scene
from riverstudy.sph.solver import Simulation, SolverSettings, threads_for
from riverstudy.stage import set_threads


def test_threads_for_gives_each_thread_its_share_of_particles():
    assert threads_for(0, 2, 5000) == 1
    assert threads_for(9999, 2, 5000) == 1
    assert threads_for(10000, 2, 5000) == 2
    assert threads_for(10**6, 2, 5000) == 2
    assert threads_for(10**6, 1, 5000) == 1
    assert threads_for(30000, 8, 5000) == 6


def test_run_uses_one_thread_for_a_small_scene_and_restores_the_callers_setting():
    config = validate_config({"study": {"name": "t"}, "terrain": {}, "simulation": {"scenes": {"dambreak": {
        "box": [0.3, 0.05, 0.3], "column_width": 0.1, "particle_radius": 0.01, "frames": 2, "frame_rate": 50}}}})
    set_threads(2)
    available = numba.get_num_threads()
    simulation = Simulation(dambreak_scene(config["simulation"]), SolverSettings.from_config(config["simulation"]))
    seen = []
    simulation.run(lambda info: seen.append(numba.get_num_threads()), disable_progress=True)
    assert len(simulation.positions) < config["simulation"]["min_particles_per_thread"]
    assert seen and set(seen) == {1}
    assert numba.get_num_threads() == available
    assert np.isfinite(simulation.positions).all()
