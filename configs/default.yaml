# The committed results: 3 seeds, <= 2 hours wall time on the 2-core CPU (SPEC section 10).
name: default
description: the committed results; 3 seeds on the 2-core CPU
seeds: [0, 1, 2]
variants: [progal, no_gac, no_slow, lang_to_fast, base_vla, base_oft]
cores: 2
device: cpu
render: {resolution: 128}
demos: {episodes_per_suite: 200, workers: 2}
train: {steps: 12000, batch_size: 128}
eval: {episodes_per_cell: 10}
