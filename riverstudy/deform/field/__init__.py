"""Method A (paper section 3): move particles by a displacement field smoothed over a lattice.

Point pairs on the base and the deformed terrain fix the field at lattice nodes; the discrete
Laplace equation fills in the rest; every particle of every stored frame moves by the
trilinearly interpolated field. No simulation on the new terrain is needed.

- ``lattice.py``: the regular lattice carrying the field;
- ``multigrid.py``, ``laplace.py``: the Laplace system and its solvers (multigrid-preconditioned
  CG, sparse LU);
- ``method.py``: ``FieldSettings``, correspondences onto the lattice, field evaluation,
  particle moves;
- ``sequence.py``: ``deform_sequence``, the whole pipeline over a stored sequence, and the
  field file;
- ``cli.py``: the ``deform-field`` stage.
"""
