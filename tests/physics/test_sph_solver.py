"""DFSPH solver physics and bookkeeping: hydrostatic tank, particle counts, determinism, blow-up."""

import numpy as np
import pytest

from riverstudy.cli import main
from riverstudy.config import validate_config
from riverstudy.io.particles import ParticleSequenceReader
from riverstudy.sph.density import sph_density
from riverstudy.sph.scenes import river_scene, tank_scene, tank_water_height, wall_rest_clearance
from riverstudy.sph.solver import Simulation, SimulationUnstable, SolverSettings
from riverstudy.stage import set_threads
from riverstudy.terrain.from_config import terrain_from_config

TINY_RIVER = {
    "study": {"name": "sphtest", "threads": 2},
    "terrain": {"length": 1.0, "width": 0.6, "grid_spacing": 0.02, "channel_width": 0.24, "channel_depth": 0.1,
                "meander_amplitude": 0.05, "meander_wavelength": 1.0, "slope": 0.05,
                "emitter": {"s": 0.08, "width_fraction": 0.6, "height": 0.06}, "outlet_margin": 0.3},
    "simulation": {"resolutions": {"low": 0.012}, "frames": 5, "frame_rate": 10, "spinup": 0.2},
}


def _config(overrides: dict) -> dict:
    return validate_config({"study": {"name": "sphtest"}, "terrain": {}, **overrides})


@pytest.mark.parametrize("box, depth, radius", [((0.2, 0.2, 0.3), 0.2, 0.005), ((0.3, 0.17, 0.2), 0.13, 0.007)])
def test_placed_tank_water_is_at_rest_density_against_every_wall(box, depth, radius):
    # The default tank and one whose sides are no multiple of the spacing, before settling.
    config = _config({"simulation": {"scenes": {"tank": {"box": list(box), "water_depth": depth,
                                                         "particle_radius": radius, "settle_time": 0.0}}}})
    simulation = config["simulation"]
    scene = tank_scene(simulation)
    positions = scene.fluid_positions
    clearance = wall_rest_clearance(radius, simulation["boundary_spacing"])
    assert 2.0 * radius < clearance < 2.5 * radius
    # The same clearance to all five walls (the old placement left one spacing more at the far ones).
    gaps = [positions[:, 0].min(), positions[:, 1].min(), positions[:, 2].min(),
            box[0] - positions[:, 0].max(), box[1] - positions[:, 1].max()]
    np.testing.assert_allclose(gaps, clearance, rtol=1e-9)
    # Every particle but the free surface layer at rest density, at the walls, edges and corners
    # too (the old placement: 0.85 at the far walls, 0.61 in the corners).
    density, _ = sph_density(positions, radius, 1.0, scene.boundary_positions, scene.boundary_volumes)
    below_top = positions[:, 2] < positions[:, 2].max() - 1e-9
    assert np.abs(density[below_top] - 1.0).max() < 0.02
    # The top of its cells within half a layer of the depth asked for.
    assert abs(tank_water_height(positions, box, 2 * radius) - depth) < 0.5 * 2 * radius


@pytest.mark.slow
def test_hydrostatic_tank_is_at_rest_with_pressure_rho_g_depth():
    """The tank with the DEFAULT solver settings and settling (a small tank: 11 x 11 x 14 particles).

    At rest means at the solver's own noise floor: with the default dt_max and tolerances the
    constant-density solve leaves a hydrostatic column an RMS speed of about 1 % of sqrt(2 g d)
    however long it runs (benchmarks/tank_rest.py). Placed as before (2.5 r from the walls, one
    spacing more at the far ones, no settling) this tank's column dropped 2.5 spacings into the
    gaps and its RMS speed was 3.6 % at 1 s, 2.0 % at 2 s.
    """
    box = np.array([0.12, 0.12, 0.2])
    depth, radius = 0.15, 0.005
    config = _config({"simulation": {"scenes": {"tank": {
        "box": box.tolist(), "water_depth": depth, "particle_radius": radius, "frames": 21, "frame_rate": 10}}}})
    simulation_config = config["simulation"]
    set_threads(2)
    sim = Simulation(tank_scene(simulation_config), SolverSettings.from_config(simulation_config))
    rho, g = simulation_config["rest_density"], simulation_config["gravity"]
    spacing = 2 * radius
    speed_scale = np.sqrt(2 * g * depth)
    frames = []

    def record(info):
        frames.append((info.time, info.positions.copy(), sim.pressure(), info.velocities.copy(), info.row))

    sim.run(record, disable_progress=True)
    tolerance = simulation_config["density_tolerance"]
    fractions = np.linspace(0.3, 0.85, 6)
    ratios = []
    start = tank_water_height(frames[0][1], box, spacing)
    for time, positions, pressure, velocities, row in frames:
        # The column keeps its depth: the fitted lattice's top lies within half a layer of it
        # and only its top layer, under-dense, sinks into the hollows of the layer below (0.29
        # spacing for a square layer on a square one) while the tank settles, before t = 0;
        # from then on it holds still (hydrostatic compression: the density tolerance times
        # the depth). Water slumping into gaps at the walls lowers it by spacings.
        height = tank_water_height(positions, box, spacing)
        assert abs(height - depth) < 0.5 * spacing, time
        assert abs(height - start) < 0.1 * spacing, time
        if time < 1.0 - 1e-9:
            continue
        rms = np.sqrt(np.mean(np.sum(velocities**2, axis=1)))
        assert rms < 0.02 * speed_scale, (time, rms / speed_scale)  # about twice the noise floor
        assert row["density_error_avg"] <= tolerance
        assert row["frame_density_error_avg"] <= 3 * tolerance
        interior = np.all((positions[:, :2] > 3 * spacing) & (positions[:, :2] < box[:2] - 3 * spacing), axis=1)
        surface = positions[interior, 2].max() + radius  # top of the highest interior particle
        below = surface - positions[:, 2]
        column = below.max()
        ratios.append([pressure[interior & (np.abs(below - f * column) < spacing)].mean() / (rho * g * f * column)
                       for f in fractions])
    # Pressure (time-averaged over the frames from 1 s on) against rho g d at each depth.
    errors = np.mean(ratios, axis=0) - 1.0
    assert np.max(np.abs(errors)) < 0.05, errors


def _river(seed: int):
    config = validate_config(TINY_RIVER)
    terrain = terrain_from_config(config, "base")
    scene = river_scene(config["simulation"], terrain, config["simulation"]["resolutions"]["low"], seed)
    return Simulation(scene, SolverSettings.from_config(config["simulation"]))


def test_river_bookkeeping_emitted_equals_alive_plus_removed():
    set_threads(2)
    sim = _river(seed=3)
    rows = sim.run(lambda info: None, disable_progress=True)
    for row in rows:
        assert row["emitted"] == row["particles"] + row["removed_outlet"] + row["removed_escaped"]
    assert rows[-1]["particles"] > 100
    assert rows[-1]["removed_outlet"] > 0  # water reached the outlet and left
    # Water flows downstream and stays in the channel band.
    terrain = terrain_from_config(validate_config(TINY_RIVER), "base")
    s, n = terrain.to_channel(sim.positions[:, 0], sim.positions[:, 1])
    assert np.median(s) > terrain.emitter.s + 0.1
    assert np.mean(np.abs(n) <= terrain.halfwidth(s)) > 0.95
    ids = sim.ids
    assert len(np.unique(ids)) == len(ids)


def test_same_seed_gives_identical_frames_and_other_seed_differs():
    runs = []
    # Every reduction is serial, so even the thread count does not change the numbers.
    for seed, threads in ((5, 2), (5, 2), (5, 1), (6, 2)):
        set_threads(threads)
        frames = []
        _river(seed).run(lambda info: frames.append((info.ids.copy(), info.positions.copy())), disable_progress=True)
        runs.append(frames)
    set_threads(2)
    for other in (runs[1], runs[2]):
        assert len(other) == len(runs[0])
        for (ids_a, pos_a), (ids_b, pos_b) in zip(runs[0], other):
            np.testing.assert_array_equal(ids_a, ids_b)
            np.testing.assert_allclose(pos_a, pos_b, rtol=0, atol=1e-12)
    last_a, last_c = runs[0][-1][1], runs[3][-1][1]
    assert last_a.shape != last_c.shape or np.abs(last_a - last_c).max() > 1e-6


def test_unstable_run_stops_with_an_error_naming_time_step_and_quantity(tmp_path, capsys):
    config_path = tmp_path / "unstable.yaml"
    import yaml

    # A dam break forced to 50 ms steps: water soon moves more than a spacing per step.
    config_path.write_text(yaml.safe_dump({
        "study": {"name": "unstable"}, "terrain": {},
        "simulation": {"dt_min": 0.05, "dt_max": 0.05,
                       "scenes": {"dambreak": {"box": [0.6, 0.1, 0.5], "column_width": 0.2, "particle_radius": 0.01,
                                               "frames": 40, "frame_rate": 10}}},
    }))
    out = tmp_path / "run.h5"
    code = main(["scene", "--config", str(config_path), "--scene", "dambreak", "--out", str(out),
                 "--diagnostics", str(tmp_path / "run.csv")])
    message = capsys.readouterr().err
    assert code == 2
    assert "unstable" in message and "t = " in message and "step" in message
    assert any(word in message for word in ("displacement", "speed", "non-finite", "density error", "left the domain"))
    assert not out.exists() and not list(tmp_path.glob("run*.h5"))
    assert not (tmp_path / "run.csv").exists()


def test_simulate_cli_writes_sequence_with_provenance(tmp_path):
    import yaml

    from riverstudy.terrain.generate import save_terrain

    config = validate_config(TINY_RIVER)
    config_path = tmp_path / "c.yaml"
    config_path.write_text(yaml.safe_dump(TINY_RIVER))
    terrain_path = tmp_path / "t.h5"
    save_terrain(terrain_from_config(config, "base"), terrain_path, config=config)
    out = tmp_path / "low.h5"
    assert main(["simulate", "--config", str(config_path), "--terrain", str(terrain_path), "--resolution", "low",
                 "--seed", "4", "--out", str(out), "--diagnostics", str(tmp_path / "low.csv")]) == 0
    with ParticleSequenceReader(out) as reader:
        assert len(reader) == 5 and reader.particle_radius == 0.012
        assert reader.attrs["seed"] == 4 and reader.attrs["resolution"] == "low"
        assert reader.attrs["terrain_file"] == "t.h5" and reader.attrs["steps"] > 0
        assert int(reader.attrs["emitted"]) >= len(reader.frame(4))
        np.testing.assert_allclose(reader.time(0), 0.2)
    import pandas as pd

    table = pd.read_csv(tmp_path / "low.csv", comment="#")
    assert len(table) == 5 and {"density_error_avg", "kinetic_energy", "removed_outlet"} <= set(table.columns)
    # sph_density with the run's boundary reproduces the stored (solver) densities.
    from riverstudy.sph.density import sph_density
    from riverstudy.sph.scenes import river_boundary

    boundary, volumes, _ = river_boundary(config["simulation"], terrain_from_config(config, "base"), 0.012)
    with ParticleSequenceReader(out) as reader:
        frame = reader.frame(4)
    density, counts = sph_density(frame.positions, 0.012, config["simulation"]["rest_density"], boundary, volumes)
    np.testing.assert_allclose(density, frame.density, rtol=1e-9)
    assert counts.min() >= 0 and np.median(counts) > 10


# Martin & Moyce (1952), column of width a and height 2a: surge front Z = x / a against
# T = t sqrt(2 g / a), as tabulated in the SPH/MPS validation literature.
MARTIN_MOYCE = np.array([[1.19, 1.44], [1.43, 1.67], [1.63, 1.89], [1.83, 2.11], [1.98, 2.33], [2.20, 2.56],
                         [2.32, 2.78], [2.51, 3.00], [2.65, 3.22], [2.83, 3.44]])


def test_dambreak_surge_front_follows_martin_moyce(tmp_path):
    import pandas as pd
    import yaml

    config_path = tmp_path / "dam.yaml"
    config_path.write_text(yaml.safe_dump({"study": {"name": "dam"}, "terrain": {}, "simulation": {"scenes": {
        "dambreak": {"box": [1.0, 0.08, 0.6], "column_width": 0.2, "particle_radius": 0.008, "frames": 31,
                     "frame_rate": 100}}}}))
    front_path = tmp_path / "front.csv"
    assert main(["scene", "--config", str(config_path), "--scene", "dambreak", "--out", str(tmp_path / "dam.h5"),
                 "--diagnostics", str(tmp_path / "dam.csv"), "--front", str(front_path)]) == 0
    front = pd.read_csv(front_path, comment="#")
    assert np.all(np.diff(front["front"]) >= -1e-9)  # the surge only advances
    a = 0.2
    scaled_time = front["time"] * np.sqrt(2 * 9.81 / a)
    measured = np.interp(MARTIN_MOYCE[:, 0], scaled_time, front["front_over_a"])
    # SPH without wall friction runs a little ahead of the experiment; within 20 % throughout.
    np.testing.assert_allclose(measured, MARTIN_MOYCE[:, 1], rtol=0.2)
    diagnostics = pd.read_csv(tmp_path / "dam.csv", comment="#")
    assert (diagnostics["emitted"] == diagnostics["particles"] + diagnostics["removed_escaped"]).all()
