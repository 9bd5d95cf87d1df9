# A diagnostic run, not a shipped profile: Base OFT at the default profile's budget (6000 steps
# x 128, the default demos) on seed 0, at the sweep's base point (lr 1e-3, width 64), made
# before the default profile's sweep had run, to see where the baseline stands.
name: oft_probe
description: Base OFT seed 0 at the default budget, unswept (diagnostic)
seeds: [0]
variants: [base_oft]
cores: 2
device: cpu
render: {resolution: 128}
demos: {episodes_per_suite: 200, workers: 2}
train: {steps: 6000, batch_size: 128}
eval: {episodes_per_cell: 10}
