# The theory checks of section 4 and the supplement (progal.theory), sized by the profile's
# `theory` section, each writing results/<profile>/theory/<check>.json with its provenance and
# a verdict decided by a rule in code; the theory notebook draws them. `--report-only`: a
# verdict that fails is a result (in the file, and in the notebook), not a failed job.
THEORY_VARIANTS = [v for v in ("progal", "no_gac", "lang_to_fast") if v in config["variants"]]
assert len({detector_of(variant_config(v)) for v in THEORY_VARIANTS}) <= 1, "one detector"
THEORY = config["theory"]


def theory_checkpoints(wc=None):
    """Seed 0's trained networks of the variants the trained checks compare."""
    return {v: f"{RESULTS}/checkpoints/{v}/seed{SEEDS[0]}/policy.pt" for v in THEORY_VARIANTS}


rule theory_validate:
    output:
        f"{RESULTS}/theory/validate.json",
    log:
        f"{LOGS}/theory/validate.log",
    benchmark:
        f"{RESULTS}/benchmarks/theory_validate.tsv"
    params:
        n=" ".join(map(str, THEORY["sample_sizes"])),
    shell:
        "progal theory validate --n {params.n} --replicates {THEORY[replicates]} --report-only "
        "--out {output} > {log} 2>&1"


rule theory_infonce:
    output:
        f"{RESULTS}/theory/infonce.json",
    log:
        f"{LOGS}/theory/infonce.log",
    benchmark:
        f"{RESULTS}/benchmarks/theory_infonce.tsv"
    shell:
        "progal theory infonce --trials {THEORY[infonce_trials]} --out {output} > {log} 2>&1"


rule theory_trained:
    input:
        unpack(theory_checkpoints),
        # the validation frames perceived through the detector the compared variants use
        arrays=lambda wc: validation_arrays(THEORY_VARIANTS[0]),
        backbone=rules.pretrain_backbone.output,
    output:
        f"{RESULTS}/theory/{{check}}.json",
    wildcard_constraints:
        check="bound|bottleneck|lipschitz",
    log:
        f"{LOGS}/theory/{{check}}.log",
    benchmark:
        f"{RESULTS}/benchmarks/theory_{{check}}.tsv"
    params:
        checkpoints=lambda wc: " ".join(f"{v}={p}" for v, p in theory_checkpoints().items()),
    shell:
        "progal theory {wildcards.check} --checkpoint {params.checkpoints} --arrays {input.arrays} "
        "--backbone {input.backbone} --results {RESULTS} --trials {THEORY[bound_trials]} "
        "--replicates-power {THEORY[power_replicates]} --scenes {THEORY[lipschitz_scenes]} "
        "--report-only --out {output} > {log} 2>&1"


rule theory_selective:
    input:
        expand(rules.eval_cab.output, variant=evaluated("cab", VARIANTS), seed=SEEDS),
        expand(rules.rollout_nominal.output, variant=THEORY_VARIANTS, seed=SEEDS),
    output:
        f"{RESULTS}/theory/selective.json",
    log:
        f"{LOGS}/theory/selective.log",
    benchmark:
        f"{RESULTS}/benchmarks/theory_selective.tsv"
    shell:
        "progal theory selective --results {RESULTS} --boot {THEORY[boot]} --report-only "
        "--out {output} > {log} 2>&1"


THEORY_OUTPUTS = [
    *rules.theory_validate.output,
    *rules.theory_infonce.output,
    *(expand(rules.theory_trained.output, check=["bound", "bottleneck", "lipschitz"])
      if THEORY_VARIANTS else []),
    *rules.theory_selective.output,
]
