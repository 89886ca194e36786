"""Matplotlib charts: speed versus accuracy with the Pareto front, sweeps, stability maps."""

from __future__ import annotations

import os

import matplotlib

matplotlib.use("Agg")  # off-screen: figures are files, never windows
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from riverstudy.io.atomic import atomic_output  # noqa: E402


def pareto_front(cost: np.ndarray, error: np.ndarray) -> np.ndarray:
    """Indices of the points no other point beats in both cost and error, by cost.

    A point is dominated when another is at most as costly and at most as wrong, and
    strictly better in one of the two. NaN errors are never on the front.
    """
    cost = np.asarray(cost, dtype=float)
    error = np.asarray(error, dtype=float)
    candidates = np.flatnonzero(np.isfinite(cost) & np.isfinite(error))
    order = candidates[np.lexsort((error[candidates], cost[candidates]))]
    front = []
    best_error = np.inf
    for index in order:
        tied = front and error[index] == best_error and cost[index] == cost[front[-1]]
        if error[index] < best_error or tied:  # exact duplicates dominate neither
            front.append(index)
            best_error = error[index]
    return np.array(front, dtype=int)


def save_figure(fig, path: str | os.PathLike, dpi: int = 150) -> None:
    with atomic_output(path) as tmp:
        fig.savefig(tmp, dpi=dpi, bbox_inches="tight")
    plt.close(fig)


def speed_accuracy(path, labels, cost, errors: dict[str, np.ndarray], floor_multiple: float | None = None,
                   reference_cost: float | None = None, title: str = "") -> None:
    """One panel per error measure: error (noise-floor units) against wall time, Pareto front marked."""
    fig, axes = plt.subplots(1, len(errors), figsize=(6.0 * len(errors), 4.6), squeeze=False)
    cost = np.asarray(cost, dtype=float)
    for ax, (name, error) in zip(axes[0], errors.items()):
        error = np.asarray(error, dtype=float)
        ax.scatter(cost, error, color="#1f77b4", zorder=3)
        for label, x, y in zip(labels, cost, error):
            if np.isfinite(x) and np.isfinite(y):
                ax.annotate(label, (x, y), textcoords="offset points", xytext=(5, 4), fontsize=8)
        front = pareto_front(cost, error)
        if len(front):
            ax.step(cost[front], error[front], where="post", color="#d62728", lw=1.5, zorder=2, label="Pareto front")
        ax.axhline(1.0, color="grey", ls=":", lw=1, label="noise floor (two equally valid simulations)")
        if floor_multiple:
            ax.axhline(floor_multiple, color="#ff7f0e", ls="--", lw=1, label=f"breakdown: {floor_multiple:g} x floor")
        if reference_cost:
            ax.axvline(reference_cost, color="black", ls="--", lw=1, label="high-res re-simulation")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("wall time [s] (same machine, same workflow run)")
        ax.set_ylabel(f"{name} [multiples of the noise floor]")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    if title:
        fig.suptitle(title)
    save_figure(fig, path)
