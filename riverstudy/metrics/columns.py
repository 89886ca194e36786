"""The columns of the two long tables the metrics stage writes (``riverstudy metrics``).

Apart from ``compare`` so that the stages that only read these tables (summaries, Table 1, the
scaling tables, figures) do not import the metrics' kernels (Numba, scipy.spatial) to learn them.
"""

COMPARISON_COLUMNS = ["label", "terrain", "frame", "time", "metric", "value", "unit"]
PROFILE_COLUMNS = ["label", "terrain", "s_bin", "s", "s_lo", "s_hi", "metric", "value", "unit"]
