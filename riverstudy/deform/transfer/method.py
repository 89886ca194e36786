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

Coherence in time: ``FieldWindow`` averages the per-frame fields over a centred window of
frames (truncated at the ends), all frames sharing one lattice; ``KeyFrameFields`` interpolates
the fields linearly between frames with a plan (every ``plan_stride``-th); the sequence layer
uses both.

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
    time_window: int  # fields averaged over this many frames (centred)
    plan_stride: int  # a plan every this many frames, fields interpolated in time between
    velocity_split: float  # scale separating large-scale from small-scale velocity, in target spacings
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
            time_window=int(m["time_window"]), plan_stride=int(m["plan_stride"]), velocity_split=float(m["velocity_split"]),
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
    field = solve_laplace(lattice, fixed, values, solver=settings.laplace_solver, tol=settings.cg_tolerance,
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
    return field, dict(stats, laplace=laplace_stats)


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


class KeyFrameFields:
    """Fields of the frames between two key frames, linear in time between the key frames' fields.

    ``add(index, field)`` takes the field of key frame ``index`` and returns the fields of every frame
    since the previous key frame up to this one, in frame order (the first key frame: its own).
    """

    def __init__(self):
        self.last: tuple[int, np.ndarray] | None = None

    def add(self, index: int, field: np.ndarray) -> list[np.ndarray]:
        if self.last is None:
            self.last = (index, field)
            return [field]
        start, previous = self.last
        if index <= start:
            raise ValueError(f"key frames must increase: {index} after {start}")
        fields = [previous + (field - previous) * ((frame - start) / (index - start))
                  for frame in range(start + 1, index)] + [field]
        self.last = (index, field)
        return fields


class FieldWindow:
    """Centred moving average of per-frame fields over ``window`` frames, truncated at the ends.

    ``push(field)`` returns the averaged fields that became complete (frame order), ``finish()``
    the rest; at most ``window`` fields are held.
    """

    def __init__(self, window: int):
        if window < 1:
            raise ValueError(f"time window must be at least 1 frame, got {window}")
        self.before = (window - 1) // 2
        self.after = window // 2
        self.fields: deque = deque()
        self.first = 0  # frame index of fields[0]
        self.next_out = 0  # next frame to emit
        self.count = 0  # fields pushed

    def _average(self, index: int) -> np.ndarray:
        low = max(index - self.before, 0)
        high = min(index + self.after, self.count - 1)
        chosen = [self.fields[i - self.first] for i in range(low, high + 1)]
        return chosen[0] if len(chosen) == 1 else np.mean(chosen, axis=0)

    def _drop_unneeded(self) -> None:
        while self.fields and self.first < self.next_out - self.before:
            self.fields.popleft()
            self.first += 1

    def push(self, field: np.ndarray) -> list[np.ndarray]:
        self.fields.append(field)
        self.count += 1
        out = []
        while self.next_out + self.after < self.count:
            out.append(self._average(self.next_out))
            self.next_out += 1
            self._drop_unneeded()
        return out

    def finish(self) -> list[np.ndarray]:
        out = []
        while self.next_out < self.count:
            out.append(self._average(self.next_out))
            self.next_out += 1
            self._drop_unneeded()
        return out
