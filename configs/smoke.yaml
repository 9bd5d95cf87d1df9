# Every stage at toy size: the whole pipeline, notebooks included, in <= 10 minutes on
# the 2-core CPU. CI runs it.
name: smoke
description: every stage, tiny sizes (CI)
seeds: [0]
variants: [progal, entropy_only, base_vla, base_oft]
cores: 2
device: cpu
render: {resolution: 64}
# max_steps: every evaluation episode is cut at 16 env steps (the suites' own limits, 200 and
# 400, are what every other profile keeps): the 4-step policies fail every episode, and
# rendering each of them to the limit was most of this profile's time; at 40 steps the
# rollouts were still most of it (the image baselines, chunk 1 here, render every step).
demos: {episodes_per_suite: 2, workers: 1}
train: {steps: 4, batch_size: 16}
eval: {episodes_per_cell: 1, perturbation_episodes: 1, breakdown_episodes: 1, retrieval_frames: 50, li_scenes: 1, li_instructions: 2,
  perturbation_levels: [5], latency_episodes: 4, cab_instructions: 2, max_steps: 16,
  workers: 1}
backbone: {steps: 4, max_frames: 32, channels: [8, 8, 16]}
sweep: {variants: [progal, base_vla, base_oft], lr: [0.001], width: [32], chunk: [1],
  curve: [2, 4], episodes_per_suite: 1}
# The theory checks at toy size (their verdicts mean nothing here; the code paths run).
theory: {sample_sizes: [200], replicates: 3, infonce_trials: 500, bound_trials: 2, power_replicates: 10,
  lipschitz_scenes: 1, boot: 100}
# The claims' intervals from fewer bootstrap replicates (the default's 2000 take about a minute).
report: {boot: 100}
