"""What a viewer sees beyond the shape: motion, mass along the river, distribution, flicker.

``MotionComparison`` streams one candidate and its truth frame by frame beside
``compare.compare_sequences`` (which hands it each frame's particles, deposits and channel
coordinates) and adds the rows of ``METRICS`` to the comparison table and the columns of
``PROFILE_METRICS`` to the profile table. The science is in the plain-array modules
``velocity``, ``mass``, ``distribution`` and ``temporal``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from riverstudy.metrics import distribution, mass, temporal, velocity, width
from riverstudy.metrics.shape import RunningMean, occupancy, particle_volume

LENGTH, RATIO = ("m", "spacing"), ("1",)
ROLES = ("candidate", "truth")

# name -> (units, level, meaning), as compare.METRICS
METRICS: dict[str, tuple[tuple[str, ...], str, str]] = {
    "velocity_error": (RATIO, "frame", "relative L2 error of the voxel velocity field (volume-weighted mean particle "
                       "velocity per voxel, same deposit as the occupancy) over the voxels both sets occupy"),
    "velocity_cells_mismatch": (RATIO, "frame", "share of the voxels either set occupies that only one does: the cells "
                                "velocity_error cannot see (1 - iou)"),
    "kinetic_energy_candidate": (("J",), "frame", "kinetic energy 1/2 rho0 (2r)^3 sum |v|^2 of the candidate"),
    "kinetic_energy_truth": (("J",), "frame", "kinetic energy of the truth"),
    "kinetic_energy_ratio": (RATIO, "frame", "kinetic energy of the candidate / of the truth (velocities scaled by k: k^2)"),
    "kinetic_energy_error": (RATIO, "frame", "|kinetic_energy_ratio - 1|"),
    "flow_velocity_ratio_mad": (RATIO, "both", "mean over s-bins of |flow-velocity ratio - 1|, the flow velocity of a bin "
                                "being its particles' mean velocity along the channel tangent (sequence: of the "
                                "frame-averaged profiles)"),
    "volume_total_ratio": (RATIO, "frame", "water volume (particles x (2r)^3) of the candidate / of the truth"),
    "volume_profile_error": (RATIO, "both", "sum over s-bins of |candidate volume - truth volume| / the truth's total: "
                             "the share of the water misplaced along the river (sequence: frame-averaged profiles)"),
    "volume_deficit_max": (RATIO, "both", "largest (truth - candidate) / truth volume of an s-bin the truth fills "
                           "(metrics.width_min_particles truth particles): 1 = a dry reach"),
    "volume_excess_max": (RATIO, "both", "largest (candidate - truth) / candidate volume of an s-bin the candidate "
                          "fills: the truth's deficit against the candidate (the deficit's noise floor is two-sided)"),
    "volume_deficit_s": (("m",), "both", "channel coordinate s of the centre of that bin (NaN without a deficit)"),
    "sliced_wasserstein": (LENGTH, "frame", "sliced 2-Wasserstein distance of the particle positions "
                           "(every metrics.wasserstein_frame_stride-th frame)"),
    "sliced_wasserstein_phase": (LENGTH, "frame", "sliced 2-Wasserstein distance in phase space: positions beside "
                                 "velocities x metrics.wasserstein_velocity_time"),
    "occupancy_change_candidate": (RATIO, "frame", "volume of water appearing or disappearing since the previous frame, "
                                   "sum |f_t - f_(t-1)| over the volume-fraction field / mean water volume (frames >= 1)"),
    "occupancy_change_truth": (RATIO, "frame", "the same of the truth"),
    "acceleration_rms_candidate": (("m/s2",), "frame", "RMS second difference of each particle's position over this and "
                                   "the two previous frames (paired by id) x frame rate^2 (frames >= 2)"),
    "acceleration_rms_truth": (("m/s2",), "frame", "the same of the truth"),
    "flicker_occupancy_ratio": (RATIO, "sequence", "mean occupancy change of the candidate / of the truth"),
    "flicker_occupancy_error": (RATIO, "sequence", "|flicker_occupancy_ratio - 1|"),
    "flicker_acceleration_ratio": (RATIO, "sequence", "mean RMS acceleration of the candidate / of the truth"),
    "flicker_acceleration_error": (RATIO, "sequence", "|flicker_acceleration_ratio - 1|"),
}

PROFILE_METRICS: dict[str, tuple[tuple[str, ...], str]] = {
    "flow_velocity_candidate": (("m/s",), "frame-averaged mean velocity along the channel tangent, candidate"),
    "flow_velocity_truth": (("m/s",), "the same of the truth"),
    "flow_velocity_ratio": (RATIO, "flow_velocity_candidate / flow_velocity_truth"),
    "volume_candidate": (("m3",), "frame-averaged water volume in the bin, candidate"),
    "volume_truth": (("m3",), "frame-averaged water volume in the bin, truth"),
    "volume_ratio": (RATIO, "volume_candidate / volume_truth"),
}

AddRow = Callable[[int, float, str, float, tuple], None]


@dataclass(frozen=True)
class MotionSettings:
    """The ``metrics`` keys these metrics read (``from_config``; the schema holds the defaults)."""

    occupancy_threshold: float
    min_particles: int  # metrics.width_min_particles: a bin with fewer has no flow velocity / deficit
    rest_density: float
    wasserstein: distribution.SlicedWasserstein
    velocity_time: float
    frame_stride: int

    @classmethod
    def from_config(cls, config: dict) -> "MotionSettings":
        metrics = config["metrics"]
        return cls(
            occupancy_threshold=float(metrics["occupancy_threshold"]),
            min_particles=int(metrics["width_min_particles"]),
            rest_density=float(config["simulation"]["rest_density"]),
            wasserstein=distribution.SlicedWasserstein(int(metrics["wasserstein_projections"]),
                                                       int(metrics["wasserstein_max_particles"]),
                                                       int(config["study"]["seed"])),
            velocity_time=float(metrics["wasserstein_velocity_time"]),
            frame_stride=int(metrics["wasserstein_frame_stride"]),
        )


@dataclass
class RoleFrame:
    """One set's frame as the comparison prepared it."""

    positions: np.ndarray  # (N, 3)
    velocities: np.ndarray  # (N, 3)
    ids: np.ndarray  # (N,)
    radius: float
    s: np.ndarray | None = None  # channel coordinate of each particle (None: empty frame)
    fraction: np.ndarray | None = None  # volume fraction on the metrics' grid
    momentum: np.ndarray | None = None  # volume-weighted velocity sum on the grid
    occupied: np.ndarray | None = None  # fraction >= metrics.occupancy_threshold, if the comparison has it

    def occupied_cells(self, threshold: float) -> np.ndarray:
        """The occupied voxels (``shape.occupancy`` of ``fraction``), computed once per frame."""
        if self.occupied is None:
            self.occupied = occupancy(self.fraction, threshold)
        return self.occupied


class _BinMean:
    """NaN-aware mean per bin over frames."""

    def __init__(self, bins: int):
        self._sum, self._count = np.zeros(bins), np.zeros(bins, dtype=np.int64)

    def add(self, values: np.ndarray) -> None:
        valid = np.isfinite(values)
        self._sum[valid] += values[valid]
        self._count[valid] += 1

    def mean(self) -> np.ndarray:
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(self._count > 0, self._sum / self._count, np.nan)


class MotionComparison:
    """Rows of ``METRICS`` for one candidate against its truth, one frame at a time."""

    def __init__(self, terrain, s_edges: np.ndarray, settings: MotionSettings, frame_rate: float,
                 truth_radius: float):
        self.terrain, self.s_edges, self.settings, self.frame_rate = terrain, np.asarray(s_edges), settings, frame_rate
        bins = len(s_edges) - 1
        self._flow = {role: _BinMean(bins) for role in ROLES}
        self._volume = {role: RunningMean(bins) for role in ROLES}  # every frame counts, an empty one as dry
        self._previous: dict[str, np.ndarray | None] = dict.fromkeys(ROLES)
        self._history = {role: temporal.History() for role in ROLES}
        self._change = {role: [] for role in ROLES}
        self._acceleration = {role: [] for role in ROLES}
        # a bin the truth fills: as many truth particles as a width needs
        self._min_truth_volume = settings.min_particles * particle_volume(truth_radius)

    def _flow_profile(self, frame: RoleFrame) -> np.ndarray:
        tangent = self.terrain.centerline_frame(frame.s)[1]
        return velocity.binned_mean(frame.s, velocity.flow_velocity(frame.velocities, tangent), self.s_edges,
                                    self.settings.min_particles)

    def frame(self, add: AddRow, index: int, time: float, frames: dict[str, RoleFrame]) -> None:
        nan = float("nan")
        settings = self.settings
        empty = any(frames[role].s is None for role in ROLES)
        self._temporal_rows(add, index, time, frames)
        if empty:
            for name in ("velocity_error", "velocity_cells_mismatch", "kinetic_energy_ratio", "kinetic_energy_error",
                         "flow_velocity_ratio_mad", "volume_total_ratio", "volume_profile_error",
                         "volume_deficit_max", "volume_excess_max", "volume_deficit_s"):
                add(index, time, name, nan, METRICS[name][0])
            for role in ROLES:
                self._volume[role].add(mass.volume_profile(frames[role].s if frames[role].s is not None else [],
                                                           frames[role].radius, self.s_edges))
            return
        c, t = frames["candidate"], frames["truth"]
        error = velocity.deposit_velocity_error(*(value for role in ROLES for value in (
            frames[role].occupied_cells(settings.occupancy_threshold), frames[role].fraction, frames[role].momentum)))
        add(index, time, "velocity_error", error.relative_l2, RATIO)
        add(index, time, "velocity_cells_mismatch", error.cells_mismatch, RATIO)

        energy = {role: velocity.kinetic_energy(frames[role].velocities, frames[role].radius, settings.rest_density)
                  for role in ROLES}
        ratio = velocity.energy_ratio(energy["candidate"], energy["truth"])
        add(index, time, "kinetic_energy_candidate", energy["candidate"], ("J",))
        add(index, time, "kinetic_energy_truth", energy["truth"], ("J",))
        add(index, time, "kinetic_energy_ratio", ratio, RATIO)
        add(index, time, "kinetic_energy_error", abs(ratio - 1.0), RATIO)

        flow = {role: self._flow_profile(frames[role]) for role in ROLES}
        both = np.isfinite(flow["candidate"]) & np.isfinite(flow["truth"])
        for role in ROLES:
            self._flow[role].add(np.where(both, flow[role], np.nan))
        add(index, time, "flow_velocity_ratio_mad",
            width.mean_abs_deviation_from_one(width.ratio_profile(flow["candidate"], flow["truth"])), RATIO)

        volumes = {role: mass.volume_profile(frames[role].s, frames[role].radius, self.s_edges) for role in ROLES}
        for role in ROLES:
            self._volume[role].add(volumes[role])
        compared = mass.compare_volumes(volumes["candidate"], volumes["truth"], self.s_edges, self._min_truth_volume)
        add(index, time, "volume_total_ratio",
            len(c.positions) * particle_volume(c.radius) / (len(t.positions) * particle_volume(t.radius)),
            RATIO)
        self._volume_rows(add, index, time, compared)

        if index % settings.frame_stride == 0:
            sw = settings.wasserstein
            add(index, time, "sliced_wasserstein", sw.distance(c.positions, t.positions), LENGTH)
            add(index, time, "sliced_wasserstein_phase",
                sw.distance(distribution.phase_space(c.positions, c.velocities, settings.velocity_time),
                            distribution.phase_space(t.positions, t.velocities, settings.velocity_time)), LENGTH)

    @staticmethod
    def _volume_rows(add: AddRow, index: int, time: float, compared: mass.VolumeComparison) -> None:
        add(index, time, "volume_profile_error", compared.profile_error, RATIO)
        add(index, time, "volume_deficit_max", compared.deficit_max, RATIO)
        add(index, time, "volume_excess_max", compared.excess_max, RATIO)
        add(index, time, "volume_deficit_s", compared.deficit_s, ("m",))

    def _temporal_rows(self, add: AddRow, index: int, time: float, frames: dict[str, RoleFrame]) -> None:
        for role in ROLES:
            frame = frames[role]
            previous, self._previous[role] = self._previous[role], (
                None if frame.fraction is None else np.array(frame.fraction))  # a copy: the deposit is reused
            if index >= 1:
                change = (temporal.occupancy_change(frame.fraction, previous)
                          if frame.fraction is not None and previous is not None else float("nan"))
                self._change[role].append(change)
                add(index, time, f"occupancy_change_{role}", change, RATIO)
            history = self._history[role]
            history.push(frame.ids, frame.positions)
            if history.full:
                acceleration = temporal.rms_acceleration(history.frames, self.frame_rate)
                self._acceleration[role].append(acceleration)
                add(index, time, f"acceleration_rms_{role}", acceleration, ("m/s2",))

    def sequence(self, add: AddRow) -> None:
        nan = float("nan")
        for kind, series in (("occupancy", self._change), ("acceleration", self._acceleration)):
            ratio, error = temporal.flicker_error(series["candidate"], series["truth"])
            add(-1, nan, f"flicker_{kind}_ratio", ratio, RATIO)
            add(-1, nan, f"flicker_{kind}_error", error, RATIO)
        flow = {role: self._flow[role].mean() for role in ROLES}
        add(-1, nan, "flow_velocity_ratio_mad",
            width.mean_abs_deviation_from_one(width.ratio_profile(flow["candidate"], flow["truth"])), RATIO)
        volumes = {role: self._volume[role].mean() for role in ROLES}
        self._volume_rows(add, -1, nan, mass.compare_volumes(volumes["candidate"], volumes["truth"], self.s_edges,
                                                             self._min_truth_volume))

    def profile_columns(self) -> dict[str, np.ndarray]:
        flow = {role: self._flow[role].mean() for role in ROLES}
        volumes = {role: self._volume[role].mean() for role in ROLES}
        return {
            "flow_velocity_candidate": flow["candidate"],
            "flow_velocity_truth": flow["truth"],
            "flow_velocity_ratio": width.ratio_profile(flow["candidate"], flow["truth"]),
            "volume_candidate": volumes["candidate"],
            "volume_truth": volumes["truth"],
            "volume_ratio": width.ratio_profile(volumes["candidate"], volumes["truth"]),
        }
