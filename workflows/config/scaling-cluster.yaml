# The scaling study with its cluster levels (scaling.cluster_levels: 1.8 and 1.25 mm), laid over scaling.yaml:
#   snakemake --workflow-profile workflows/profiles/slurm \
#             --configfile workflows/config/scaling.yaml workflows/config/scaling-cluster.yaml
# (Snakemake merges the files, this one last; every level already run is reused.)
scaling:
  run_cluster_levels: true
