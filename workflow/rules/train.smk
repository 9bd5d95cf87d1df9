# Behaviour cloning of every (variant, seed) of the profile on the same demos and budget
# (progal.training). The shared visual backbone is pretrained once on the demo frames
# (pretrain_backbone); the GSM runs once over the demos per detector (build_arrays: learned,
# and oracle where a control variant needs it); each train job resumes from its
# train_state.pt when rerun. The backbone's pretraining takes both cores and every policy
# training one (progal.training.runs.TRAIN_THREADS, BACKBONE_THREADS: fixed in the code,
# since the weights' bits depend on the thread count, so two trainings share the two cores);
# rollouts, bound by the single-threaded renderer, take one each.
from progal.models.configuration import detector_of, trained_as, variant_config
from progal.training.runs import BACKBONE_THREADS, TRAIN_THREADS


rule pretrain_backbone:
    input:
        rules.demos.input,
    output:
        f"{RESULTS}/checkpoints/backbone/backbone.pt",
    log:
        f"{LOGS}/pretrain_backbone.log",
    benchmark:
        f"{RESULTS}/benchmarks/pretrain_backbone.tsv"
    threads: BACKBONE_THREADS
    shell:
        "OMP_NUM_THREADS={threads} progal pretrain-backbone --profile {CONFIGFILE} > {log} 2>&1"


rule build_arrays:
    input:
        rules.demos.input,
        lambda wc: rules.pretrain_backbone.output if wc.detector == "learned" else [],
    output:
        f"{RESULTS}/cache/train_arrays_{{detector}}.pt",
    log:
        f"{LOGS}/build_arrays_{{detector}}.log",
    benchmark:
        f"{RESULTS}/benchmarks/build_arrays_{{detector}}.tsv"
    threads: BACKBONE_THREADS
    shell:
        "progal arrays --profile {CONFIGFILE} --detector {wildcards.detector} > {log} 2>&1"


def variant_arrays(wc):
    """The training arrays of the detector the variant perceives through."""
    detector = detector_of(variant_config(wc.variant))
    return expand(rules.build_arrays.output, detector=detector)


SWEEP = config["sweep"]  # the Snakefile's validate fills absent keys from the schema's defaults
SWEPT = SWEEP["variants"]


def sweep_grid(variant):
    """The sweep's point names of a variant: progal.training.sweep.grid."""
    from progal.config import load_profile
    from progal.training.sweep import grid

    return grid(load_profile(CONFIGFILE), variant)


def selection(wc):
    """The best.json a variant's training reads: its own sweep's, or, when it is not swept,
    that of the variant it is tuned as (progal.models.configuration.tuned_as: the full model
    for its ablations, Base OFT for its oracle control; progal.training.sweep.selected)."""
    from progal.training.sweep import selection_source

    source = selection_source(wc.variant, SWEPT)
    return [] if source is None else [f"{RESULTS}/sweep/{source}/best.json"]


rule sweep_point:
    input:
        variant_arrays,
        # each snapshot's validation loss is recorded, on E_t of the variant's own detector
        lambda wc: validation_arrays(wc.variant),
    output:
        f"{RESULTS}/sweep/{{variant}}/{{point}}/point.json",
    log:
        f"{LOGS}/sweep/{{variant}}_{{point}}.log",
    benchmark:
        f"{RESULTS}/benchmarks/sweep_{{variant}}_{{point}}.tsv"
    threads: TRAIN_THREADS
    shell:
        "OMP_NUM_THREADS={threads} progal sweep-point --variant {wildcards.variant} --point {wildcards.point} "
        "--profile {CONFIGFILE} > {log} 2>&1"


rule sweep_validation:
    input:
        rules.pretrain_backbone.output,
    output:
        f"{RESULTS}/sweep/validation_arrays.pt",
    log:
        f"{LOGS}/sweep/validation.log",
    benchmark:
        f"{RESULTS}/benchmarks/sweep_validation.tsv"
    shell:
        "progal sweep-validation --profile {CONFIGFILE} > {log} 2>&1"


rule validation_arrays_detector:
    # the same validation demos, E_t perceived through another detector (entity retrieval
    # reads the arrays of the detector a variant perceives through)
    input:
        rules.sweep_validation.output,
    output:
        f"{RESULTS}/sweep/validation_arrays_{{detector}}.pt",
    wildcard_constraints:
        detector="learned",
    log:
        f"{LOGS}/sweep/validation_{{detector}}.log",
    benchmark:
        f"{RESULTS}/benchmarks/validation_arrays_{{detector}}.tsv"
    shell:
        "progal sweep-validation --profile {CONFIGFILE} --detector {wildcards.detector} "
        "> {log} 2>&1"


def validation_arrays(variant):
    """The validation arrays whose E_t come from the detector ``variant`` perceives through."""
    detector = detector_of(variant_config(variant))
    if detector == "oracle":
        return rules.sweep_validation.output[0]
    return f"{RESULTS}/sweep/validation_arrays_{detector}.pt"


rule sweep_select:
    input:
        lambda wc: validation_arrays(wc.variant),
        lambda wc: expand(rules.sweep_point.output, variant=wc.variant, point=sweep_grid(wc.variant)),
    output:
        f"{RESULTS}/sweep/{{variant}}/best.json",
    log:
        f"{LOGS}/sweep/{{variant}}_select.log",
    shell:
        "progal sweep-select --variant {wildcards.variant} --profile {CONFIGFILE} > {log} 2>&1"


rule train_policy:
    input:
        variant_arrays,
        selection,
    output:
        f"{RESULTS}/checkpoints/{{variant}}/seed{{seed}}/policy.pt",
    log:
        f"{LOGS}/train_policy/{{variant}}_seed{{seed}}.log",
    benchmark:
        f"{RESULTS}/benchmarks/train_policy_{{variant}}_seed{{seed}}.tsv"
    threads: TRAIN_THREADS
    shell:
        "OMP_NUM_THREADS={threads} progal train --variant {wildcards.variant} --seed {wildcards.seed} "
        "--profile {CONFIGFILE} > {log} 2>&1"


def trained_policy(wc):
    """The checkpoint a variant rolls out: its own, or the one it shares (entropy_only
    evaluates the full model's network with another clarify gate)."""
    return f"{RESULTS}/checkpoints/{trained_as(wc.variant)}/seed{wc.seed}/policy.pt"


rule rollout_nominal:
    input:
        trained_policy,
        rules.pretrain_backbone.output,
    output:
        f"{RESULTS}/rollouts/{{variant}}/seed{{seed}}/nominal.json",
    params:
        out=lambda wc: f"{RESULTS}/rollouts/{wc.variant}/seed{wc.seed}",
    log:
        f"{LOGS}/rollout_nominal/{{variant}}_seed{{seed}}.log",
    benchmark:
        f"{RESULTS}/benchmarks/rollout_nominal_{{variant}}_seed{{seed}}.tsv"
    shell:
        "progal rollout --variant {wildcards.variant} --seed {wildcards.seed} --split evaluation "
        "--profile {CONFIGFILE} --suite all --out {params.out} --json "
        "> {output}.part 2> {log} && mv {output}.part {output}"


rule models:
    input:
        expand(rules.rollout_nominal.output, variant=config["variants"], seed=config["seeds"]),


# The learned detector against the oracle on validation scenes (progal.perception.detector_eval):
# nominal, and under the perturbations that an oracle ignores and pixels do not.
DETECTOR_CONDITIONS = {"nominal": None, "sensor-gaussian-5": "sensor/gaussian:5",
                       "light-intensity-5": "light/intensity:5"}  # fmt: skip


rule evaluate_detector:
    input:
        rules.pretrain_backbone.output,
    output:
        f"{RESULTS}/detector_eval/{{condition}}.json",
    params:
        perturbation=lambda wc: (
            f"--perturbation {DETECTOR_CONDITIONS[wc.condition]}"
            if DETECTOR_CONDITIONS[wc.condition]
            else ""
        ),
    log:
        f"{LOGS}/evaluate_detector/{{condition}}.log",
    benchmark:
        f"{RESULTS}/benchmarks/evaluate_detector_{{condition}}.tsv"
    shell:
        "progal detector-eval --profile {CONFIGFILE} {params.perturbation} "
        "--episodes {config[eval][episodes_per_cell]} --out {output} > {log} 2>&1"


rule detectors:
    input:
        expand(rules.evaluate_detector.output, condition=DETECTOR_CONDITIONS),
