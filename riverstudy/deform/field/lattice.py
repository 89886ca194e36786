"""The regular lattice that carries method A's field: node (i, j, k) at origin + spacing * (i, j, k)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Points this close to a lattice face (in spacings) count as on it, so rounding in the
# enclosing-box arithmetic never rejects a point the box was built around.
BOX_TOLERANCE = 1e-9


@dataclass(frozen=True)
class Lattice:
    """Regular lattice: node (i, j, k) sits at ``origin + spacing * (i, j, k)``."""

    origin: np.ndarray  # (3,)
    spacing: float
    shape: tuple[int, int, int]

    def __post_init__(self) -> None:
        origin = np.asarray(self.origin, dtype=np.float64).reshape(3)
        object.__setattr__(self, "origin", origin)
        object.__setattr__(self, "shape", tuple(int(n) for n in self.shape))
        if not (np.isfinite(self.spacing) and self.spacing > 0):
            raise ValueError(f"lattice spacing must be a positive number, got {self.spacing}")
        if len(self.shape) != 3 or min(self.shape) < 2:
            raise ValueError(f"lattice shape must have at least 2 nodes per axis, got {self.shape}")

    @classmethod
    def enclosing(
        cls,
        point_sets,
        spacing: float,
        padding: float,
        max_nodes: int | None = None,
    ) -> "Lattice":
        """The lattice covering every point of ``point_sets`` (arrays (M, 3)) plus ``padding``.

        Boxes are point sets too: pass a terrain's ``bounds()`` or a frame's min/max rows.
        """
        if not (np.isfinite(spacing) and spacing > 0):
            raise ValueError(f"lattice spacing must be a positive number, got {spacing}")
        if not (np.isfinite(padding) and padding >= 0):
            raise ValueError(f"lattice padding must be >= 0, got {padding}")
        lows, highs = [], []
        for points in point_sets:
            points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
            if len(points) == 0:
                continue
            if not np.isfinite(points).all():
                raise ValueError("cannot build a lattice around non-finite (NaN or inf) points")
            lows.append(points.min(axis=0))
            highs.append(points.max(axis=0))
        if not lows:
            raise ValueError("cannot build a lattice: no points to enclose")
        low = np.min(lows, axis=0) - padding
        high = np.max(highs, axis=0) + padding
        cells = np.maximum(np.ceil((high - low) / spacing - BOX_TOLERANCE).astype(np.int64), 1)
        # Centre the rounding slack so the padding is the same on both sides of each axis.
        origin = low - 0.5 * (cells * spacing - (high - low))
        lattice = cls(origin, float(spacing), tuple(int(c) + 1 for c in cells))
        if max_nodes is not None and lattice.n_nodes > max_nodes:
            raise ValueError(
                f"lattice of shape {lattice.shape} ({lattice.n_nodes} nodes) for box {lattice.describe_box()} "
                f"exceeds the limit of {max_nodes} nodes (method_a.max_lattice_nodes); "
                f"increase method_a.lattice_spacing (now {spacing}) or the limit"
            )
        return lattice

    @property
    def n_nodes(self) -> int:
        return int(np.prod(self.shape))

    @property
    def upper(self) -> np.ndarray:
        return self.origin + self.spacing * (np.asarray(self.shape) - 1)

    def describe_box(self) -> str:
        low = ", ".join(f"{v:.4g}" for v in self.origin)
        high = ", ".join(f"{v:.4g}" for v in self.upper)
        return f"[{low}] .. [{high}] m"

    def node_positions(self) -> np.ndarray:
        """(nx, ny, nz, 3) node coordinates."""
        axes = [self.origin[a] + self.spacing * np.arange(self.shape[a]) for a in range(3)]
        return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)

    def contains(self, points: np.ndarray) -> np.ndarray:
        """Mask of points inside the lattice box (faces included)."""
        slack = BOX_TOLERANCE * self.spacing
        points = np.asarray(points, dtype=np.float64)
        return np.all((points >= self.origin - slack) & (points <= self.upper + slack), axis=-1)

    def lattice_coordinates(self, points: np.ndarray) -> np.ndarray:
        """Positions in units of nodes, clipped to the box (callers check containment first)."""
        u = (np.asarray(points, dtype=np.float64) - self.origin) / self.spacing
        return np.clip(u, 0.0, np.asarray(self.shape, dtype=np.float64) - 1.0)


def check_spacing_resolves_channel(spacing: float, channel_width: float, where: str = "terrain") -> None:
    """A lattice coarser than the channel puts no node inside the water: refuse it."""
    if spacing >= channel_width:
        raise ValueError(
            f"method_a.lattice_spacing {spacing} m is too coarse for the {where}: its narrowest channel is "
            f"{channel_width:.4g} m wide; allowed: lattice_spacing < {channel_width:.4g}"
        )
