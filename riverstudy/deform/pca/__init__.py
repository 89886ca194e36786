"""Method B (paper section 4): fit the stored reference to a low-res target by per-group PCA.

Both particle sets are grouped along the flow; each group's centroid, trajectory tangent and
principal cross-section axes give a transform from reference to target (paper equation 2),
blended between neighbouring groups. The target is a cheap simulation on the new terrain.

- ``method.py``: ``PcaSettings``, grouping statistics, frames, transforms, blending and the
  degenerate cases (table in its docstring);
- ``sequence.py``: streamed statistics over the two sequences, the fit(s), the streamed
  application and the per-group reports;
- ``cli.py``: the ``deform-pca`` stage (variants B and B-flow).
"""
