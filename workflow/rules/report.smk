# The notebooks: one rule per built table or figure (progal.workflow.targets), each running
# `progal notebook ID` (papermill) on the profile's results. `./reproduce.sh table ID` runs one.
# A notebook that reads the final evaluation's files waits for them (NOTEBOOK_INPUTS), so that
# it is drawn from them rather than before them.
from progal.workflow.targets import TARGETS

REPORT_TARGETS = [t for t in TARGETS.values() if t.built]

# What a notebook reads that this workflow writes, so that it runs after the rules that write
# it (a notebook run before them would say "not evaluated" for rows that were on their way).
PERTURBATION_RESULTS = [
    *expand(rules.eval_perturbations.output, variant=evaluated("perturbations", VARIANTS)),
    *expand(
        rules.eval_camera_recalibrated.output, variant=evaluated("camera_recalibrated", VARIANTS)
    ),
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
_CAB = expand(rules.eval_cab.output, variant=evaluated("cab", VARIANTS), seed=SEEDS)
_LI = expand(
    rules.eval_language_ignorance.output,
    variant=evaluated("language_ignorance", VARIANTS),
    seed=SEEDS,
)
_CONDITIONED = [v for v in ("cond_L", "cond_s", "cond_g") if v in VARIANTS]
NOTEBOOK_INPUTS.update({
    # every swept variant's selection, so that its sweep points (point.json) are all there
    "learning-curves": expand(rules.sweep_select.output, variant=SWEPT),
    "nominal": expand(rules.rollout_nominal.output, variant=VARIANTS, seed=SEEDS),
    "cab": _CAB,
    "risk-coverage": _CAB,
    "retrieval": expand(rules.eval_retrieval.output, variant=evaluated("retrieval", VARIANTS))
    + _LI,
    "success-li": expand(rules.rollout_nominal.output, variant=_CONDITIONED, seed=SEEDS)
    + [f for f in _LI if f.split("/")[-2] in _CONDITIONED],
    "latency": expand(rules.eval_latency.output, variant=evaluated("latency", VARIANTS)),
    # Lambda per instruction type (progal.theory.language) reads the final evaluation's files
    "theory": THEORY_OUTPUTS
    + [f for f in _LI if f.split("/")[-2] in ("progal", "base_vla", "no_gac", "lang_to_fast")],
})
# the claims read every table's files (progal.reporting.ours)
NOTEBOOK_INPUTS["claims"] = list(
    dict.fromkeys(
        [
            *PERTURBATION_RESULTS,
            *NOTEBOOK_INPUTS["nominal"],
            *_CAB,
            *NOTEBOOK_INPUTS["retrieval"],
            *NOTEBOOK_INPUTS["success-li"],
        ]
    )
)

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


# The replication report (paper/main.tex, progal.reporting.paper): every table and figure it
# names, from the notebooks' files; compiled to PDF where pdflatex is installed.
# `./reproduce.sh paper` runs it; it is not part of `all`, which needs no TeX.
rule build_paper:
    input:
        rules.reports.input,
        "paper/main.tex",
        "paper/departures.md",
        "paper/reproducibility.md",
    output:
        f"{RESULTS}/paper/build.json",
    log:
        f"{LOGS}/paper.log",
    benchmark:
        f"{RESULTS}/benchmarks/paper.tsv"
    shell:
        "progal paper --profile {CONFIGFILE} > {log} 2>&1"
