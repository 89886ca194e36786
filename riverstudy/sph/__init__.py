"""DFSPH water simulation: kernels, neighbour search, boundaries, emitter, solver, scenes, CLI."""

import os

# Numba's OpenMP layer spins idle threads between parallel loops by default; on a shared
# machine (more busy processes than cores) spinning threads starve the ones doing work and
# a step can take five times longer. Passive waiting costs little when the machine is idle.
# A caller's explicit setting wins; it must be set before the first parallel kernel runs.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

# Prefer TBB's work-stealing scheduler (the ``tbb`` dependency): with OpenMP's static
# schedule every parallel loop waits at its barrier for a thread the OS has descheduled,
# which on the shared 2-core machine made 2 threads 2-5x slower than 1 (river, 4,700
# particles: 168 s with OpenMP, 31 s with TBB, 2 threads, load average 11). No kernel here
# depends on which thread runs which iterations (no reductions across them), so the numbers
# are the same with any layer. Numba's own default order, stated so it stays; it must be set
# before the first parallel kernel runs.
import numba  # noqa: E402

numba.config.THREADING_LAYER_PRIORITY = ["tbb", "omp", "workqueue"]
