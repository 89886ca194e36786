"""Figures: particle surfaces, off-screen pyvista renders, matplotlib charts.

* ``surface``: water surface from particles (iso-surface of the metrics' volume fraction);
* ``render``: panels of terrain + water, one camera fitted to the channel; ``scenes``:
  the paper's Figures 6 and 7;
* ``plots``: Pareto front, speed vs accuracy, shared styles; ``accuracy``, ``width_plot``,
  ``groups_plot`` (Figure 5 style), ``sweep_plot`` (sweeps and stability);
* ``metadata``: provenance text chunks in every PNG;
* ``cli_*``: the ``riverstudy render-terrain`` and ``figure-*`` subcommands.
"""
