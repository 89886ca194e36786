"""Metrics of candidate particle sequences against the high-resolution ground truth.

Modules (plain-array science, no I/O except ``compare`` streaming two readers and
``summary.read_summary``):

- ``shape``: Chamfer and percentile Hausdorff distances (cKDTree), volume-fraction occupancy on a
  voxel grid (Numba deposit, resolution independent), IoU, time-averaged occupancy.
- ``width``: channel coordinates, wetted width and depth per s-bin, ratio profiles.
- ``density``: SPH compression/expansion statistics of interior particles (``riverstudy.sph``).
- ``velocity``, ``mass``, ``distribution``, ``temporal``: what a viewer sees beyond the shape -
  the voxel velocity field's error and kinetic energy, water volume per s-bin and its deficits,
  sliced Wasserstein distances, flicker; ``motion`` streams them beside ``compare``.
- ``timing``: Snakemake benchmark files, combined stage costs, speed-ups.
- ``compare``: one candidate vs the truth, frame by frame -> tidy comparison + width-profile tables.
- ``summary``: one row per label, noise-floor multiples, costs; ``read_summary`` reads it back.
- ``synthetic``: boxes and channel slabs of known shape (tests, benchmarks).
- ``cli`` (``riverstudy metrics``) and ``cli_summarize`` (``riverstudy summarize``).

Tables
------
All are CSV with ``# key: value`` provenance lines, written and read by ``riverstudy.io.tables``
(``write_table``, ``read_table``).

Comparison (``riverstudy metrics --out``): ``label, terrain, frame, time, metric, value, unit``
(units also ``J``, ``m/s2`` and, in the profile, ``m/s`` and ``m3``).
Per-frame rows have frame >= 0 and the truth frame's time; sequence rows have frame = -1 and
time NaN. Units: ``m``; ``spacing`` (the same length divided by the high-res spacing
2 r_high, r_high the particle radius the ground-truth file records; every length metric appears
in both); ``1`` (dimensionless); ``count``; ``flag``.
``compare.METRICS`` lists every metric name with its units, level and meaning.

Width profile (``--profile``): ``label, terrain, s_bin, s, s_lo, s_hi, metric, value, unit`` with
``compare.PROFILE_METRICS`` (frame-averaged widths/depths of both sets, their ratios, frames).

Summary (``riverstudy summarize --out``): one row per label; columns in ``summary.FRAME_COLUMNS``,
``SEQUENCE_COLUMNS``, ``FLOOR_COLUMNS`` (each multiple and the error it divides with an interval
``*_lo``, ``*_hi``: over the floor's seed pairs and the label's replicates) plus
``volume_change_*``, ``floor_pairs``, ``replicates``, ``worst_x_floor`` (and ``_lo``, ``_hi``),
``breaks_down``, ``cost_stages``, ``wall_time_s``, ``max_rss_mb``, ``truth_wall_time_s``, ``speedup``.
"""
