"""Method C (beyond the paper): carry the stored high-res water onto the low-res target, mass for mass.

Per frame, an optimal transport plan between the two sets' volumes (binned on a lattice) says
where each part of the reference's water goes; its displacements are the constraints of
method A's Laplace lattice, so the map is smooth and the reference's detail below the lattice
survives; velocities take the target's large scales and keep the reference's small ones.

- ``method.py``: ``TransferSettings``, binning, the plan, the field, the velocities, the fits in time
  (``TimeKernel``, ``SmoothedFields``, ``PathSmoother``);
- ``sequence.py``: ``transfer_sequence``, the method over a reference and a target sequence;
- ``cli.py``: the ``deform-transfer`` stage (``--correct``: variant C+).
"""
