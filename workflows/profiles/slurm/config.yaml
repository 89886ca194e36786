# A SLURM cluster through Snakemake's executor plugin (pip install -e ".[slurm]"):
#   snakemake --workflow-profile workflows/profiles/slurm --configfile workflows/config/paper.yaml
# Every rule already declares threads and mem_mb; runtime and partition are set here.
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
  simulate:
    runtime: 720
    mem_mb: 16000
