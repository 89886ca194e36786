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


def _fresh_process(code: str, **env) -> str:
    import os
    import subprocess
    import sys

    environment = {key: value for key, value in os.environ.items() if key != "NUMBA_NUM_THREADS"} | env
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=environment)
    assert result.returncode == 0, result.stderr
    return result.stdout.strip()


def test_set_threads_before_numba_is_imported_reaches_numba_without_importing_it():
    code = ("import sys; from riverstudy.stage import set_threads; set_threads(1); "
            "print('numba' in sys.modules); import numba; print(numba.get_num_threads())")
    assert _fresh_process(code).split() == ["False", "1"]


def test_set_threads_before_numba_is_imported_is_capped_like_numba_set_num_threads():
    code = ("from riverstudy.stage import set_threads; set_threads(64); import numba; "
            "print(numba.get_num_threads(), numba.config.NUMBA_NUM_THREADS)")
    capped = _fresh_process(code)
    direct = _fresh_process("import numba; from riverstudy.stage import set_threads; set_threads(64); "
                            "print(numba.get_num_threads(), numba.config.NUMBA_NUM_THREADS)")
    assert capped == direct
    # a caller's NUMBA_NUM_THREADS stays the ceiling
    assert _fresh_process(code, NUMBA_NUM_THREADS="1") == "1 1"
