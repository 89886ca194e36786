# Local runs: `snakemake --workflow-profile workflows/profiles/local`
cores: all
printshellcmds: true
rerun-incomplete: true
show-failed-logs: true
