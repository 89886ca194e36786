# For tests: a two-level scaling study on the tiny river, laid over tiny.yaml:
#   snakemake --cores all --configfile workflows/config/tiny.yaml workflows/config/tiny-scaling.yaml
# (Snakemake merges the two files, this one last.) No sweep: the levels are what is tested.
study:
  name: tiny-scaling
sweeps:
  table: null
scaling:
  levels: [0.008, 0.0065]
  cluster_levels: [0.005]
