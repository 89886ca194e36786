"""The DFSPH time loop: neighbour search, both solves, CFL step, emission/removal, frames.

The loop is Python; every per-particle loop is a Numba kernel. A step:

1. remove particles beyond the outlet or outside the domain (counted), emit a layer if due,
   re-sort particles by cell every ``reorder_every`` steps (memory locality; at every step, the
   default, the fluid scan reads them in cell order directly);
2. counting-sort the fluid into the cell grid, build fluid-fluid and fluid-boundary CSR
   neighbour lists (once per step: every solver iteration reuses them), then density, DFSPH
   factors and the per-pair kernel gradients in one fused pass; the step runs on as many
   threads as give each ``min_particles_per_thread`` particles;
3. write a frame if one is due (so stored densities belong to the stored positions);
4. divergence-free solve with the previous step size;
5. new step size by the CFL condition, clipped to [dt_min, dt_max] and to land on frames;
6. gravity and XSPH viscosity, constant-density solve, x += dt v;
7. stability checks: non-finite or too fast velocities, or a pressure solve that does not
   converge for ``max_unconverged_steps`` steps in a row, raise ``SimulationUnstable``.

``Simulation.timings`` sums the wall time of each phase (``PHASES``) over the run
(``benchmarks/solver_profile.py`` prints it).
"""

from __future__ import annotations

import logging
import math
import time
from collections import defaultdict
from contextlib import contextmanager
from dataclasses import dataclass, field

import numba
import numpy as np
from tqdm import tqdm

from riverstudy.sph.dfsph import DENSITY, DIVERGENCE, advect, density_factor_and_gradients, jacobi_solve, \
    non_pressure_velocities
from riverstudy.sph.emitter import ESCAPED, KEEP, OUTLET, LayerEmitter, removal_codes
from riverstudy.sph.kernels import fluid_volume_of, spacing_of, support_radius_of
from riverstudy.sph.neighbors import NeighbourSearch, SortedPoints, make_grid, sort_into_cells

log = logging.getLogger(__name__)

FRAME_TIME_TOLERANCE = 1e-9
# What ``Simulation.timings`` splits a run's wall time into (seconds per phase, summed over the run).
PHASES = ("emitter_outlet", "reorder", "fluid_neighbours", "boundary_neighbours", "density_factor",
          "divergence_solve", "pressure_solve", "integration", "io")


class SimulationUnstable(RuntimeError):
    """The simulation blew up: the message names the simulated time, the step and the quantity."""


@dataclass(frozen=True)
class SolverSettings:
    rest_density: float
    gravity: np.ndarray  # (3,)
    density_tolerance: float
    divergence_tolerance: float
    min_iterations: int
    max_iterations: int
    divergence_solve: bool
    divergence_min_iterations: int
    divergence_max_iterations: int
    divergence_min_neighbours: int
    warm_start: float
    warm_start_compressed_only: bool
    cfl: float
    dt_min: float
    dt_max: float
    viscosity: float
    max_speed: float
    max_unconverged_steps: int
    max_step_displacement: float
    max_escape_fraction: float
    reorder_every: int
    min_particles_per_thread: int

    @classmethod
    def from_config(cls, simulation: dict) -> "SolverSettings":
        s = simulation
        if s["dt_min"] > s["dt_max"]:
            raise ValueError(f"simulation.dt_min ({s['dt_min']}) exceeds simulation.dt_max ({s['dt_max']})")
        return cls(
            rest_density=float(s["rest_density"]), gravity=np.array([0.0, 0.0, -float(s["gravity"])]),
            density_tolerance=float(s["density_tolerance"]), divergence_tolerance=float(s["divergence_tolerance"]),
            min_iterations=int(s["min_iterations"]), max_iterations=int(s["max_iterations"]),
            divergence_solve=bool(s["divergence_solve"]),
            divergence_min_iterations=int(s["divergence_min_iterations"]),
            divergence_max_iterations=int(s["divergence_max_iterations"]),
            divergence_min_neighbours=int(s["divergence_min_neighbours"]), warm_start=float(s["warm_start"]),
            warm_start_compressed_only=bool(s["warm_start_compressed_only"]),
            cfl=float(s["cfl"]), dt_min=float(s["dt_min"]), dt_max=float(s["dt_max"]),
            viscosity=float(s["viscosity"]), max_speed=float(s["max_speed"]),
            max_unconverged_steps=int(s["max_unconverged_steps"]), reorder_every=int(s["reorder_every"]),
            max_step_displacement=float(s["max_step_displacement"]), max_escape_fraction=float(s["max_escape_fraction"]),
            min_particles_per_thread=int(s["min_particles_per_thread"]),
        )


@dataclass
class Scene:
    """Everything a run needs besides the solver settings (built by ``riverstudy.sph.scenes``)."""

    name: str
    particle_radius: float
    boundary_positions: np.ndarray  # (M, 3)
    boundary_volumes: np.ndarray  # (M,)
    lower: np.ndarray  # (3,) domain box: particles leaving it are removed as escaped
    upper: np.ndarray
    fluid_positions: np.ndarray  # (N, 3) initial fluid
    fluid_velocities: np.ndarray
    start_time: float  # time of the first stored frame
    frame_rate: float
    frames: int
    emitter: LayerEmitter | None = None
    outlet_point: np.ndarray = field(default_factory=lambda: np.zeros(3))
    outlet_normal: np.ndarray = field(default_factory=lambda: np.zeros(3))  # zero: no outlet
    # Beyond the plane, only water within this distance of the outlet point (across the plane)
    # leaves: the rest of the half-space may hold an upstream reach of a channel that bends back.
    outlet_reach: float = math.inf

    @property
    def end_time(self) -> float:
        return self.start_time + (self.frames - 1) / self.frame_rate


@dataclass
class FrameInfo:
    """What a frame callback gets: the state at the frame and the steps since the last frame."""

    index: int
    time: float
    positions: np.ndarray
    velocities: np.ndarray
    density: np.ndarray  # kg/m^3
    ids: np.ndarray
    row: dict  # the diagnostics row


def threads_for(particles: int, available: int, min_particles_per_thread: int) -> int:
    """Threads a step of ``particles`` fluid particles uses: at most ``available``, and only as
    many as give each thread at least ``min_particles_per_thread`` particles (at least one)."""
    return max(1, min(int(available), int(particles) // int(min_particles_per_thread)))


class Simulation:
    """A DFSPH run of ``scene``. ``damping_time`` (s), finite only while a scene settles
    (``riverstudy.sph.scenes.settle``), scales the velocities by exp(-dt / damping_time) after
    every step; the default infinity leaves the dynamics untouched."""

    def __init__(self, scene: Scene, settings: SolverSettings, damping_time: float = math.inf):
        if not damping_time > 0:
            raise ValueError(f"damping_time must be > 0 (infinity: no damping), got {damping_time}")
        self.scene = scene
        self.settings = settings
        self.damping_time = float(damping_time)
        self.radius = scene.particle_radius
        self.spacing = spacing_of(self.radius)
        self.support = support_radius_of(self.radius)
        self.volume = fluid_volume_of(self.radius)
        self.mass = self.volume * settings.rest_density
        self.grid = make_grid(scene.lower, scene.upper, self.support)
        # Stored in cell order (volumes alongside): every step's boundary scan reads the
        # samples of a cell contiguously; the boundary lists index this order.
        self.boundary = SortedPoints.sort(scene.boundary_positions, self.grid, cell_ordered=True)
        self.boundary_positions = self.boundary.positions
        self.boundary_volumes = np.ascontiguousarray(
            np.asarray(scene.boundary_volumes, dtype=np.float64)[self.boundary.order])
        self._fluid_search = NeighbourSearch()
        self._boundary_search = NeighbourSearch()
        self.positions = np.ascontiguousarray(scene.fluid_positions, dtype=np.float64).reshape(-1, 3)
        self.velocities = np.ascontiguousarray(scene.fluid_velocities, dtype=np.float64).reshape(-1, 3)
        n = len(self.positions)
        self.ids = np.arange(n, dtype=np.int64)
        self.kappa_density = np.zeros(n)
        self.kappa_divergence = np.zeros(n)
        self.next_id = n
        self.emitted = n  # initial fluid counts as emitted at t = 0
        self.removed_outlet = 0
        self.removed_escaped = 0
        self.time = 0.0
        self.step_index = 0
        self.dt = settings.dt_max
        self.unconverged = 0
        self._interval: list[dict] = []
        # Wall seconds per phase (PHASES), for benchmarks/solver_profile.py; a few clock reads a step.
        self.timings: dict[str, float] = defaultdict(float)
        self.particle_steps = 0  # fluid particles summed over the steps (throughput = this / wall time)

    @contextmanager
    def _timed(self, phase: str):
        started = time.perf_counter()
        try:
            yield
        finally:
            self.timings[phase] += time.perf_counter() - started

    def pressure(self) -> np.ndarray:
        """Pressure [Pa] the last step applied: both solves' stiffness, p = rho_0 (rho/rho_0)^2 kappa."""
        kappa = self.kappa_density / self.dt**2 + self.kappa_divergence / self.dt
        return self.settings.rest_density * self.density**2 * kappa

    # ------------------------------------------------------------------ particles
    def _keep(self, mask: np.ndarray) -> None:
        for name in ("positions", "velocities", "ids", "kappa_density", "kappa_divergence"):
            setattr(self, name, np.ascontiguousarray(getattr(self, name)[mask]))

    def _remove(self) -> None:
        if not len(self.positions):
            return
        codes = removal_codes(self.positions, self.scene.lower, self.scene.upper, self.scene.outlet_point,
                              self.scene.outlet_normal, self.scene.outlet_reach)
        keep = codes == KEEP
        if not keep.all():
            escaped = int(np.count_nonzero(codes == ESCAPED))
            self.removed_outlet += int(np.count_nonzero(codes == OUTLET))
            self.removed_escaped += escaped
            if escaped > self.settings.max_escape_fraction * len(codes):
                raise SimulationUnstable(
                    f"at t = {self.time:.6f} s, step {self.step_index}: {escaped} of {len(codes)} particles left the "
                    f"domain in one step (more than simulation.max_escape_fraction = "
                    f"{self.settings.max_escape_fraction}; dt = {self.dt:.3g} s)")
            self._keep(keep)

    def _emit(self) -> None:
        emitter = self.scene.emitter
        if emitter is None:
            return
        positions, velocities = emitter.emit(self.positions)
        count = len(positions)
        if count == 0:
            return
        self.positions = np.concatenate([self.positions, positions])
        self.velocities = np.concatenate([self.velocities, velocities])
        self.ids = np.concatenate([self.ids, np.arange(self.next_id, self.next_id + count, dtype=np.int64)])
        self.kappa_density = np.concatenate([self.kappa_density, np.zeros(count)])
        self.kappa_divergence = np.concatenate([self.kappa_divergence, np.zeros(count)])
        self.next_id += count
        self.emitted += count

    # ---------------------------------------------------------------- neighbours
    def _prepare(self) -> None:
        with self._timed("fluid_neighbours"):
            cell_start, order = sort_into_cells(self.positions, self.grid)
        reordered = self.step_index % self.settings.reorder_every == 0
        if reordered:
            with self._timed("reorder"):
                # Cell order: neighbours near in memory, and the scan reads them directly
                # (the sort's cell_start holds for the permuted particles as they are).
                self._keep(order)
        with self._timed("fluid_neighbours"):
            self.fluid_offsets, self.fluid_indices = self._fluid_search(
                self.positions, self.positions, self.grid, cell_start, None if reordered else order, self.support,
                True)
        with self._timed("boundary_neighbours"):
            self.boundary_offsets, self.boundary_indices = self.boundary.neighbours(self.positions, self.support,
                                                                                   self._boundary_search)
            self.neighbour_counts = np.diff(self.fluid_offsets) + np.diff(self.boundary_offsets)
        with self._timed("density_factor"):
            n = len(self.positions)
            self.density = np.empty(n)
            self.pair_gradients = np.empty((len(self.fluid_indices), 3))
            self.boundary_gradient = np.empty((n, 3))
            self.alpha = np.empty(n)
            density_factor_and_gradients(self.positions, self.fluid_offsets, self.fluid_indices,
                                         self.boundary_positions, self.boundary_offsets, self.boundary_indices,
                                         self.boundary_volumes, self.volume, self.support, self.density,
                                         self.pair_gradients, self.boundary_gradient, self.alpha)

    # ---------------------------------------------------------------------- step
    def _solve(self, mode: int, dt: float):
        s = self.settings
        if mode == DENSITY:
            return jacobi_solve(DENSITY, self.velocities, self.density, self.alpha, self.pair_gradients,
                                self.boundary_gradient, self.fluid_offsets, self.fluid_indices, self.neighbour_counts,
                                0, dt, s.density_tolerance, s.min_iterations, s.max_iterations, self.kappa_density,
                                s.warm_start, s.warm_start_compressed_only)
        return jacobi_solve(DIVERGENCE, self.velocities, self.density, self.alpha, self.pair_gradients,
                            self.boundary_gradient, self.fluid_offsets, self.fluid_indices, self.neighbour_counts,
                            s.divergence_min_neighbours, dt, s.divergence_tolerance, s.divergence_min_iterations,
                            s.divergence_max_iterations, self.kappa_divergence, s.warm_start,
                            s.warm_start_compressed_only)

    def _step_size(self, until: float) -> float:
        s = self.settings
        if len(self.velocities):
            predicted = self.velocities + self.dt * s.gravity
            fastest = float(np.sqrt(np.max(np.einsum("ij,ij->i", predicted, predicted))))
        else:
            fastest = 0.0
        dt = s.dt_max if fastest <= 0.0 else s.cfl * self.spacing / fastest
        dt = min(max(dt, s.dt_min), s.dt_max)
        remaining = until - self.time
        if remaining <= dt * (1.0 + 1e-9):
            dt = remaining
        elif remaining < 2.0 * dt:
            dt = 0.5 * remaining  # two even steps rather than one tiny step before the frame
        return dt

    def _advance(self, until: float) -> None:
        s = self.settings
        n = len(self.positions)
        divergence = None
        if s.divergence_solve and n:
            with self._timed("divergence_solve"):
                divergence = self._solve(DIVERGENCE, self.dt)
        with self._timed("integration"):
            dt = self._step_size(until)
        if n:
            with self._timed("integration"):
                self.velocities = non_pressure_velocities(self.positions, self.velocities, self.density,
                                                          self.fluid_offsets, self.fluid_indices, self.volume,
                                                          self.support, s.viscosity, s.gravity, dt)
            with self._timed("pressure_solve"):
                pressure = self._solve(DENSITY, dt)
            with self._timed("integration"):
                fastest = advect(self.positions, self.velocities, dt)
                if self.damping_time < math.inf:
                    self.velocities *= math.exp(-dt / self.damping_time)
        self.time += dt
        self.step_index += 1
        self.particle_steps += n
        self.dt = dt
        if not n:
            self._interval.append({"dt": dt, "pressure_iterations": 0, "divergence_iterations": 0,
                                   "density_error": 0.0, "density_error_max": 0.0})
            return
        where = f"at t = {self.time:.6f} s, step {self.step_index}"
        if not np.isfinite(fastest):
            raise SimulationUnstable(f"{where}: non-finite velocity (NaN/inf) with dt = {dt:.3g} s")
        if fastest * dt > s.max_step_displacement * self.spacing:
            raise SimulationUnstable(
                f"{where}: particle displacement {fastest * dt:.3g} m in one step exceeds "
                f"simulation.max_step_displacement = {s.max_step_displacement} spacings of {self.spacing:.3g} m "
                f"(speed {fastest:.3g} m/s, dt = {dt:.3g} s: time step too large)")
        if fastest > s.max_speed:
            raise SimulationUnstable(
                f"{where}: particle speed {fastest:.3g} m/s exceeds simulation.max_speed = {s.max_speed} m/s "
                f"(dt = {dt:.3g} s)")
        self.unconverged = 0 if pressure.converged else self.unconverged + 1
        if self.unconverged >= s.max_unconverged_steps:
            raise SimulationUnstable(
                f"{where}: pressure solver stopped converging: average density error {pressure.error:.3g} above "
                f"simulation.density_tolerance = {s.density_tolerance} after {pressure.iterations} iterations, "
                f"{self.unconverged} steps in a row (dt = {dt:.3g} s)")
        self._interval.append({
            "dt": dt, "pressure_iterations": pressure.iterations,
            "divergence_iterations": divergence.iterations if divergence else 0,
            "density_error": pressure.error, "density_error_max": pressure.max_error,
        })

    # ----------------------------------------------------------------------- run
    def _frame_row(self, index: int, wall_start: float) -> dict:
        steps = self._interval
        self._interval = []
        compression = np.maximum(self.density - 1.0, 0.0)
        mean = (lambda key: float(np.mean([s[key] for s in steps]))) if steps else (lambda key: float("nan"))
        return {
            "frame": index, "time": self.time, "step": self.step_index, "particles": len(self.positions),
            "emitted": self.emitted, "removed_outlet": self.removed_outlet, "removed_escaped": self.removed_escaped,
            "density_error_avg": mean("density_error"),
            "density_error_max": max((s["density_error_max"] for s in steps), default=float("nan")),
            "frame_density_error_avg": float(compression.mean()) if len(compression) else 0.0,
            "pressure_iterations": mean("pressure_iterations"), "divergence_iterations": mean("divergence_iterations"),
            "steps": len(steps), "dt": mean("dt"),
            "kinetic_energy": 0.5 * self.mass * float(np.einsum("ij,ij->", self.velocities, self.velocities)),
            "wall_time": time.perf_counter() - wall_start,
        }

    def run(self, on_frame, disable_progress: bool | None = None) -> list[dict]:
        """Simulate to the last frame, calling ``on_frame(FrameInfo)`` at each frame; returns the rows.

        The tqdm bar shows by default only on a terminal (``disable_progress=None``); log lines
        report every frame either way.
        """
        scene = self.scene
        available = numba.get_num_threads()  # the caller's setting (riverstudy.stage.set_threads)
        frame_times = scene.start_time + np.arange(scene.frames) / scene.frame_rate
        rows = []
        wall_start = time.perf_counter()
        bar = tqdm(total=float(scene.end_time), unit="s", desc=f"simulate {scene.name}", disable=disable_progress,
                   bar_format="{l_bar}{bar}| {n:.3f}/{total:.3f} s simulated [{elapsed}<{remaining}]")
        try:
            frame = 0
            while frame < scene.frames:
                with self._timed("emitter_outlet"):
                    self._remove()
                    self._emit()
                numba.set_num_threads(threads_for(len(self.positions), available,
                                                  self.settings.min_particles_per_thread))
                self._prepare()
                if self.time >= frame_times[frame] - FRAME_TIME_TOLERANCE:
                    with self._timed("io"):
                        row = self._frame_row(frame, wall_start)
                        rows.append(row)
                        on_frame(FrameInfo(frame, self.time, self.positions, self.velocities,
                                           self.settings.rest_density * self.density, self.ids, row))
                    log.info("frame %d/%d t=%.4f s: %d particles, %d steps, %.1f pressure + %.1f divergence "
                             "iterations, density error %.3g%%, wall %.1f s", frame + 1, scene.frames, row["time"],
                             row["particles"], row["steps"], row["pressure_iterations"],
                             row["divergence_iterations"], 100 * row["density_error_avg"], row["wall_time"])
                    frame += 1
                    if frame == scene.frames:
                        break
                before = self.time
                self._advance(frame_times[frame])
                bar.update(self.time - before)
        finally:
            numba.set_num_threads(available)
            bar.close()
        return rows
