# The machine a run was made on, recorded before anything else runs.


rule record_environment:
    output:
        f"{RESULTS}/record_environment/doctor.json",
    log:
        f"{LOGS}/record_environment.log",
    benchmark:
        f"{RESULTS}/benchmarks/record_environment.tsv"
    shell:
        "progal doctor --json > {output}.part 2> {log} && mv {output}.part {output}"
