"""DFSPH water simulation: kernels, neighbour search, boundaries, emitter, solver, scenes, CLI."""

import os

# Numba's OpenMP layer spins idle threads between parallel loops by default; on a shared
# machine (more busy processes than cores) spinning threads starve the ones doing work and
# a step can take five times longer. Passive waiting costs little when the machine is idle.
# A caller's explicit setting wins; it must be set before the first parallel kernel runs.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

# OpenMP before TBB (Numba's own order is TBB first, and this image ships libtbb): on the
# shared 2-core machine OpenMP ran the 50k-particle dam break 1.4-1.6x faster than TBB
# (benchmarks/README.md, "threading layers"). Where OpenMP loses (small particle counts,
# whose loops are too short to pay for waking a descheduled thread at every barrier) the
# solver runs single-threaded (``simulation.min_particles_per_thread``). No kernel depends
# on which thread runs which iterations, so the numbers are the same with any layer. It
# must be set before the first parallel kernel runs.
import numba  # noqa: E402

numba.config.THREADING_LAYER_PRIORITY = ["omp", "tbb", "workqueue"]
