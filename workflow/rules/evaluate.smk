# The final evaluation (progal.evaluation.plan.EVALUATIONS: which variant goes through which
# benchmark): the perturbation suite, the Custom Ambiguity Benchmark, the language-ignorance
# index, entity retrieval and latency. Every rollout rule reads the evaluation block once
# (--final); each command resumes from the rows it already wrote when rerun.
from progal.evaluation.plan import evaluated


def seed_policies(wc):
    """Every training seed's checkpoint of the variant (or of the network it shares)."""
    return [f"{RESULTS}/checkpoints/{trained_as(wc.variant)}/seed{s}/policy.pt" for s in config["seeds"]]


rule eval_perturbations:
    input:
        seed_policies,
        rules.pretrain_backbone.output,
    output:
        f"{RESULTS}/eval/perturbations/evaluation/{{variant}}/table.json",
    log:
        f"{LOGS}/eval/perturbations_{{variant}}.log",
    benchmark:
        f"{RESULTS}/benchmarks/eval_perturbations_{{variant}}.tsv"
    threads: config["eval"]["workers"]
    shell:
        "progal eval --benchmark perturbations --variant {wildcards.variant} --split evaluation "
        "--final --workers {threads} --profile {CONFIGFILE} --json > {output}.part 2> {log} "
        "&& mv {output}.part {output}"


rule eval_camera_recalibrated:
    # the Camera dimension again, the GSM given each perturbed camera's true calibration
    input:
        seed_policies,
        rules.pretrain_backbone.output,
    output:
        f"{RESULTS}/eval/perturbations_recalibrated/evaluation/{{variant}}/table.json",
    log:
        f"{LOGS}/eval/perturbations_recalibrated_{{variant}}.log",
    benchmark:
        f"{RESULTS}/benchmarks/eval_camera_recalibrated_{{variant}}.tsv"
    threads: config["eval"]["workers"]
    shell:
        "progal eval --benchmark perturbations --variant {wildcards.variant} --split evaluation "
        "--only camera --recalibrated --final --workers {threads} --profile {CONFIGFILE} --json "
        "> {output}.part 2> {log} && mv {output}.part {output}"


rule eval_cab:
    input:
        trained_policy,
        rules.pretrain_backbone.output,
    output:
        f"{RESULTS}/eval/cab/{{variant}}/seed{{seed}}_metrics.json",
    log:
        f"{LOGS}/eval/cab_{{variant}}_seed{{seed}}.log",
    benchmark:
        f"{RESULTS}/benchmarks/eval_cab_{{variant}}_seed{{seed}}.tsv"
    shell:
        "progal cab-eval --variant {wildcards.variant} --seed {wildcards.seed} --final "
        "--profile {CONFIGFILE} > {log} 2>&1"


rule eval_language_ignorance:
    input:
        trained_policy,
        rules.pretrain_backbone.output,
    output:
        f"{RESULTS}/eval/language_ignorance/evaluation/{{variant}}/seed{{seed}}.json",
    log:
        f"{LOGS}/eval/language_ignorance_{{variant}}_seed{{seed}}.log",
    benchmark:
        f"{RESULTS}/benchmarks/eval_language_ignorance_{{variant}}_seed{{seed}}.tsv"
    shell:
        "progal language-ignorance --variant {wildcards.variant} --seed {wildcards.seed} "
        "--split evaluation --final --profile {CONFIGFILE} > {log} 2>&1"


rule eval_retrieval:
    input:
        f"{RESULTS}/checkpoints/{{variant}}/seed{config['seeds'][0]}/policy.pt",
        lambda wc: validation_arrays(wc.variant),
        rules.sweep_validation.output,  # the demos' records (Base VLA's nominal camera)
    output:
        f"{RESULTS}/eval/retrieval/{{variant}}.json",
    log:
        f"{LOGS}/eval/retrieval_{{variant}}.log",
    benchmark:
        f"{RESULTS}/benchmarks/eval_retrieval_{{variant}}.tsv"
    shell:
        "progal retrieval --variant {wildcards.variant} --seed {config[seeds][0]} "
        "--profile {CONFIGFILE} > {log} 2>&1"


rule eval_latency:
    input:
        f"{RESULTS}/checkpoints/{{variant}}/seed{config['seeds'][0]}/policy.pt",
        rules.pretrain_backbone.output,
    output:
        f"{RESULTS}/eval/latency/{{variant}}.json",
    log:
        f"{LOGS}/eval/latency_{{variant}}.log",
    benchmark:
        f"{RESULTS}/benchmarks/eval_latency_{{variant}}.tsv"
    shell:
        "progal latency --variant {wildcards.variant} --seed {config[seeds][0]} "
        "--profile {CONFIGFILE} > {log} 2>&1"


VARIANTS = config["variants"]
SEEDS = config["seeds"]


rule evaluations:
    input:
        expand(rules.eval_perturbations.output, variant=evaluated("perturbations", VARIANTS)),
        expand(
            rules.eval_camera_recalibrated.output,
            variant=evaluated("camera_recalibrated", VARIANTS),
        ),
        expand(rules.eval_cab.output, variant=evaluated("cab", VARIANTS), seed=SEEDS),
        expand(
            rules.eval_language_ignorance.output,
            variant=evaluated("language_ignorance", VARIANTS),
            seed=SEEDS,
        ),
        expand(rules.eval_retrieval.output, variant=evaluated("retrieval", VARIANTS)),
        expand(rules.eval_latency.output, variant=evaluated("latency", VARIANTS)),
