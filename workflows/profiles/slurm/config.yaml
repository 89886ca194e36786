# A SLURM cluster through Snakemake's executor plugin (pip install -e ".[slurm]"):
#   snakemake --workflow-profile workflows/profiles/slurm --configfile workflows/config/paper.yaml
# Every rule already declares threads and mem_mb; runtime and partition are set here.
# On your cluster: slurm_partition (and slurm_account if it wants one) and runtime [min];
# docs/cluster.md. Tested for real by tests/workflow/test_slurm.py on a one-node cluster
# (local-cluster.sh beside this file).
executor: slurm
jobs: 100
latency-wait: 60
rerun-incomplete: true
printshellcmds: true
show-failed-logs: true
retries: 1
default-resources:
  slurm_partition: "standard"
  runtime: 120
  mem_mb: 4000
set-resources:
  # the simulations' memory is the rule's own mem_mb (4000): the high-res runs of paper.yaml peak
  # at about 250 MB (benchmarks/simulate/*); 16 GB made each wait for a node with 16 GB free
  simulate:
    runtime: 720
