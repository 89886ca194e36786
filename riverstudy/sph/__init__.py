"""DFSPH water simulation: kernels, neighbour search, boundaries, emitter, solver, scenes, CLI."""

import os

# Numba's OpenMP layer spins idle threads between parallel loops by default; on a shared
# machine (more busy processes than cores) spinning threads starve the ones doing work and
# a step can take five times longer. Passive waiting costs little when the machine is idle.
# A caller's explicit setting wins; it must be set before the first parallel kernel runs.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
