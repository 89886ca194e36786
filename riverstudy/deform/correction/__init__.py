"""The incompressibility correction: move deformed particles until the water is not compressed.

A unilateral position-based density projection with the terrain as a hard floor, applied to
every frame of method A's or B's output (variants A+ and B+), in the method's own process
(``--correct``) or as a stage of its own.

- ``method.py``: ``CorrectionSettings`` and ``correct_positions`` on plain arrays (terrain
  floor, boundary samples, the Jacobi iteration's kernels);
- ``grid_projection.py``: the optional global first stage, a pressure-Poisson solve on a grid;
- ``sequence.py``: ``FrameCorrector`` and ``CorrectingWriter`` over sequences, the diagnostics;
- ``cli.py``: the ``correct`` stage.
"""
