# Scripted-expert demonstrations, one job per suite (progal.envs.demos).
# The shards under the suite's folder are resumable: an interrupted job keeps its finished
# shards, and index.json (written last, atomically) is the output the later stages read.
# They go to results/<profile>/demos/ (git-ignored: regenerated, never committed).

DEMO_SUITES = ["spatial", "object", "goal", "long"]


rule record_demos:
    output:
        f"{RESULTS}/demos/{{suite}}/index.json",
    params:
        out=f"{RESULTS}/demos",
        episodes=config["demos"]["episodes_per_suite"],
        resolution=config["render"]["resolution"],
        workers=config["demos"].get("workers", 1),
        noise_fraction=config["demos"].get("noise_fraction", 0.5),
        noise_std=config["demos"].get("noise_std", 0.06),
    threads: config["demos"].get("workers", 1)
    log:
        f"{LOGS}/record_demos/{{suite}}.log",
    benchmark:
        f"{RESULTS}/benchmarks/record_demos_{{suite}}.tsv"
    shell:
        "progal demos --suite {wildcards.suite} --episodes {params.episodes} "
        "--out {params.out} --resolution {params.resolution} --workers {params.workers} "
        "--noise-fraction {params.noise_fraction} --noise-std {params.noise_std} "
        "> {log} 2>&1"


rule demos:
    input:
        expand(rules.record_demos.output, suite=DEMO_SUITES),
