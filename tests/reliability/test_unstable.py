"""Issue 9, item 3 (first half): unstable or degenerate settings stop with the documented error or
give the documented fallback, never NaN.

- SPH: a far too large time step and a speed above ``simulation.max_speed`` stop ``riverstudy
  simulate`` with ``SimulationUnstable``'s message (time, step, quantity), exit 2, nothing written.
  (The dam-break scene with a forced 50 ms step is tests/physics/test_sph_solver.py
  ``test_unstable_run_stops_with_an_error_naming_time_step_and_quantity``.)
- Method B with more groups than the data supports, or a flat reference (zero variance): the
  groups are flagged and interpolated/clamped as ``riverstudy.deform.pca.method``'s table says,
  the diagnostics list every case with its action, the output is finite with ids kept.
  (No valid group at all is an error: tests/unit/test_pca_cli.py "too few particles".)
- Method A with a lattice barely finer than the channel (many correspondences on one node),
  a lattice so small that every node is fixed, a lattice that does not cover the
  correspondences, particles outside the lattice, and a lattice that would exceed
  ``method_a.max_lattice_nodes``.
"""

from __future__ import annotations

import json
import re

import numpy as np
import pandas as pd
import pytest

from riverstudy.cli import main
from riverstudy.deform.field.laplace import solve_laplace
from riverstudy.deform.field.lattice import Lattice
from riverstudy.deform.field.method import assign_correspondences, deform_frame
from riverstudy.deform.pca.method import FLAG_ACTIONS
from riverstudy.io.particles import ParticleSequenceReader
from riverstudy.terrain.generate import load_terrain
from tests.reliability.inputs import (
    assert_nothing_written,
    field_argv,
    pca_argv,
    simulate_argv,
    write_config,
    write_water,
)


# ------------------------------------------------------------------------------ SPH
@pytest.mark.parametrize("case", ["time step far too large", "speed above max_speed"])
def test_unstable_simulation_stops_with_the_documented_error(inputs, tmp_path, capsys, case):
    settings = {"frames": 3}
    if case == "time step far too large":
        settings.update(dt_min=0.05, dt_max=0.05)
        quantity = r"particle displacement .* m in one step exceeds simulation.max_step_displacement = 1.0 spacings .*time step too large"
    else:
        settings.update(max_speed=0.05)
        quantity = r"particle speed .* m/s exceeds simulation.max_speed = 0.05 m/s"
    config = write_config(tmp_path / "unstable.yaml", simulation=settings)
    argv, outputs = simulate_argv(inputs, tmp_path / "out", config=config)
    code = main(argv)
    message = capsys.readouterr().err
    assert code == 2, message
    assert re.search(r"simulation unstable \(sim.h5 not written\): at t = [0-9.]+ s, step \d+: " + quantity, message)
    assert_nothing_written(outputs)


# ------------------------------------------------------------------------- method B
def _finite_and_ids_kept(reference_path, result_path):
    with ParticleSequenceReader(reference_path) as reference, ParticleSequenceReader(result_path) as result:
        assert len(result) == len(reference)
        for before, after in zip(reference, result):  # the reader itself rejects NaN/inf
            np.testing.assert_array_equal(after.ids, before.ids)
            assert np.isfinite(after.positions).all() and np.isfinite(after.velocities).all()


def test_more_groups_than_the_data_supports_are_interpolated(inputs, tmp_path):
    config = write_config(tmp_path / "many.yaml", method_b={"groups": 120})
    argv, (out, groups, diagnostics) = pca_argv(inputs, tmp_path, config=config)
    assert main(argv) == 0
    _finite_and_ids_kept(inputs.reference, out)
    report = json.loads(diagnostics.read_text())["degenerate"]
    thin = report["counts"].get("too_few", 0) + report["counts"].get("empty", 0)
    table = pd.read_csv(groups, comment="#")
    invalid = int((~table["valid"]).sum())
    assert len(table) == 120 and 0 < invalid < 120
    assert thin >= invalid  # every group that is not a blending node is reported as empty or too small
    for entry in report["reports"]:
        if entry["case"] in FLAG_ACTIONS:
            assert entry["action"] == FLAG_ACTIONS[entry["case"]]
    # interpolated groups carry finite transforms, scales and volume ratios like the fitted ones
    assert np.isfinite(table.select_dtypes("number").to_numpy()).all()
    assert (table["det_S"] > 0).all()


def test_flat_reference_has_zero_variance_across_the_stream(inputs, tmp_path):
    base = load_terrain(inputs.base)
    flat = write_water(tmp_path / "flat.h5", base, 0.008, seed=21,
                       edit=lambda index, positions: np.column_stack([positions[:, :2],
                                                                      np.full(len(positions), 0.05)]))
    argv, (out, groups, diagnostics) = pca_argv(inputs, tmp_path, reference=flat)
    assert main(argv) == 0
    _finite_and_ids_kept(flat, out)
    counts = json.loads(diagnostics.read_text())["degenerate"]["counts"]
    assert counts.get("zero_variance", 0) > 0
    table = pd.read_csv(groups, comment="#")
    flagged = table["flags"].str.contains("zero_variance")
    assert flagged.any() and np.isfinite(table.select_dtypes("number").to_numpy()).all()
    # scale 1 along the flat axis of a zero-variance group (the documented fallback)
    assert np.allclose(table.loc[flagged, "scale_axis2"], 1.0) or np.allclose(table.loc[flagged, "scale_axis1"], 1.0)


# ------------------------------------------------------------------------- method A
def test_lattice_barely_finer_than_the_channel_averages_correspondences(inputs, tmp_path):
    config = write_config(tmp_path / "coarse.yaml", method_a={"lattice_spacing": 0.2, "correspondences": 2000})
    argv, outputs = field_argv(inputs, tmp_path, config=config)
    assert main(argv) == 0
    _finite_and_ids_kept(inputs.reference, outputs[0])
    diagnostics = json.loads(outputs[2].read_text())
    lattice = diagnostics["lattice"]
    # far more pairs than nodes: several pairs share a node and are averaged there
    assert lattice["n_fixed"] < diagnostics["correspondences"]["count"] and lattice["n_fixed"] <= lattice["n_nodes"]
    assert all(np.isfinite(value) for value in diagnostics["volume_change"].values())


def test_every_node_fixed_leaves_nothing_to_solve():
    lattice = Lattice(np.zeros(3), 1.0, (2, 2, 2))
    nodes = lattice.node_positions().reshape(-1, 3)
    rng = np.random.default_rng(0)
    moves = rng.normal(scale=0.1, size=nodes.shape)
    fixed_mask, fixed_values = assign_correspondences(lattice, nodes, nodes + moves)
    assert fixed_mask.all()
    field = solve_laplace(lattice, fixed_mask, fixed_values)
    np.testing.assert_allclose(field.reshape(-1, 3), moves)


def test_lattice_not_covering_the_correspondences_is_refused():
    lattice = Lattice(np.zeros(3), 0.1, (3, 3, 3))
    p0 = np.array([[0.1, 0.1, 0.1], [5.0, 0.1, 0.1]])
    with pytest.raises(ValueError, match=r"1 of 2 correspondence point\(s\) lie outside the lattice box .* "
                                         r"\(pair index\(es\) 1\); enlarge method_a.lattice_padding"):
        assign_correspondences(lattice, p0, p0 + 0.01)


def test_particles_outside_the_lattice_are_clamped_not_extrapolated():
    lattice = Lattice(np.zeros(3), 0.5, (3, 3, 3))
    field = np.random.default_rng(1).normal(size=lattice.shape + (3,))
    points = np.array([[0.5, 0.5, 0.5], [40.0, 0.5, 0.5], [-1e6, 1e6, 0.2]])
    moved = deform_frame(field, lattice, points, np.ones_like(points))
    assert moved.clamped.tolist() == [False, True, True]
    assert np.isfinite(moved.positions).all() and np.isfinite(moved.velocities).all()
    # beyond the box the field is constant outwards: the displacement of the nearest face point
    face = deform_frame(field, lattice, np.array([[1.0, 0.5, 0.5]]), np.ones((1, 3)))
    np.testing.assert_allclose(moved.positions[1] - points[1], face.positions[0] - [1.0, 0.5, 0.5])


def test_correspondence_far_away_would_need_too_large_a_lattice(inputs, tmp_path, capsys):
    pairs = tmp_path / "pairs.csv"
    pairs.write_text("x0,y0,z0,x1,y1,z1\n0.5,0,0.3,0.5,0,0.31\n4000,0,0.3,4000,0,0.3\n")
    config = write_config(tmp_path / "far.yaml", method_a={"correspondence_file": str(pairs)})
    argv, outputs = field_argv(inputs, tmp_path / "out", config=config)
    assert main(argv) == 2
    message = capsys.readouterr().err
    assert re.search(r"lattice of shape .* exceeds the limit of 4000000 nodes \(method_a.max_lattice_nodes\); "
                     r"increase method_a.lattice_spacing \(now 0.04\)", message), message
    assert_nothing_written(outputs)
