"""Method A's field: lattice, correspondence assignment, Laplace solve, interpolation, apply."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.interpolate import RegularGridInterpolator

from riverstudy.config import validate_config
from riverstudy.deform.field.laplace import solve_laplace
from riverstudy.deform.field.lattice import Lattice, check_spacing_resolves_channel
from riverstudy.deform.field.method import (
    assign_correspondences,
    deform_frame,
    interpolate,
    read_correspondence_csv,
    summarize,
)
from riverstudy.terrain.from_config import terrain_from_config
from riverstudy.terrain.deform import sample_correspondences

SOLVER_CASES = [
    ("direct", "multigrid"),
    ("cg", "multigrid"),
    ("cg", "jacobi"),
]


def harmonic_fields(points: np.ndarray) -> np.ndarray:
    """Three fields harmonic for the continuous and the 7-point discrete Laplacian."""
    x, y, z = points[..., 0], points[..., 1], points[..., 2]
    return np.stack([0.3 * x - 0.2 * y + 0.5 * z + 0.1, x * x - y * y, x * y * z + x * z], axis=-1)


def shell_problem(shape=(14, 12, 10), spacing=0.1):
    """Nodes on the faces of an inner box fixed; the box interior is a pure Dirichlet problem."""
    lattice = Lattice(np.array([-0.6, -0.5, -0.4]), spacing, shape)
    exact = harmonic_fields(lattice.node_positions())
    shell = np.zeros(shape, dtype=bool)
    shell[2:-2, 2:-2, 2:-2] = True
    interior = np.zeros(shape, dtype=bool)
    interior[3:-3, 3:-3, 3:-3] = True
    shell &= ~interior
    return lattice, exact, shell, interior


# ------------------------------------------------------------------------- lattice
def test_enclosing_lattice_covers_points_with_padding():
    rng = np.random.default_rng(3)
    cloud = rng.normal(size=(200, 3)) * [2.0, 1.0, 0.3]
    box = np.array([[5.0, -1.0, 0.0], [6.0, 0.0, 0.5]])
    lattice = Lattice.enclosing([cloud, box], spacing=0.07, padding=0.2)
    low = np.minimum(cloud.min(axis=0), box[0])
    high = np.maximum(cloud.max(axis=0), box[1])
    assert np.all(lattice.origin <= low - 0.2 + 1e-12)
    assert np.all(lattice.upper >= high + 0.2 - 1e-12)
    assert np.all(lattice.upper - lattice.origin < high - low + 0.4 + 0.07 + 1e-12)  # at most one cell of slack
    np.testing.assert_allclose(lattice.node_positions()[-1, -1, -1], lattice.upper)
    assert lattice.contains(cloud).all()


def test_lattice_node_limit_and_bad_spacing():
    with pytest.raises(ValueError, match=r"max_lattice_nodes"):
        Lattice.enclosing([np.zeros((1, 3)), np.ones((1, 3))], spacing=0.01, padding=0.0, max_nodes=1000)
    with pytest.raises(ValueError, match="positive"):
        Lattice.enclosing([np.zeros((2, 3))], spacing=0.0, padding=0.1)
    with pytest.raises(ValueError, match="no points"):
        Lattice.enclosing([np.empty((0, 3))], spacing=0.1, padding=0.1)


def test_lattice_coarser_than_channel_is_refused():
    check_spacing_resolves_channel(0.05, 0.3)
    with pytest.raises(ValueError, match=r"lattice_spacing 0\.4 .* 0\.3 m wide"):
        check_spacing_resolves_channel(0.4, 0.3)


# -------------------------------------------------------------- correspondences
def test_nearest_assignment_averages_pairs_on_one_node():
    lattice = Lattice(np.zeros(3), 1.0, (4, 4, 4))
    p0 = np.array([[1.1, 1.9, 0.2], [0.8, 2.2, -0.1 + 0.1], [3.0, 3.0, 3.0]])
    d = np.array([[1.0, 0.0, 0.0], [3.0, 2.0, -1.0], [0.5, 0.5, 0.5]])
    mask, values = assign_correspondences(lattice, p0, p0 + d, "nearest")
    assert mask.sum() == 2
    np.testing.assert_allclose(values[1, 2, 0], [2.0, 1.0, -0.5])
    np.testing.assert_allclose(values[3, 3, 3], [0.5, 0.5, 0.5])
    assert np.all(values[~mask] == 0.0)


def test_trilinear_splat_matches_brute_force_weights():
    rng = np.random.default_rng(5)
    lattice = Lattice(np.array([0.5, -1.0, 2.0]), 0.25, (5, 6, 4))
    p0 = lattice.origin + rng.uniform(0, 1, (40, 3)) * (lattice.upper - lattice.origin)
    d = rng.normal(size=(40, 3))
    mask, values = assign_correspondences(lattice, p0, p0 + d, "trilinear")
    # brute force: every node's weight from every pair by the hat function
    nodes = lattice.node_positions().reshape(-1, 3)
    hat = np.clip(1.0 - np.abs(nodes[:, None, :] - p0[None, :, :]) / lattice.spacing, 0.0, None).prod(axis=2)
    total = hat.sum(axis=1)
    expected_mask = total > 0
    expected = np.zeros((len(nodes), 3))
    expected[expected_mask] = (hat @ d)[expected_mask] / total[expected_mask, None]
    np.testing.assert_array_equal(mask.ravel(), expected_mask)
    np.testing.assert_allclose(values.reshape(-1, 3), expected, atol=1e-12)


def test_trilinear_pair_on_a_node_fixes_only_that_node():
    lattice = Lattice(np.zeros(3), 0.5, (4, 4, 4))
    p0 = np.array([[0.5, 1.0, 1.5]])
    mask, values = assign_correspondences(lattice, p0, p0 + [0.1, 0.2, 0.3], "trilinear")
    assert mask.sum() == 1 and mask[1, 2, 3]
    np.testing.assert_allclose(values[1, 2, 3], [0.1, 0.2, 0.3])


def test_bad_correspondences_give_clear_errors():
    lattice = Lattice(np.zeros(3), 1.0, (3, 3, 3))
    with pytest.raises(ValueError, match="no correspondences"):
        assign_correspondences(lattice, np.empty((0, 3)), np.empty((0, 3)))
    outside = np.array([[1.0, 1.0, 1.0], [2.5, 1.0, 1.0], [-0.5, 3.0, 1.0]])
    with pytest.raises(ValueError, match=r"2 of 3 correspondence point\(s\) lie outside the lattice box \[0, 0, 0\] \.\. \[2, 2, 2\]"):
        assign_correspondences(lattice, outside, outside)
    nan = np.ones((4, 3))
    nan[2, 1] = np.nan
    with pytest.raises(ValueError, match=r"NaN or inf, at pair index\(es\) 2"):
        assign_correspondences(lattice, np.ones((4, 3)), nan)
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        assign_correspondences(lattice, np.ones((4, 3)), np.ones((3, 3)))
    with pytest.raises(ValueError, match="splat mode"):
        assign_correspondences(lattice, np.ones((1, 3)), np.ones((1, 3)), "cubic")


def test_correspondence_csv_round_trip_and_errors(tmp_path):
    good = tmp_path / "pairs.csv"
    good.write_text("# made by hand\nx0,y0,z0,x1,y1,z1\n0,0,0,1,0,0\n1,2,3,1,2,4.5\n")
    p0, p1 = read_correspondence_csv(good)
    np.testing.assert_array_equal(p0, [[0, 0, 0], [1, 2, 3]])
    np.testing.assert_array_equal(p1, [[1, 0, 0], [1, 2, 4.5]])

    nan_rows = tmp_path / "nan.csv"
    nan_rows.write_text("x0,y0,z0,x1,y1,z1\n0,0,0,1,0,0\n1,nan,3,1,2,4\n1,2,3,1,2,4\n0,0,0,x,0,0\n0,0,0,,0,0\n")
    with pytest.raises(ValueError, match=r"3 row\(s\) hold NaN.*data row\(s\) 2, 4, 5"):
        read_correspondence_csv(nan_rows)
    missing = tmp_path / "missing.csv"
    missing.write_text("x0,y0,z0,x1,y1\n0,0,0,1,0\n")
    with pytest.raises(ValueError, match="missing column.*z1"):
        read_correspondence_csv(missing)
    header_only = tmp_path / "header.csv"
    header_only.write_text("x0,y0,z0,x1,y1,z1\n")
    with pytest.raises(ValueError, match="no correspondences"):
        read_correspondence_csv(header_only)
    empty = tmp_path / "empty.csv"
    empty.write_text("")
    with pytest.raises(ValueError, match="no correspondences"):
        read_correspondence_csv(empty)
    with pytest.raises(FileNotFoundError):
        read_correspondence_csv(tmp_path / "absent.csv")


# ------------------------------------------------------------------- Laplace solve
@pytest.mark.parametrize("solver, preconditioner", SOLVER_CASES)
def test_closed_shell_reproduces_harmonic_fields(solver, preconditioner):
    lattice, exact, shell, interior = shell_problem()
    values = np.where(shell[..., None], exact, 0.0)
    stats = {}
    field = solve_laplace(lattice, shell, values, solver, tol=1e-13, max_iterations=5000,
                          preconditioner=preconditioner, stats=stats)
    scale = np.abs(exact[interior]).max(axis=0)
    np.testing.assert_allclose(field[interior], exact[interior], atol=1e-9 * scale.max())
    np.testing.assert_array_equal(field[shell], exact[shell])  # fixed nodes are kept exactly
    assert stats["n_fixed"] == shell.sum() and stats["n_free"] == lattice.n_nodes - shell.sum()


def test_neumann_faces_have_zero_normal_derivative():
    """Dirichlet data on an interior plane; the normal derivative at the outer faces -> 0 as h -> 0.

    Away from the faces the solution varies with O(1) gradient; the one-sided second-order
    difference at the faces must be small against it and shrink at second order with refinement.
    """
    errors = []
    for cells in (8, 16, 32):
        spacing = 1.0 / cells
        lattice = Lattice(np.zeros(3), spacing, (cells + 1, cells + 1, cells // 2 + 1))
        nodes = lattice.node_positions()
        x, y = nodes[..., 0], nodes[..., 1]
        mask = np.zeros(lattice.shape, dtype=bool)
        mask[:, cells // 4, :] = True  # a plane y = 1/4 of varying values
        values = np.zeros(lattice.shape + (3,))
        values[..., 0] = np.cos(np.pi * x) * mask  # satisfies dv/dx = 0 at x = 0 and 1
        values[..., 1] = 1.0 * mask
        field = solve_laplace(lattice, mask, values, "direct")
        v = field[..., 0]
        # y = 1 face and z faces: second-order one-sided differences
        dy = (3 * v[:, -1, :] - 4 * v[:, -2, :] + v[:, -3, :]) / (2 * spacing)
        dz = (-3 * v[:, :, 0] + 4 * v[:, :, 1] - v[:, :, 2]) / (2 * spacing)
        dx = (-3 * v[0] + 4 * v[1] - v[2]) / (2 * spacing)
        gradient_scale = np.abs(np.diff(v, axis=1)).max() / spacing
        errors.append(max(np.abs(dy).max(), np.abs(dz).max(), np.abs(dx[:, cells // 4 + 1:]).max()) / gradient_scale)
        np.testing.assert_allclose(field[..., 1], 1.0, atol=1e-12)  # constant data -> constant field
    # The mirror condition is second-order: errors fall ~8x per halving here; a plain graph
    # Laplacian at the faces (first order) would only halve them and stay above 1e-2.
    assert errors[-1] < 1e-3
    assert errors[0] / errors[1] > 3 and errors[1] / errors[2] > 3


def test_no_fixed_node_is_an_error():
    lattice = Lattice(np.zeros(3), 1.0, (3, 3, 3))
    with pytest.raises(ValueError, match="no lattice node is fixed"):
        solve_laplace(lattice, np.zeros(lattice.shape, bool), np.zeros(lattice.shape + (3,)))


def test_direct_solver_size_guard():
    lattice = Lattice(np.zeros(3), 1.0, (6, 6, 6))
    mask = np.zeros(lattice.shape, bool)
    mask[0, 0, 0] = True
    with pytest.raises(ValueError, match="direct_max_unknowns"):
        solve_laplace(lattice, mask, np.zeros(lattice.shape + (3,)), "direct", direct_max_unknowns=100)


def test_cg_iteration_limit_gives_clear_error():
    lattice, exact, shell, _ = shell_problem()
    with pytest.raises(ValueError, match=r"cg_max_iterations = 2 .*still falling steadily: raise"):
        solve_laplace(lattice, shell, np.where(shell[..., None], exact, 0), "cg", tol=1e-14,
                      max_iterations=2, preconditioner="jacobi")


def test_cg_failure_advice_tells_stagnation_from_slow_convergence():
    from riverstudy.deform.field.laplace import cg_failure_advice

    steady = list(0.5 ** np.arange(1, 41))  # halves each iteration: 1e-12 at about 40 + 0.1
    advice = cg_failure_advice(steady, 1e-14)
    assert "raise method_a.cg_max_iterations (about 47 " in advice
    stalled = list(np.r_[0.5 ** np.arange(1, 11), np.full(30, 1e-3)])
    advice = cg_failure_advice(stalled, 1e-14)
    assert "stagnated" in advice and "would not help" in advice and "raise" not in advice


@pytest.mark.parametrize("solver, preconditioner", SOLVER_CASES)
@pytest.mark.parametrize("pairs", [300, 1000, 3000])
def test_trilinear_splat_recovers_a_translation_with_every_solver(solver, preconditioner, pairs):
    """A pure translation is harmonic: every node must get it. CG + multigrid used to stop with
    'Factor is exactly singular' on trilinear splats (a rank-deficient coarse space)."""
    rng = np.random.default_rng(0)  # with 1000 pairs, 7 of seeds 0-7 hit the singular coarse space
    lattice = Lattice(np.zeros(3), 0.1, (33, 25, 17))
    p0 = rng.uniform(lattice.origin, lattice.upper, size=(pairs, 3))
    shift = np.array([0.3, -0.1, 0.05])
    mask, values = assign_correspondences(lattice, p0, p0 + shift, splat="trilinear")
    field = solve_laplace(lattice, mask, values, solver, tol=1e-12, preconditioner=preconditioner)
    np.testing.assert_allclose(field, np.broadcast_to(shift, field.shape), atol=1e-9)


# ------------------------------------------------------------------- interpolation
def test_interpolation_matches_scipy_and_linear_fields_exactly():
    rng = np.random.default_rng(7)
    lattice = Lattice(np.array([1.0, -2.0, 0.5]), 0.2, (7, 5, 6))
    field = rng.normal(size=lattice.shape + (3,))
    points = lattice.origin + rng.uniform(0, 1, (300, 3)) * (lattice.upper - lattice.origin)
    displacement, gradient, clamped = interpolate(field, lattice, points)
    axes = [lattice.origin[a] + lattice.spacing * np.arange(lattice.shape[a]) for a in range(3)]
    np.testing.assert_allclose(displacement, RegularGridInterpolator(axes, field)(points), atol=1e-12)
    assert not clamped.any()
    # gradient of the interpolant by central differences (points stay inside their cell)
    step = 1e-6
    for axis in range(3):
        shift = np.zeros(3)
        shift[axis] = step
        plus, _, _ = interpolate(field, lattice, points + shift)
        minus, _, _ = interpolate(field, lattice, points - shift)
        np.testing.assert_allclose(gradient[:, :, axis], (plus - minus) / (2 * step), atol=1e-5)

    matrix = rng.normal(size=(3, 3))
    linear = lattice.node_positions() @ matrix.T + [0.1, 0.2, 0.3]
    displacement, gradient, _ = interpolate(linear, lattice, points)
    np.testing.assert_allclose(displacement, points @ matrix.T + [0.1, 0.2, 0.3], atol=1e-12)
    np.testing.assert_allclose(gradient, np.broadcast_to(matrix, gradient.shape), atol=1e-11)


def test_points_outside_are_clamped_and_flagged():
    lattice = Lattice(np.zeros(3), 0.5, (3, 3, 3))
    matrix = np.diag([1.0, 2.0, 3.0])
    field = lattice.node_positions() @ matrix.T
    points = np.array([[0.5, 0.5, 0.5], [1.5, 0.5, 0.5], [-2.0, 0.25, 3.0], [1.0, 1.0, 1.0]])
    displacement, gradient, clamped = interpolate(field, lattice, points)
    np.testing.assert_array_equal(clamped, [False, True, True, False])
    np.testing.assert_allclose(displacement[1], [1.0, 1.0, 1.5])  # value at (1.0, 0.5, 0.5)
    np.testing.assert_allclose(displacement[2], [0.0, 0.5, 3.0])  # value at (0.0, 0.25, 1.0)
    # constant extension: no derivative along a clamped axis
    np.testing.assert_allclose(gradient[1], np.diag([0.0, 2.0, 3.0]))
    np.testing.assert_allclose(gradient[2], np.diag([0.0, 2.0, 0.0]))
    np.testing.assert_allclose(gradient[3], matrix)  # the upper face is inside, not clamped


# ------------------------------------------------------------------------- apply
def test_linear_field_maps_velocities_and_volume():
    rng = np.random.default_rng(9)
    lattice = Lattice(np.zeros(3), 0.25, (5, 5, 5))
    gradient = 0.1 * rng.normal(size=(3, 3))
    field = lattice.node_positions() @ gradient.T
    positions = rng.uniform(0.0, 1.0, (50, 3))
    velocities = rng.normal(size=(50, 3))
    moved = deform_frame(field, lattice, positions, velocities)
    jacobian = np.eye(3) + gradient
    np.testing.assert_allclose(moved.positions, positions @ jacobian.T, atol=1e-12)
    np.testing.assert_allclose(moved.velocities, velocities @ jacobian.T, atol=1e-12)
    np.testing.assert_allclose(moved.volume_change, np.linalg.det(jacobian) - 1.0, atol=1e-12)


def test_zero_deformation_leaves_particles_bit_for_bit():
    rng = np.random.default_rng(13)
    lattice = Lattice(np.array([-1.0, -1.0, -1.0]), 0.2, (11, 11, 11))
    p0 = rng.uniform(-0.9, 0.9, (30, 3))
    positions = rng.uniform(-1.5, 1.5, (500, 3))  # some outside: clamped, still unchanged
    velocities = rng.normal(size=(500, 3))
    for splat in ("nearest", "trilinear"):
        mask, values = assign_correspondences(lattice, p0, p0.copy(), splat)
        for solver in ("direct", "cg"):
            field = solve_laplace(lattice, mask, values, solver)
            moved = deform_frame(field, lattice, positions, velocities)
            np.testing.assert_array_equal(moved.positions, positions)
            np.testing.assert_array_equal(moved.velocities, velocities)
            np.testing.assert_array_equal(moved.volume_change, 0.0)
            assert moved.clamped.sum() == np.sum(~lattice.contains(positions)) > 0


TRANSLATION = np.array([0.05, -0.03, 0.02])


@pytest.mark.parametrize("splat", ["nearest", "trilinear"])
def test_pure_translation_gives_uniform_field_and_rigid_motion(splat):
    rng = np.random.default_rng(4)
    lattice = Lattice(np.zeros(3), 0.1, (16, 10, 8))
    p0 = rng.uniform(0.2, 0.6, (60, 3))
    mask, values = assign_correspondences(lattice, p0, p0 + TRANSLATION, splat)
    field = solve_laplace(lattice, mask, values, "cg", tol=1e-13)
    np.testing.assert_allclose(field.reshape(-1, 3), np.broadcast_to(TRANSLATION, (lattice.n_nodes, 3)), atol=1e-12)
    positions = rng.uniform(-0.2, 1.7, (2000, 3))  # inside and outside the lattice
    velocities = rng.normal(size=(2000, 3))
    moved = deform_frame(field, lattice, positions, velocities)
    np.testing.assert_allclose(moved.positions - positions, np.broadcast_to(TRANSLATION, positions.shape), atol=1e-12)
    np.testing.assert_allclose(moved.velocities, velocities, atol=1e-10)
    np.testing.assert_allclose(moved.volume_change, 0.0, atol=1e-10)


def test_translated_terrain_gives_uniform_field_within_correspondence_noise():
    """Sampled pairs of a shifted terrain carry the terrain's channel round-trip error; the
    discrete maximum principle bounds the field's deviation from the shift by that error."""
    config = validate_config({"study": {"name": "t"}, "terrain": {"length": 1.2, "width": 0.8, "channel_width": 0.24},
                              "deformations": {"shift": {"change": {"offset": TRANSLATION.tolist()}}}})
    base = terrain_from_config(config, "base")
    shifted = terrain_from_config(config, "shift")
    p0, p1 = sample_correspondences(base, shifted, 400, 0.1, np.random.default_rng(1))
    noise = np.abs(p1 - p0 - TRANSLATION).max(axis=0)
    assert noise.max() < 1e-6
    lattice = Lattice.enclosing([base.bounds(), shifted.bounds(), p0, p1], 0.05, 0.1)
    mask, values = assign_correspondences(lattice, p0, p1, "nearest")
    field = solve_laplace(lattice, mask, values, "cg", tol=1e-13)
    assert np.all(np.abs(field.reshape(-1, 3) - TRANSLATION) <= noise + 1e-12)
    positions = lattice.origin + np.random.default_rng(2).uniform(0, 1, (1000, 3)) * (lattice.upper - lattice.origin)
    moved = deform_frame(field, lattice, positions, np.zeros_like(positions))
    assert np.all(np.abs(moved.positions - positions - TRANSLATION) <= noise + 1e-12)


def test_summarize_statistics():
    values = np.arange(101, dtype=float)
    stats = summarize(values)
    assert stats["mean"] == 50 and stats["min"] == 0 and stats["max"] == 100
    assert stats["p1"] == pytest.approx(1.0) and stats["p99"] == pytest.approx(99.0)
    assert stats["std"] == pytest.approx(values.std())
    assert set(summarize(np.empty(0)).values()) == {None}


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_discrete_maximum_principle(seed):
    """Every free node is a weighted mean of its neighbours: no value beyond the fixed extremes."""
    rng = np.random.default_rng(seed)
    lattice = Lattice(np.zeros(3), 0.1, tuple(rng.integers(4, 12, 3)))
    mask = rng.uniform(size=lattice.shape) < 0.05
    mask.flat[rng.integers(lattice.n_nodes)] = True
    values = np.where(mask[..., None], rng.normal(size=lattice.shape + (3,)), 0.0)
    for solver in ("direct", "cg"):
        field = solve_laplace(lattice, mask, values, solver, tol=1e-13)
        low, high = values[mask].min(axis=0), values[mask].max(axis=0)
        assert np.all(field >= low - 1e-10) and np.all(field <= high + 1e-10)
