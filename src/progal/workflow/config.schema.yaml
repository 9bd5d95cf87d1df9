$schema: "https://json-schema.org/draft/2020-12/schema"
title: progal profile
description: >
  One profile (configs/<name>.yaml) fixes every size of a run of the workflow. The same
  schema validates the profile in Python (progal.config.load_profile) and in the Snakefile.
  Every default is the dataclass's in progal.config, repeated here because the Snakefile's
  validate fills a profile's absent keys from them; progal.config.schema_disagreements (and
  its test) fails on any default or key that differs.
type: object
additionalProperties: false
required: [name, seeds, cores, device]
properties:
  name:
    type: string
    pattern: "^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$"
    description: >
      Profile name; results go to results/<name>/, so a plain name (no '/', no '..').
  description:
    type: string
    default: ""
    description: What the profile is for, and what it costs.
  seeds:
    type: array
    items: {type: integer, minimum: 0}
    minItems: 1
    uniqueItems: true
    description: Training and evaluation seeds (fixed lists, cleanrl-style).
  cores:
    type: integer
    minimum: 1
    description: Snakemake --cores on one machine.
  variants:
    type: array
    items: {type: string}
    minItems: 1
    uniqueItems: true
    default: [progal]
    description: Model variants trained and evaluated for every seed (progal variants lists them).
  device:
    enum: [auto, cpu, cuda]
    description: Torch and render device; auto takes CUDA when present.
  render:
    type: object
    default: {}
    additionalProperties: false
    properties:
      resolution:
        type: integer
        minimum: 32
        maximum: 512
        default: 128
        description: Square camera resolution in pixels.
  demos:
    type: object
    default: {}
    additionalProperties: false
    properties:
      episodes_per_suite:
        type: integer
        minimum: 1
        default: 4
        description: >
          Seeds tried per suite by the scripted expert; its failures (under 5%) are skipped,
          so slightly fewer demonstrations are stored.
      workers:
        type: integer
        minimum: 1
        default: 1
        description: Worker processes recording demonstrations (one env each).
      noise_fraction:
        type: number
        minimum: 0
        maximum: 1
        default: 0.5
        description: Fraction of episodes executed with DART noise (the clean action is the label).
      noise_std:
        type: number
        minimum: 0
        maximum: 0.3
        default: 0.06
        description: "Std of the DART noise on the position actions (0.05-0.08 suits; 0.15 is too much)."
  train:
    type: object
    default: {}
    additionalProperties: false
    properties:
      steps:
        type: integer
        minimum: 1
        default: 10
        description: Gradient steps per (variant, seed).
      batch_size:
        type: integer
        minimum: 1
        default: 32
      lr:
        type: number
        exclusiveMinimum: 0
        default: 0.001
        description: AdamW peak learning rate (the paper's 2e-5 is for a 7B backbone).
      weight_decay:
        type: number
        minimum: 0
        default: 0.0001
      warmup_steps:
        type: integer
        minimum: 0
        default: 100
        description: Linear warm-up steps (the paper uses linear warm-up).
      grad_clip:
        type: number
        exclusiveMinimum: 0
        default: 1.0
      checkpoint_every:
        type: integer
        minimum: 1
        default: 500
        description: Save a resumable checkpoint every this many steps.
      log_every:
        type: integer
        minimum: 1
        default: 50
        description: >
          Append a row to losses.jsonl beside the checkpoint every this many steps (the mean of
          each loss term over those steps, the lr, the training seconds); 6000 steps give 120.
  backbone:
    type: object
    default: {}
    additionalProperties: false
    description: >
      Pretraining of the shared visual backbone on the profile's demo frames
      (progal.config.BackboneConfig, whose docstring gives each key's meaning;
      the dataclass checks the ranges).
    properties:
      channels:
        {type: array, items: {type: integer, minimum: 4}, minItems: 3, maxItems: 3,
         default: [16, 32, 64]}
      steps: {type: integer, minimum: 1, default: 3000}
      batch_size: {type: integer, minimum: 1, default: 16}
      crop: {type: integer, minimum: 16, default: 64}
      lr: {type: number, exclusiveMinimum: 0, default: 0.003}
      frame_stride: {type: integer, minimum: 1, default: 4}
      max_frames: {type: integer, minimum: 1, default: 6000}
      centre_sigma: {type: number, exclusiveMinimum: 0, default: 1.5}
      min_pixels: {type: integer, minimum: 1, default: 15}
      brightness: {type: number, minimum: 0, exclusiveMaximum: 1, default: 0.4}
      contrast: {type: number, minimum: 0, exclusiveMaximum: 1, default: 0.4}
      saturation: {type: number, minimum: 0, exclusiveMaximum: 1, default: 0.4}
      noise_std: {type: number, minimum: 0, maximum: 0.5, default: 0.03}
      centre_weight: {type: number, minimum: 0, default: 1.0}
      seed: {type: integer, minimum: 0, default: 0}
      robot_class: {type: boolean, default: false}
      randomise: {type: number, minimum: 0, maximum: 1, default: 0.0}
  eval:
    type: object
    default: {}
    additionalProperties: false
    properties:
      episodes_per_cell:
        type: integer
        minimum: 1
        default: 2
        description: Nominal rollouts per (variant, seed, suite) cell.
      perturbation_episodes:
        type: integer
        minimum: 1
        default: 2
        description: Rollouts per (variant, seed, sub-dimension, level), spread over the suites.
      breakdown_episodes:
        type: integer
        minimum: 1
        default: 10
        description: Rollouts per cell of the breakdown table's four sub-dimensions.
      retrieval_frames:
        type: integer
        minimum: 2
        default: 1000
        description: Validation frames (queries) of the entity-retrieval table.
      li_scenes:
        type: integer
        minimum: 1
        default: 50
        description: Scenes per instruction type for the language-ignorance index Lambda.
      li_instructions:
        type: integer
        minimum: 2
        default: 4
        description: Probe instructions per scene for Lambda.
      perturbation_levels:
        type: array
        items: {type: integer, minimum: 1, maximum: 5}
        minItems: 1
        uniqueItems: true
        default: [1, 2, 3, 4, 5]
        description: The levels of every sub-dimension the perturbation benchmark rolls out.
      latency_episodes:
        type: integer
        minimum: 1
        default: 100
        description: Nominal validation episodes the latency table times per variant.
      cab_instructions:
        type: integer
        minimum: 0
        default: 0
        description: CAB instructions per split, evenly spaced (0 = every instruction).
      max_steps:
        type: integer
        minimum: 0
        default: 0
        description: >
          A cap on every evaluation episode's env steps (0 = each suite's own limit, 400 for
          Long and 200 for the others; profiles that report numbers keep 0).
      workers:
        type: integer
        minimum: 1
        default: 2
        description: >
          Worker processes (and the workflow's threads) of each perturbation evaluation; the
          rows do not depend on it.
  theory:
    type: object
    default: {}
    additionalProperties: false
    description: >
      The sizes of the theory checks (progal.config.TheoryConfig; progal theory CHECK): the
      estimators' validation, the synthetic InfoNCE check, the bound and the bottleneck test on
      trained checkpoints, the Lipschitz fit, and selective prediction's bootstrap.
    properties:
      sample_sizes:
        type: array
        items: {type: integer, minimum: 10}
        minItems: 1
        default: [500, 2000]
      replicates: {type: integer, minimum: 1, default: 30}
      infonce_trials: {type: integer, minimum: 1, default: 20000}
      bound_trials: {type: integer, minimum: 1, default: 20}
      power_replicates: {type: integer, minimum: 1, default: 200}
      lipschitz_scenes: {type: integer, minimum: 1, default: 10}
      boot: {type: integer, minimum: 1, default: 2000}
  report:
    type: object
    default: {}
    additionalProperties: false
    description: >
      What the notebooks compute from the results (progal.config.ReportConfig), passed to each
      notebook that declares the parameter: the claims' bootstrap replicates.
    properties:
      boot: {type: integer, minimum: 1, default: 2000}
  sweep:
    type: object
    default: {}
    additionalProperties: false
    description: >
      The recorded tuning on validation scenes (progal.config.SweepConfig): around the first
      value of each axis (lr; width and dropout for the baselines; chunk for Base VLA) one axis is
      varied at a time; each point trains seed `seed` to the cap (the last of `curve`) and its
      snapshots at the `curve` steps are scored on validation rollouts; the best (point,
      steps) is what every seed of the variant trains with.
    properties:
      variants:
        type: array
        items: {type: string}
        uniqueItems: true
        default: []
      seed:
        type: integer
        minimum: 0
        default: 0
      lr:
        type: array
        items: {type: number, exclusiveMinimum: 0}
        minItems: 1
        uniqueItems: true
        default: [0.001]
      width:
        type: array
        items: {type: integer, minimum: 16}
        minItems: 1
        uniqueItems: true
        default: [128]
        description: The image baselines' width (MonolithicConfig.dim; a multiple of its heads).
      chunk:
        type: array
        items: {type: integer, minimum: 1}
        minItems: 1
        uniqueItems: true
        default: [1]
        description: Base VLA's action-chunk lengths (1 is OpenVLA's own).
      dropout:
        type: array
        items: {type: number, minimum: 0, exclusiveMaximum: 1}
        minItems: 1
        uniqueItems: true
        default: [0.0]
        description: The baselines' residual dropout rates (MonolithicConfig.dropout; 0 first).
      curve:
        type: array
        items: {type: integer, minimum: 1}
        uniqueItems: true
        default: []
        description: Snapshot steps of the learning curve; the last is the cap (empty = train.steps).
      episodes_per_suite:
        type: integer
        minimum: 1
        default: 5
        description: Validation rollouts per suite and point.
