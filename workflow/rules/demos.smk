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
        workers=config["demos"]["workers"],
        noise_fraction=config["demos"]["noise_fraction"],
        noise_std=config["demos"]["noise_std"],
    threads: config["demos"]["workers"]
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
