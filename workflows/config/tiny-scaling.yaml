# For tests: the tiny study with a second, finer level (a two-level scaling study), laid over tiny.yaml:
#   snakemake --cores all --configfile workflows/config/tiny.yaml workflows/config/tiny-scaling.yaml
# (Snakemake merges the files, this one last.) It only adds: the tiny study's products are its
# 8 mm level, reused as they are where the tiny study has run; 5 mm is listed for a cluster.
scaling:
  levels: [0.008, 0.0065]
  cluster_levels: [0.005]
