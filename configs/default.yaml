# The committed results: 3 seeds on the 2-core CPU. Its budget is <= 2 hours; the
# measured cost of every stage is in README ("Profiles and what they cost"), from the
# benchmark files the workflow writes.
name: default
description: the committed results; 3 seeds, every variant, on the 2-core CPU
seeds: [0, 1, 2]
variants: [progal, no_gac, no_slow, no_slow_phase, lang_to_fast, no_gsm, cond_L, cond_s, cond_g, entropy_only,
  progal_oracle, base_vla, base_oft, base_oft_oracle]
cores: 2
device: cpu
render: {resolution: 128}
demos: {episodes_per_suite: 200, workers: 2}
train: {steps: 6000, batch_size: 128}
eval: {episodes_per_cell: 10, perturbation_episodes: 2, breakdown_episodes: 10, retrieval_frames: 1000, li_scenes: 50, li_instructions: 4}
# The shared visual backbone, pretrained once on the demo frames (progal.config.BackboneConfig).
backbone: {steps: 8000, centre_weight: 0.25}
# The recorded tuning on validation scenes (progal.training.sweep): around (lr 1e-3, width
# 64, chunk 8, dropout 0) one axis at a time (lr 3e-4 and 3e-3; chunk for Base VLA only,
# OpenVLA's own 1 its other value; width and dropout for the baselines); every point trains
# once to the cap of 6000 steps and its snapshots at 1500 / 3000 / 6000 steps are scored on
# 40 validation episodes (10 a suite); the best (point, steps) trains every seed; the full
# model's ablations take its budget. The baselines' width stays 64 here: at 128 a training takes
# about 34 CPU minutes (train-bench), over this profile's 20 per model; the paper profile
# sweeps it.
sweep: {variants: [progal, base_vla, base_oft], lr: [0.001, 0.0003, 0.003], width: [64],
  chunk: [8, 1], dropout: [0.0, 0.1], curve: [1500, 3000, 6000], episodes_per_suite: 10}
