"""The memory budget: what a stage would allocate for what grows with a config value (stored
frames, method B's groups, method A's lattice nodes, the metrics' voxels) is estimated before it
is allocated, and refused above ``study.memory_budget_mb`` with the knobs to turn, instead of
ending in a MemoryError traceback or being killed after swapping for minutes.

The per-item byte counts beside each check are generous upper estimates (measured peaks, rounded
up): the budget guards against values off by orders of magnitude, not against a few percent.
"""

from __future__ import annotations

MB = 2**20


class MemoryBudgetError(ValueError):
    """A stage would need more memory than ``study.memory_budget_mb`` allows."""


def budget_mb(config: dict) -> float:
    return float(config["study"]["memory_budget_mb"])


def check_memory(what: str, needed_bytes: float, config: dict | float | None, knobs: str) -> None:
    """Refuse ``needed_bytes`` for ``what`` above the budget (``config``: the study config, or the
    budget in MB itself; None: no budget). ``knobs``: the config keys that set the size."""
    if config is None:
        return
    limit = budget_mb(config) if isinstance(config, dict) else float(config)
    needed = float(needed_bytes) / MB
    if needed > limit:
        raise MemoryBudgetError(
            f"{what} would need about {needed:,.0f} MB, above the memory budget study.memory_budget_mb = "
            f"{limit:,.0f} MB; lower {knobs}, or raise study.memory_budget_mb if the machine has the memory"
        )
