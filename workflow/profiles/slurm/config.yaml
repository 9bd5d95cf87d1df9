# A SLURM cluster through snakemake-executor-plugin-slurm (pinned in environment.lock):
#   ./reproduce.sh --profile paper --cluster slurm
# Adjust the partition and account to your site; GPU rules ask for a GPU through slurm_extra.
executor: slurm
jobs: 64
printshellcmds: true
rerun-incomplete: true
latency-wait: 60
default-resources:
  slurm_partition: "standard"
  runtime: 240
  mem_mb: 16000
  cpus_per_task: 4
