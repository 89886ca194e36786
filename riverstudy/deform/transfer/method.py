"""Method C (beyond the paper): carry the stored high-res water onto the low-res target, mass for mass.

Per frame, three steps on plain arrays:

1. **Mass-preserving correspondence.** Both particle sets are binned on the nodes of a regular
   lattice of spacing ``cell``: each particle's water body (its cube of side 2 r, volume
   V = (2 r)^3 of its set) is splatted trilinearly onto the nodes (``bin_particles``). The
   target's bin volumes are scaled to the reference's total, so the reference's water is what gets
   distributed, in the proportions of the target's. An optimal transport plan P between the two
   bin measures (squared distance cost) says where each reference bin's water goes; each bin's
   displacement is its plan-weighted barycentre: D_k = sum_l P_kl / a_k (y_l - c_k).
   ``exact`` (default): the network simplex (POT's ``ot.emd``): no blur, and the identity for
   identical measures; ``entropic``: POT's Sinkhorn, balanced or semi-relaxed (the target
   marginal penalised by KL with weight ``mass_relaxation``^2, so a local surplus stays local
   instead of shifting the whole river), debiased by the reference's transport onto itself so
   that identical sets give D = 0. ``benchmarks/transfer_solvers.py`` measured them: the
   balanced entropic plan is as accurate as the exact one and 8-18x slower, the semi-relaxed one
   does not follow a rigid motion of a few cells.
2. **Smooth in space.** The bin displacements are the constraints of method A's Laplace lattice
   (``riverstudy.deform.field``: ``assign_correspondences`` with the trilinear splat, then
   ``solve_laplace``) on the map's lattice, ``map_cells`` bins per node spacing; every reference
   particle moves by the trilinearly interpolated field (``deform_frame``), so neighbours stay
   neighbours and the high-res detail inside a map cell survives.
3. **Velocities.** u' = S_target(x') + (u - S_reference(x)): the target's large-scale velocity at
   the new position plus the reference's small-scale part. S is a normalised trilinear
   convolution at the scale ``velocity_split``: velocities are averaged onto the nodes of a
   lattice of that spacing (again A's ``assign_correspondences``) and interpolated back
   (A's ``interpolate``), divided by the interpolated occupancy so that the dry nodes beside the
   water do not pull the average towards zero. Where the target has no water within one split
   cell of x', the reference's own large-scale velocity is kept (counted as ``uncovered``).

Coherence in time (measured on the quick study, benchmarks/README.md): the carried water's jitter
came mostly from the particles flowing through a map that is rough at the scale of its nodes (the
exact plan's dither), little from the map's change at the plan frames. ``TimeKernel`` and
``SmoothedFields`` make every frame's field from the plans' (every ``plan_stride``-th frame) by a
local-linear fit in time with Gaussian weights (``time_sigma`` frames); ``smooth_in_space``
optionally smooths each plan's field (``space_sigma`` nodes); ``PathSmoother`` fits each particle's
displacement along its own path in time (``path_sigma`` frames). All three keep a map that is
constant, or linear in time or space, exactly.

Identical reference and target give back the reference bit for bit: the exact plan is the
identity, every D_k is 0 exactly (P_kk / a_k = 1 and y_k - c_k = 0), the all-zero constraints
give the zero field without a solve, A's ``deform_frame`` returns the inputs for a zero field,
and the two velocity convolutions are the same computation.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from riverstudy.budget import check_memory
from riverstudy.deform.field.laplace import solve_laplace
from riverstudy.deform.field.lattice import Lattice
from riverstudy.deform.field.method import assign_correspondences, corner_weights, deform_frame, interpolate
from riverstudy.io.ids import IdIndex  # a frame's ids sorted once, searched by the other frames
from riverstudy.sph.kernels import fluid_volume_of, spacing_of

SOLVERS = ("exact", "entropic")
# bytes per pair of bins while a plan is solved: cost matrix, plan, the solver's copies
PLAN_PAIR_BYTES = 48


@dataclass(frozen=True)
class TransferSettings:
    """The ``method_c`` config section, lengths in target (low-res) particle spacings or in cells,
    and the Laplace solve's knobs, which are method A's (``method_a``: the same solver on the same
    kind of lattice)."""

    cell: float  # transport bin spacing, in target spacings
    map_cells: int  # the map's lattice spacing, in cells
    lattice_padding: float  # the lattice extends this far beyond the particles, in cells
    solver: str  # "exact" | "entropic"
    blur: float  # entropic only: regularisation length, in cells (reg = blur^2 cells^2)
    mass_relaxation: float | None  # entropic only: semi-relaxed target marginal, in cells; None = balanced
    max_iterations: int  # entropic only: Sinkhorn iterations at most
    tolerance: float  # entropic only: Sinkhorn stop threshold
    plan_stride: int  # a plan every this many frames (and the last)
    passes: int  # transports per plan frame: the carried water carried onto the target again, passes - 1 times
    time_sigma: float  # Gaussian width of the local-linear fit in time over the plans' fields, in frames
    space_sigma: float  # Gaussian width of each plan's field's smoothing, in map lattice nodes
    path_sigma: float  # Gaussian width of the local-linear fit of each particle's displacement along its path, in frames
    velocity_split: float  # scale separating large-scale from small-scale velocity, in target spacings
    map_tolerance: float | None  # the map's cg stop (relative residual); None = method A's cg_tolerance
    laplace_solver: str
    cg_preconditioner: str
    cg_tolerance: float
    cg_max_iterations: int
    direct_max_unknowns: int

    @classmethod
    def from_config(cls, method_c: dict, method_a: dict) -> "TransferSettings":
        m = method_c
        relaxation = m["mass_relaxation"]
        return cls(
            cell=float(m["cell"]), map_cells=int(m["map_cells"]), lattice_padding=float(m["lattice_padding"]), solver=m["solver"],
            blur=float(m["blur"]), mass_relaxation=None if relaxation is None else float(relaxation),
            max_iterations=int(m["max_iterations"]), tolerance=float(m["tolerance"]),
            plan_stride=int(m["plan_stride"]), passes=int(m["passes"]), time_sigma=float(m["time_sigma"]),
            space_sigma=float(m["space_sigma"]), path_sigma=float(m["path_sigma"]), velocity_split=float(m["velocity_split"]),
            map_tolerance=None if m["map_tolerance"] is None else float(m["map_tolerance"]),
            laplace_solver=method_a["solver"], cg_preconditioner=method_a["cg_preconditioner"],
            cg_tolerance=float(method_a["cg_tolerance"]), cg_max_iterations=int(method_a["cg_max_iterations"]),
            direct_max_unknowns=int(method_a["direct_max_unknowns"]),
        )

    @classmethod
    def defaults(cls, method_a: dict | None = None, **keys) -> "TransferSettings":
        """The config's ``method_c`` (schema defaults) with ``keys`` overridden and validated; the
        Laplace knobs from the config's ``method_a`` (``method_a``: its keys to override)."""
        from riverstudy.config import default_config

        config = default_config({"method_c": keys, "method_a": method_a or {}})
        return cls.from_config(config["method_c"], config["method_a"])

    @property
    def laplace_tolerance(self) -> float:
        """The cg stop of the map's Laplace solve: ``map_tolerance``, else method A's."""
        return self.cg_tolerance if self.map_tolerance is None else self.map_tolerance

    def lengths(self, target_radius: float) -> "TransferLengths":
        """The settings' lengths in metres for a target of particle radius ``target_radius``."""
        spacing = spacing_of(target_radius)
        cell = self.cell * spacing
        return TransferLengths(cell=cell, map_spacing=self.map_cells * cell, padding=self.lattice_padding * cell,
                               velocity_split=self.velocity_split * spacing)


@dataclass(frozen=True)
class TransferLengths:
    cell: float  # [m]
    map_spacing: float  # [m]
    padding: float  # [m]
    velocity_split: float  # [m]


@dataclass(frozen=True)
class Bins:
    """A particle set's volume on the lattice nodes it reaches: the nodes, their volumes, their positions."""

    nodes: np.ndarray  # (K,) flat node index
    volumes: np.ndarray  # (K,) [m^3]
    centroids: np.ndarray  # (K, 3) node positions

    def __len__(self) -> int:
        return len(self.nodes)


# A particle of radius r stands for the cube of water of side 2 r around it (its volume (2 r)^3):
# its volume is deposited from the centres of that cube's 8 half-size sub-cubes, so the binned
# measure is the water body, not the cloud of particle centres (which lies r inside the water's
# surface: a low-res cloud is thinner than a high-res one by 2 (r_low - r_high) across every
# dimension, and carrying the reference onto it squeezed the tiny study's water by 40 %).
SUB_CUBE_OFFSETS = np.array(list(np.ndindex(2, 2, 2)), dtype=np.float64) - 0.5  # (8, 3) of +-1/2, times r


def bin_particles(lattice: Lattice, positions: np.ndarray, particle_radius: float) -> Bins:
    """The water body of the particles (radius ``particle_radius``) as volumes on the lattice nodes:
    each particle's cube (``SUB_CUBE_OFFSETS``) splatted trilinearly onto the 8 corners of the cells
    it reaches (A's ``corner_weights``). A uniform water body gives equal volumes on its interior
    nodes, so the measure carries no binning noise and a sub-cell shift moves volume between
    neighbouring nodes (counting particles per node left the rigid test at half a target spacing)."""
    positions = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    radius = float(particle_radius)
    points = (positions[:, None, :] + radius * SUB_CUBE_OFFSETS[None, :, :]).reshape(-1, 3)
    inside = lattice.contains(points)
    if not inside.all():
        raise ValueError(f"{int((~inside).sum())} of {len(points)} particle cube point(s) lie outside the transfer "
                         f"lattice box {lattice.describe_box()}; enlarge method_c.lattice_padding")
    flat, weights, _ = corner_weights(lattice, points)
    nodes, inverse = np.unique(flat, return_inverse=True)
    volumes = np.bincount(inverse, weights=weights, minlength=len(nodes)) * (fluid_volume_of(radius) / 8.0)
    index = np.stack(np.unravel_index(nodes, lattice.shape), axis=1)
    return Bins(nodes, volumes, lattice.origin + lattice.spacing * index)


def transport_plan(reference: Bins, target: Bins, cell: float, settings: TransferSettings) -> tuple[np.ndarray, dict]:
    """The plan (K_ref, K_tgt) between the two bin measures, both normalised to total 1 (the
    target's scaled to the reference's total), with the solver's statistics."""
    import ot  # POT: imported where the plan is solved, not by every importer of the settings

    a = reference.volumes / reference.volumes.sum()
    b = target.volumes / target.volumes.sum()
    cost = ot.dist(reference.centroids, target.centroids) / cell**2  # squared distance in cells^2
    if settings.solver == "exact":
        plan, log = ot.emd(a, b, cost, log=True)
        return plan, {"solver": "exact", "cost": float(log["cost"]), "warning": log["warning"]}
    if settings.solver != "entropic":
        raise ValueError(f"method_c.solver {settings.solver!r} is not allowed; allowed: {', '.join(SOLVERS)}")
    relaxation = float("inf") if settings.mass_relaxation is None else settings.mass_relaxation**2
    plan, log = ot.unbalanced.sinkhorn_unbalanced(a, b, cost, settings.blur**2, (float("inf"), relaxation),
                                                  method="sinkhorn", numItermax=settings.max_iterations,
                                                  stopThr=settings.tolerance, log=True)
    return plan, {"solver": "entropic", "iterations": len(log["err"]), "error": float(log["err"][-1])}


def barycentric_displacements(reference: Bins, target: Bins, plan: np.ndarray) -> np.ndarray:
    """D_k = sum_l P_kl / a_k (y_l - c_k), written on differences so a diagonal plan between equal
    centroids gives exactly 0."""
    rows = plan.sum(axis=1)
    weights = np.divide(plan, rows[:, None], out=np.zeros_like(plan), where=rows[:, None] > 0)
    return (weights @ target.centroids) - weights.sum(axis=1)[:, None] * reference.centroids


def same_bins(first: Bins, second: Bins) -> bool:
    return (np.array_equal(first.nodes, second.nodes) and np.array_equal(first.volumes, second.volumes)
            and np.array_equal(first.centroids, second.centroids))


def bin_displacements(reference: Bins, target: Bins, cell: float, settings: TransferSettings) -> tuple[np.ndarray, dict]:
    """Each reference bin's displacement (K_ref, 3) and the solve's statistics; the entropic plan's
    blur (which pulls every barycentre towards the cloud's middle) is removed by subtracting the
    reference's barycentric displacement onto itself."""
    plan, stats = transport_plan(reference, target, cell, settings)
    displacement = barycentric_displacements(reference, target, plan)
    if settings.solver == "entropic":
        if same_bins(reference, target):  # the self-transport is this very plan: not solved twice
            self_plan, self_stats = plan, stats
        else:
            self_plan, self_stats = transport_plan(reference, reference, cell, settings)
        displacement = displacement - barycentric_displacements(reference, reference, self_plan)
        stats["self_iterations"] = self_stats["iterations"]
    stats["bins"] = [len(reference), len(target)]
    stats["plan_mass"] = float(plan.sum())
    return displacement, stats


def displacement_field(lattice: Lattice, reference: Bins, displacement: np.ndarray,
                       settings: TransferSettings) -> tuple[np.ndarray, dict]:
    """Method A's Laplace field on ``lattice`` with the bin displacements (at the bin centroids,
    trilinear splat) as its fixed values; the zero field, without a solve, when they are all zero."""
    if not np.any(displacement):
        return np.zeros(lattice.shape + (3,)), {"n_fixed": 0, "solved": False}
    fixed, values = assign_correspondences(lattice, reference.centroids, reference.centroids + displacement,
                                           splat="trilinear")
    stats: dict = {}
    field = solve_laplace(lattice, fixed, values, solver=settings.laplace_solver, tol=settings.laplace_tolerance,
                          max_iterations=settings.cg_max_iterations, preconditioner=settings.cg_preconditioner,
                          direct_max_unknowns=settings.direct_max_unknowns, stats=stats)
    return field, dict(stats, solved=True)


def refined(lattice: Lattice, factor: int) -> Lattice:
    """The lattice with ``factor`` times as many cells per axis over the same box."""
    return Lattice(lattice.origin, lattice.spacing / factor, tuple((n - 1) * factor + 1 for n in lattice.shape))


def frame_field(lattice: Lattice, reference_positions: np.ndarray, reference_radius: float,
                target_positions: np.ndarray, target_radius: float,
                settings: TransferSettings, memory_budget_mb: float | None = None) -> tuple[np.ndarray, dict]:
    """Steps 1 and 2 for one frame: the displacement field (nx, ny, nz, 3) on the map's ``lattice``
    carrying the reference's water onto the target's, and its statistics. The transport bins are
    the nodes of ``lattice`` refined ``settings.map_cells`` times; their displacements, splatted
    onto the map's coarser nodes, average over the plan's dithering (a discrete plan sends some
    nodes to the floor and others to the ceiling of a sub-cell shift: right on average, half a
    cell off each). An empty set on either side gives the zero field (nothing to carry, or nowhere
    to go). A plan needing more than ``memory_budget_mb`` (study.memory_budget_mb) is refused."""
    if len(reference_positions) == 0 or len(target_positions) == 0:
        return np.zeros(lattice.shape + (3,)), {"empty": True}
    bins_lattice = refined(lattice, settings.map_cells)
    reference = bin_particles(bins_lattice, reference_positions, reference_radius)
    target = bin_particles(bins_lattice, target_positions, target_radius)
    check_memory(f"method C's transport plan between {len(reference)} and {len(target)} bins",
                 len(reference) * len(target) * PLAN_PAIR_BYTES, memory_budget_mb, "raise method_c.cell")
    displacement, stats = bin_displacements(reference, target, bins_lattice.spacing, settings)
    field, laplace_stats = displacement_field(lattice, reference, displacement, settings)
    if settings.passes > 1:
        field, laplace_stats, stats["passes"] = further_passes(lattice, bins_lattice, reference, field,
                                                               reference_positions, reference_radius, target, settings)
    return smooth_in_space(field, settings.space_sigma), dict(stats, laplace=laplace_stats)


def further_passes(lattice: Lattice, bins_lattice: Lattice, reference: Bins, field: np.ndarray,
                   reference_positions: np.ndarray, reference_radius: float, target: Bins,
                   settings: TransferSettings) -> tuple[np.ndarray, dict, list[dict]]:
    """Passes 2 to ``settings.passes`` of one plan frame: the water the first pass's ``field`` carried
    is binned and carried onto ``target`` again, each time by a new plan and map. A barycentric map
    pulls a bin whose water the plan splits between several target bins to the mean of them, which
    narrows the water where the plan splits most, at its shallow edges (benchmarks/README.md, "Why
    method C's water is narrower"); each pass takes back part of what the one before pulled in. The
    result is one field again: the reference bins followed through every pass (each moved by each
    pass's field at its position), their summed displacements the constraints of one map on
    ``lattice``, so the fit in time and along the paths works on it as on a single pass's field.
    Returns the field, its map's statistics and each further pass's plan statistics."""
    positions = np.asarray(reference_positions, dtype=np.float64) + interpolate(field, lattice, reference_positions)[0]
    followed = reference.centroids + interpolate(field, lattice, reference.centroids)[0]
    passes = []
    for _ in range(settings.passes - 1):
        carried = bin_particles(bins_lattice, positions, reference_radius)
        displacement, stats = bin_displacements(carried, target, bins_lattice.spacing, settings)
        step, _ = displacement_field(lattice, carried, displacement, settings)
        positions = positions + interpolate(step, lattice, positions)[0]
        followed = followed + interpolate(step, lattice, followed)[0]
        passes.append({key: stats[key] for key in ("cost", "bins") if key in stats})
    field, laplace_stats = displacement_field(lattice, reference, followed - reference.centroids, settings)
    return field, laplace_stats, passes


# the spatial Gaussian is cut at this many sigma (scipy's default)
SPACE_SUPPORT = 4.0


def smooth_in_space(field: np.ndarray, sigma: float) -> np.ndarray:
    """The field (nx, ny, nz, 3) convolved with a Gaussian of ``sigma`` nodes per axis; 0: unchanged.

    Why: the exact plan's displacements dither by about a cell from node to node, and a particle
    moving through the trilinear field picks up the change of its gradient at every cell face as a
    jump of its velocity: the carried water flickers although each frame's map is right on average.
    The field is extended beyond the lattice by odd reflection (f(-x) = 2 f(0) - f(x)), so a
    constant or linear field (a rigid shift, a uniform stretch) is left as it is, to rounding."""
    if sigma <= 0 or not np.any(field):
        return field
    from scipy.ndimage import gaussian_filter

    pad = int(np.ceil(SPACE_SUPPORT * sigma))
    widths = [(pad, pad)] * 3 + [(0, 0)]
    extended = np.pad(field, widths, mode="reflect", reflect_type="odd")
    smoothed = gaussian_filter(extended, sigma=(sigma, sigma, sigma, 0), mode="nearest", truncate=SPACE_SUPPORT)
    inner = tuple(slice(w[0], w[0] + n) for w, n in zip(widths[:3], field.shape[:3]))
    return smoothed[inner]


# --------------------------------------------------------------------- velocities
def velocity_lattice(point_sets, split: float) -> Lattice:
    """The lattice of the velocity split: spacing ``split``, one cell of padding around the points."""
    return Lattice.enclosing(point_sets, split, split)


def large_scale_velocity(lattice: Lattice, positions: np.ndarray, velocities: np.ndarray,
                         at: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The velocities of the set (``positions``, ``velocities``) convolved at the lattice's scale and
    evaluated ``at`` points: (M, 3) values and an (M,) mask of points with water of the set within
    a cell (elsewhere the value is NaN)."""
    at = np.asarray(at, dtype=np.float64).reshape(-1, 3)
    if len(positions) == 0:
        return np.full((len(at), 3), np.nan), np.zeros(len(at), dtype=bool)
    # A's correspondence splat averages p1 - p0 onto the nodes with trilinear weights: given
    # p0 = x and p1 = x + u, it averages the velocities.
    occupied, node_mean = assign_correspondences(lattice, positions, positions + velocities, splat="trilinear")
    occupancy = np.repeat(occupied[..., None], 3, axis=-1).astype(np.float64)
    total, _, _ = interpolate(node_mean, lattice, at)
    weight, _, _ = interpolate(occupancy, lattice, at)
    covered = weight[:, 0] > 0.0
    values = np.full((len(at), 3), np.nan)
    values[covered] = total[covered] / weight[covered]
    return values, covered


@dataclass(frozen=True)
class TransferredParticles:
    positions: np.ndarray  # (N, 3)
    velocities: np.ndarray  # (N, 3)
    volume_change: np.ndarray  # (N,) det(I + grad d) - 1 of the map
    uncovered: int  # particles whose new position has no target water within a split cell


def carry(field: np.ndarray, lattice: Lattice, reference_positions: np.ndarray, reference_velocities: np.ndarray,
          target_positions: np.ndarray, target_velocities: np.ndarray, split: float) -> TransferredParticles:
    """Step 3: move the reference particles by ``field`` and give them the target's large-scale
    velocity at their new positions plus their own small-scale velocity (scale ``split`` [m])."""
    moved = deform_frame(field, lattice, reference_positions, reference_velocities)
    velocities = np.asarray(reference_velocities, dtype=np.float64)
    if len(velocities) == 0:
        return TransferredParticles(moved.positions, moved.velocities, moved.volume_change, 0)
    split_lattice = velocity_lattice([reference_positions, moved.positions, target_positions], split)
    own, _ = large_scale_velocity(split_lattice, reference_positions, velocities, reference_positions)
    new, covered = large_scale_velocity(split_lattice, target_positions, target_velocities, moved.positions)
    large = np.where(covered[:, None], new, own)
    # u + (S_t(x') - S_r(x)): the same value as S_t(x') + (u - S_r(x)), written so that equal
    # large scales return u bit for bit
    return TransferredParticles(moved.positions, velocities + (large - own), moved.volume_change,
                                int(np.count_nonzero(~covered)))


def transfer_lattice(point_sets, lengths: TransferLengths) -> Lattice:
    """The map's lattice covering ``point_sets`` (arrays (M, 3)) plus the padding."""
    return Lattice.enclosing(point_sets, lengths.map_spacing, lengths.padding)


def transfer(reference_positions: np.ndarray, reference_velocities: np.ndarray, reference_radius: float,
             target_positions: np.ndarray, target_velocities: np.ndarray, target_radius: float,
             settings: TransferSettings, lattice: Lattice | None = None) -> tuple[TransferredParticles, np.ndarray, dict]:
    """One frame, steps 1-3: (the carried particles, the field, its statistics). ``lattice``: the
    transport lattice (default: the one around both sets, ``transfer_lattice``)."""
    lengths = settings.lengths(target_radius)
    if lattice is None:
        lattice = transfer_lattice([reference_positions, target_positions], lengths)
    field, stats = frame_field(lattice, reference_positions, reference_radius, target_positions, target_radius,
                               settings)
    carried = carry(field, lattice, reference_positions, reference_velocities, target_positions, target_velocities,
                    lengths.velocity_split)
    return carried, field, stats


# ------------------------------------------------------------------------ time
def is_key_frame(index: int, frames: int, stride: int) -> bool:
    """Whether frame ``index`` of ``frames`` gets its own plan: every ``stride``-th frame and the last."""
    return index % stride == 0 or index == frames - 1


class TimeKernel:
    """Each frame's field as a weighted sum of the key frames' fields: local-linear regression in time
    with a Gaussian weight of ``sigma`` frames, over the key frames within ``TIME_SUPPORT`` sigma and
    the two key frames around the frame (so ``sigma`` 0 is linear interpolation between plans).

    A local-linear fit (not a plain weighted mean) reproduces a map that changes linearly in time
    exactly, at the sequence's ends too, so a steadily moving target is followed without lag; and the
    weights change smoothly with the frame, so the map has no kink at the plan frames (linear
    interpolation between plans puts the whole change of slope into one frame's second difference).
    Plans farther apart than about ``sigma`` leave the fit close to the piecewise-linear one.
    """

    def __init__(self, frames: int, stride: int, sigma: float):
        if frames < 1 or stride < 1 or not sigma >= 0:
            raise ValueError(f"a time kernel needs frames >= 1, stride >= 1 and sigma >= 0, got {frames}, {stride}, {sigma}")
        self.keys = np.array([i for i in range(frames) if is_key_frame(i, frames, stride)])
        self.sigma = float(sigma)
        self.reach = TIME_SUPPORT * self.sigma
        self.frames = frames

    def weights(self, frame: int) -> tuple[np.ndarray, np.ndarray]:
        """(positions in ``keys``, weights summing to 1) of the key fields making frame ``frame``'s field."""
        below = int(np.searchsorted(self.keys, frame, side="right")) - 1  # the key at or before the frame
        above = min(below + 1, len(self.keys) - 1) if self.keys[below] != frame else below
        near = np.flatnonzero(np.abs(self.keys - frame) <= self.reach)
        chosen = np.union1d(near, [below, above])
        offsets = (self.keys[chosen] - frame).astype(np.float64)
        if self.sigma > 0:
            kernel = np.exp(-0.5 * (offsets / self.sigma) ** 2)
        else:  # only the two around the frame: their line, i.e. linear interpolation
            kernel = np.isin(chosen, [below, above]).astype(np.float64)
        weights = local_linear_weights(offsets, kernel[:, None])[:, 0]
        keep = weights != 0.0
        return chosen[keep], weights[keep]

    def last_key_needed(self, frame: int) -> int:
        """Position in ``keys`` of the latest key field frame ``frame`` needs."""
        return int(self.weights(frame)[0].max())


# the Gaussian weights are cut at this many sigma (their weight there: exp(-4.5) = 1 %)
TIME_SUPPORT = 3.0


def local_linear_weights(offsets: np.ndarray, kernel: np.ndarray) -> np.ndarray:
    """Weights (K, M) giving, per column, the value at offset 0 of the line fitted to K samples at
    ``offsets`` (K,) by least squares with weights ``kernel`` (K, M) (0 where a sample is missing):
    w_k = kernel_k (S2 - offset_k S1) / (S0 S2 - S1^2), S_n = sum kernel offset^n. They sum to 1 and
    reproduce any linear function of the offset exactly; a column with samples at one offset only
    gets its kernel-weighted mean."""
    offsets = np.asarray(offsets, dtype=np.float64)[:, None]
    s0 = kernel.sum(axis=0)
    s1 = (kernel * offsets).sum(axis=0)
    s2 = (kernel * offsets * offsets).sum(axis=0)
    determinant = s0 * s2 - s1 * s1
    line = determinant > 1e-12 * s0 * np.maximum(s2, 1.0)
    weights = kernel / np.where(s0 > 0, s0, 1.0)
    safe = np.where(line, determinant, 1.0)
    return np.where(line, kernel * (s2 - offsets * s1) / safe, weights)


class PathSmoother:
    """Each carried particle's displacement smoothed along its own path in time: the local-linear fit
    (``local_linear_weights``), with Gaussian weights of ``sigma`` frames, to its displacements in the
    frames within ``TIME_SUPPORT`` sigma that hold it (paired by id).

    Why: the map is right on average but not smooth at the scale of its nodes (the plan's dither),
    and a particle flowing through it picks up that roughness as jitter of its path; the time fit of
    the map at fixed nodes cannot remove it (it is in space), smoothing the map in space also blurs
    the water's shape. Along the path, a displacement changing linearly in time is kept exactly.

    ``push(ids, displacement, payload)`` takes the next frame's particle ids, their displacements and
    anything to hand back with them, and returns the (payload, smoothed displacement) pairs that
    became complete, in frame order; ``finish()`` the rest. Holds 2 * reach + 1 frames.
    """

    def __init__(self, sigma: float):
        if not sigma >= 0:
            raise ValueError(f"path smoothing width must be >= 0 frames, got {sigma}")
        self.sigma = float(sigma)
        self.reach = int(np.floor(TIME_SUPPORT * self.sigma))
        self.held: deque = deque()  # (index, ids, IdIndex, displacement, payload)
        self.next_out = 0
        self.count = 0

    def _smoothed(self, position: int) -> tuple[object, np.ndarray]:
        index, own_ids, _, displacement, payload = self.held[position]
        if self.reach == 0:
            return payload, displacement
        offsets = np.array([other[0] - index for other in self.held], dtype=np.float64)
        samples = np.zeros((len(self.held),) + displacement.shape)
        kernel = np.zeros((len(self.held), len(displacement)))
        for k, (_, _, ids, values, _) in enumerate(self.held):
            present = ids.contains(own_ids)
            samples[k, present] = values[ids.rows(own_ids[present])]
            kernel[k, present] = np.exp(-0.5 * (offsets[k] / self.sigma) ** 2)
        weights = local_linear_weights(offsets, kernel)
        return payload, np.einsum("kn,knc->nc", weights, samples)

    def _emit(self, complete) -> list[tuple[object, np.ndarray]]:
        out = []
        while self.next_out < self.count and complete(self.next_out):
            first = self.held[0][0]
            out.append(self._smoothed(self.next_out - first))
            self.next_out += 1
            while self.held and self.held[0][0] < self.next_out - self.reach:
                self.held.popleft()
        return out

    def push(self, ids: np.ndarray, displacement: np.ndarray, payload=None) -> list[tuple[object, np.ndarray]]:
        ids = np.asarray(ids)
        self.held.append((self.count, ids, IdIndex(ids), np.asarray(displacement, dtype=np.float64), payload))
        self.count += 1
        return self._emit(lambda index: index + self.reach < self.count)

    def finish(self) -> list[tuple[object, np.ndarray]]:
        return self._emit(lambda index: True)


class SmoothedFields:
    """The fields of every frame from the key frames' fields, streamed: ``add(field)`` takes the next key
    frame's field and returns the fields of the frames that became complete (frame order), ``finish()``
    the rest. Holds only the key fields a frame still to come needs."""

    def __init__(self, kernel: TimeKernel):
        self.kernel = kernel
        self.fields: dict[int, np.ndarray] = {}  # position in kernel.keys -> field
        self.added = 0
        self.next_out = 0

    def _field(self, frame: int) -> np.ndarray:
        chosen, weights = self.kernel.weights(frame)
        if len(chosen) == 1:
            return self.fields[int(chosen[0])]
        out = weights[0] * self.fields[int(chosen[0])]
        for key, weight in zip(chosen[1:], weights[1:]):
            out = out + weight * self.fields[int(key)]
        return out

    def _emit(self, ready) -> list[np.ndarray]:
        out = []
        while self.next_out < self.kernel.frames and ready(self.next_out):
            out.append(self._field(self.next_out))
            self.next_out += 1
        if self.next_out < self.kernel.frames:
            first_needed = int(self.kernel.weights(self.next_out)[0].min())
            for key in [k for k in self.fields if k < first_needed]:
                del self.fields[key]
        return out

    def add(self, field: np.ndarray) -> list[np.ndarray]:
        if self.added >= len(self.kernel.keys):
            raise ValueError(f"more key fields than the {len(self.kernel.keys)} key frames")
        self.fields[self.added] = field
        self.added += 1
        return self._emit(lambda frame: self.kernel.last_key_needed(frame) < self.added)

    def finish(self) -> list[np.ndarray]:
        if self.added != len(self.kernel.keys):
            raise ValueError(f"{self.added} key fields for {len(self.kernel.keys)} key frames")
        return self._emit(lambda frame: True)

    @staticmethod
    def most_held(kernel: TimeKernel) -> int:
        """At least as many key fields as are held at once (the memory check's count): a frame's
        span of key frames and the one added ahead of it."""
        spans = [kernel.weights(frame)[0] for frame in range(kernel.frames)]
        return max(int(span.max() - span.min()) + 2 for span in spans)
