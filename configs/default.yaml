# The committed results: 3 seeds on the 2-core CPU. SPEC section 10 asks for <= 2 hours; at
# the budget the full model needs (6000 steps x 128: 76% nominal success at 3000 steps, 86% at
# 6000, dev runs of seeds 0-1) every variant and the baseline sweep together take about 4.5
# hours here (README, "Profiles and what they cost", from `progal train-bench`).
name: default
description: the committed results; 3 seeds, every variant, on the 2-core CPU
seeds: [0, 1, 2]
variants: [progal, no_gac, no_slow, lang_to_fast, no_gsm, cond_L, cond_s, cond_g, entropy_only,
  base_vla, base_oft]
cores: 2
device: cpu
render: {resolution: 128}
demos: {episodes_per_suite: 200, workers: 2}
train: {steps: 6000, batch_size: 128}
eval: {episodes_per_cell: 10}
# The shared visual backbone, pretrained once on the demo frames (progal.config.BackboneConfig).
backbone: {steps: 5000}
# The baselines' recorded sweep: around (lr 1e-3, width 64, 1500 steps) one axis at a time;
# the selected lr and width then train every seed for the shared 6000 steps.
sweep: {variants: [base_vla, base_oft], lr: [0.001, 0.0003], width: [64, 128],
  steps: [1500, 3000], episodes_per_suite: 5}
