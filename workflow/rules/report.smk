# The notebooks: one rule per built table or figure (progal.workflow.targets), each running
# `progal notebook ID` (papermill) on the profile's results. `./reproduce.sh table ID` runs one.
from progal.workflow.targets import TARGETS

REPORT_TARGETS = [t for t in TARGETS.values() if t.built]

for _target in REPORT_TARGETS:

    rule:
        name:
            _target.rule
        input:
            f"notebooks/{_target.stem}.py",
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
