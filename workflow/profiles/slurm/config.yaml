# A SLURM cluster through snakemake-executor-plugin-slurm (pinned in environment.lock):
#   ./reproduce.sh --profile paper --cluster slurm
# Every rule is one sbatch job. Point it at your site here (README, "The cluster path"):
# the partition and account under default-resources, the time limit (runtime, minutes)
# and memory (mem_mb) of each rule under set-resources. CPUs per job are the rule's
# threads (workflow/rules/*.smk), never set here, so one rule's CPU request follows the
# progal profile (demos use demos.workers). scripts/local-slurm.sh builds a one-node
# cluster whose partition is 'standard', so the smoke profile runs through this file as is.
executor: slurm
jobs: 64
printshellcmds: true
rerun-incomplete: true
latency-wait: 60
# Poll job states with squeue, not sacct: sacct needs slurmdbd (an accounting database),
# and without one it prints "Slurm accounting storage is disabled" and exits 0 with no job
# lines. squeue shows a finished job for the controller's MinJobAge seconds; when that is
# below 3 x the first check interval and sacct exists, the plugin falls back to sacct by
# itself, so sites with accounting lose nothing.
slurm-status-command: squeue
# The first status check after 20 s, not the plugin's 40 s (the interval grows by 10 s to
# 180 s while nothing finishes): the smoke profile's jobs take seconds.
slurm-init-seconds-before-status-checks: 20
default-resources:
  slurm_partition: "standard"
  # slurm_account: "my_project"   # when your site requires one (else the plugin guesses)
  runtime: 60
  mem_mb: 4000
set-resources:
  record_environment: {runtime: 10, mem_mb: 2000}
  record_demos: {runtime: 240, mem_mb: 8000}
  pretrain_backbone: {runtime: 480, mem_mb: 16000}
  build_arrays: {runtime: 240, mem_mb: 16000}
  sweep_validation: {runtime: 120, mem_mb: 8000}
  sweep_point: {runtime: 720, mem_mb: 16000}
  sweep_select: {runtime: 30, mem_mb: 4000}
  train_policy: {runtime: 720, mem_mb: 16000}
  rollout_nominal: {runtime: 240, mem_mb: 8000}
  evaluate_detector: {runtime: 120, mem_mb: 8000}
  # A GPU for the training rules, e.g.:
  # train_policy: {runtime: 720, mem_mb: 16000, slurm_extra: "'--gres=gpu:1'"}
