"""Deform stored particle data to fit a changed terrain: one folder ("room") per method.

- ``field/``: method A, a Laplace-smoothed displacement field from terrain correspondences;
- ``pca/``: method B, per-group PCA transforms fitting the reference to a low-res target;
- ``transfer/``: method C, the reference carried onto the low-res target by optimal transport;
- ``correction/``: the incompressibility correction that turns A, B and C into A+, B+ and C+;
- ``stage.py``: what the deform stage CLIs share (``--correct``, the output writer, diagnostics).

Every room has the same layers, read top to bottom:

- ``method.py``: the method on plain numpy arrays (Numba kernels beside the functions that call
  them; a large method splits by concern, as ``field/`` keeps ``lattice.py``, ``laplace.py``
  and ``multigrid.py``), and the method's settings dataclass with ``from_config``;
- ``sequence.py``: the method over particle sequences, one frame in memory at a time, and the
  files it reads and writes besides them;
- ``cli.py``: the stage, ``configure(parser)`` / ``run(args)``, listed in ``riverstudy.cli``:
  it parses arguments, loads the config, calls ``sequence.py`` and writes the outputs.

A new method C gets a folder of its own with these three files (its CLI using ``stage.py`` for
``--correct``), one line in ``riverstudy.cli.STAGES`` and a rule in ``workflows/rules/deform.smk``;
nothing in the other rooms changes.
"""
