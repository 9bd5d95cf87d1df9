# The notebooks: one rule per built table or figure (progal.workflow.targets), each running
# `progal notebook ID` (papermill) on the profile's results. `./reproduce.sh table ID` runs one.
from progal.workflow.targets import TARGETS

REPORT_TARGETS = [t for t in TARGETS.values() if t.built]

# What a notebook reads that this workflow writes, so that it runs after the rules that write
# it (a notebook run before them would say "not evaluated" for rows that were on their way).
PERTURBATION_RESULTS = [
    *expand(rules.eval_perturbations.output, variant=evaluated("perturbations", VARIANTS)),
    *expand(
        rules.rollout_nominal.output, variant=evaluated("perturbations", VARIANTS), seed=SEEDS
    ),
]
NOTEBOOK_INPUTS = {
    "robustness": PERTURBATION_RESULTS,
    "breakdown": PERTURBATION_RESULTS,
    "failure": PERTURBATION_RESULTS,
    "suites": PERTURBATION_RESULTS,
}

for _target in REPORT_TARGETS:

    rule:
        name:
            _target.rule
        input:
            [f"notebooks/{_target.stem}.py", *NOTEBOOK_INPUTS.get(_target.id, [])],
        output:
            f"{RESULTS}/notebooks/{_target.stem}.ipynb",
        params:
            id=_target.id,
        log:
            f"{LOGS}/notebooks/{_target.stem}.log",
        benchmark:
            f"{RESULTS}/benchmarks/notebook_{_target.stem}.tsv"
        shell:
            "progal notebook {params.id} --profile {CONFIGFILE} > {log} 2>&1"


rule reports:
    input:
        [f"{RESULTS}/notebooks/{t.stem}.ipynb" for t in REPORT_TARGETS],
