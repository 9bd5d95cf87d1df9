# Behaviour cloning of every (variant, seed) of the profile on the same demos and budget
# (progal.training). The GSM runs once over the demos (build_arrays); each train job resumes
# from its train_state.pt when rerun.


rule build_arrays:
    input:
        rules.demos.input,
    output:
        f"{RESULTS}/cache/train_arrays.pt",
    log:
        f"{LOGS}/build_arrays.log",
    benchmark:
        f"{RESULTS}/benchmarks/build_arrays.tsv"
    shell:
        "progal arrays --profile {CONFIGFILE} > {log} 2>&1"


rule train_policy:
    input:
        rules.build_arrays.output,
    output:
        f"{RESULTS}/checkpoints/{{variant}}/seed{{seed}}/policy.pt",
    log:
        f"{LOGS}/train_policy/{{variant}}_seed{{seed}}.log",
    benchmark:
        f"{RESULTS}/benchmarks/train_policy_{{variant}}_seed{{seed}}.tsv"
    shell:
        "progal train --variant {wildcards.variant} --seed {wildcards.seed} "
        "--profile {CONFIGFILE} > {log} 2>&1"


rule rollout_nominal:
    input:
        rules.train_policy.output,
    output:
        f"{RESULTS}/rollouts/{{variant}}/seed{{seed}}/nominal.json",
    params:
        out=lambda wc: f"{RESULTS}/rollouts/{wc.variant}/seed{wc.seed}",
    log:
        f"{LOGS}/rollout_nominal/{{variant}}_seed{{seed}}.log",
    benchmark:
        f"{RESULTS}/benchmarks/rollout_nominal_{{variant}}_seed{{seed}}.tsv"
    shell:
        "progal rollout --variant {wildcards.variant} --seed {wildcards.seed} "
        "--profile {CONFIGFILE} --suite all --out {params.out} --json "
        "> {output}.part 2> {log} && mv {output}.part {output}"


rule models:
    input:
        expand(rules.rollout_nominal.output, variant=config["variants"], seed=config["seeds"]),
