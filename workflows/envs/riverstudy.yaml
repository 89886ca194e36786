# The software every rule uses: the riverstudy package itself (editable, from this checkout).
# The README's install (a virtual environment with `pip install -e .`) is the supported way;
# this file lets `snakemake --use-conda` build the same environment.
channels:
  - conda-forge
dependencies:
  - python=3.11
  - pip
  - pango   # WeasyPrint (the PDF report) prints through it
  - pip:
      - -e ../..[pdf]
