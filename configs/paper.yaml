# The sizes a GPU or a cluster can afford: more seeds, >= 50 episodes a cell.
# On a machine with a CUDA GPU, device "auto" trains and renders there.
name: paper
description: GPU or cluster scale; more seeds, >= 50 episodes a cell
seeds: [0, 1, 2, 3, 4]
variants: [progal, no_gac, no_slow, no_slow_phase, lang_to_fast, no_gsm, cond_L, cond_s, cond_g, entropy_only,
  progal_oracle, base_vla, base_oft, base_oft_oracle,
  # the pixel stand-ins: the same heads over the frozen backbone's patch tokens (GPU or cluster)
  base_vla_pixels, base_oft_pixels, base_oft_pixels_oracle]
cores: 16
device: auto
render: {resolution: 128}
demos: {episodes_per_suite: 500, workers: 8}
train: {steps: 30000, batch_size: 256}
eval: {episodes_per_cell: 50, perturbation_episodes: 10, breakdown_episodes: 50, retrieval_frames: 5000, li_scenes: 200, li_instructions: 8}
backbone: {steps: 20000, batch_size: 32, max_frames: 30000}
sweep: {variants: [progal, base_vla, base_oft, base_vla_pixels, base_oft_pixels], lr: [0.001, 0.0003, 0.0001], width: [128, 64, 256],
  chunk: [1, 8], curve: [7500, 15000, 30000], episodes_per_suite: 20}
