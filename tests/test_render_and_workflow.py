"""A real ManiSkill scene renders RGB-D on this machine, and the workflow parses."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

SNAKEMAKE = str(Path(sys.executable).parent / "snakemake")  # the venv's, beside this python


@pytest.mark.render
def test_pickcube_renders_rgbd_on_the_cpu() -> None:
    import gymnasium as gym
    import mani_skill.envs  # noqa: F401  (registers PickCube-v1)
    import numpy as np

    env = gym.make(
        "PickCube-v1", obs_mode="rgb+depth", render_backend="cpu", control_mode="pd_ee_delta_pose"
    )
    try:
        obs, _ = env.reset(seed=0)
        cam = obs["sensor_data"]["base_camera"]
        rgb, depth = cam["rgb"].numpy(), cam["depth"].numpy()
        assert rgb.shape[-1] == 3 and rgb.dtype == np.uint8
        assert rgb.std() > 5, "the frame is blank"
        assert depth.shape[-1] == 1 and (depth > 0).mean() > 0.5
    finally:
        env.close()


@pytest.mark.parametrize("profile", ["smoke", "default", "paper"])
@pytest.mark.slow  # a Snakemake dry run: 15-20 s
def test_workflow_dry_run(profile: str, repo_root) -> None:
    snakemake = SNAKEMAKE
    out = subprocess.run(
        [
            snakemake,
            "-s",
            "workflow/Snakefile",
            "--configfile",
            f"configs/{profile}.yaml",
            "--cores",
            "1",
            "--dry-run",
            "--quiet",
        ],
        cwd=repo_root,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stdout + out.stderr


def _forced_smoke_dry_run(repo_root, *args: str) -> subprocess.CompletedProcess:
    """``snakemake --dry-run --forceall`` of the smoke profile with ``args`` (targets, flags):
    the jobs the DAG holds, whatever is built already; the run must succeed."""
    cmd = [
        SNAKEMAKE,
        "-s",
        "workflow/Snakefile",
        "--configfile",
        "configs/smoke.yaml",
        "--cores",
        "1",
        "--dry-run",
        "--forceall",
        *args,
    ]
    out = subprocess.run(cmd, cwd=repo_root, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr
    return out


@pytest.mark.slow  # a Snakemake dry run: 15-20 s
def test_the_final_evaluation_is_part_of_the_dag(repo_root) -> None:
    """`all` reaches every rule of evaluate.smk (a forced dry run lists every job)."""
    out = _forced_smoke_dry_run(repo_root)
    text = out.stdout + out.stderr
    for rule in (
        "eval_perturbations",
        "eval_cab",
        "eval_language_ignorance",
        "eval_retrieval",
        "eval_latency",
    ):
        assert f"rule {rule}:" in text, f"{rule} missing from the smoke DAG"


@pytest.mark.slow  # a Snakemake dry run: 15-20 s
def test_the_perturbation_notebooks_run_after_the_perturbation_evaluation(repo_root) -> None:
    """A notebook run before eval_perturbations would report rows on their way as missing."""
    out = _forced_smoke_dry_run(
        repo_root, "--quiet", "rules", "--", "results/smoke/notebooks/10_robustness.ipynb"
    )
    for rule in ("eval_perturbations", "rollout_nominal", "table_robustness"):
        assert rule in out.stdout, f"{rule} is not upstream of the robustness notebook"


@pytest.mark.slow  # a Snakemake dry run through reproduce.sh: 20-30 s
def test_reproduce_table_plans_that_one_notebook_and_nothing_upstream(repo_root) -> None:
    """``./reproduce.sh table robustness`` on the default profile rebuilds the one notebook
    from the results on disk: in a checkout without the ignored caches (demos, arrays, seed 1
    and 2 weights) Snakemake otherwise planned 58 jobs, demos and trainings included."""
    import os

    env = {**os.environ, "PROGAL_REPRODUCE_DRY_RUN": "1"}
    out = subprocess.run(
        [str(repo_root / "reproduce.sh"), "table", "robustness", "--profile", "default"],
        cwd=repo_root,
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )
    text = out.stdout + out.stderr
    assert out.returncode == 0, text
    assert "--allowed-rules table_robustness --dry-run" in text
    planned = re.findall(r"^rule (\w+):", text, flags=re.M)
    assert planned == ["table_robustness"], planned


@pytest.mark.parametrize(
    ("target", "reads"),
    [
        ("figure_risk_coverage", ("eval_cab",)),
        ("table_latency", ("eval_latency",)),
        ("table_retrieval", ("eval_retrieval", "eval_language_ignorance")),
        ("table_nominal", ("rollout_nominal",)),
        ("figure_learning_curves", ("sweep_point", "sweep_select")),
    ],
)
@pytest.mark.slow  # a Snakemake dry run: 15-20 s
def test_a_notebook_waits_for_the_evaluation_it_reads(target: str, reads, repo_root) -> None:
    """Each evaluation notebook's rule has the evaluation's outputs as inputs (a forced dry
    run of the notebook's rule alone lists the evaluation's jobs), so the workflow never
    draws it before its files exist."""
    out = _forced_smoke_dry_run(repo_root, target)
    for rule in reads:
        assert f"rule {rule}:" in out.stdout + out.stderr, f"{target} does not wait for {rule}"


def test_evaluation_plan_names_registered_variants_only() -> None:
    from progal.config import ConfigError
    from progal.evaluation.plan import EVALUATIONS, evaluated
    from progal.models.configuration import VARIANTS

    for kind, variants in EVALUATIONS.items():
        assert set(variants) <= set(VARIANTS), kind
    assert evaluated("cab", ["base_vla", "progal", "no_slow"]) == ["progal", "base_vla"]
    with pytest.raises(ConfigError, match="choose one of"):
        evaluated("nominal_only", ["progal"])


@pytest.mark.slow  # a Snakemake dry run: 15-20 s
def test_slurm_profile_dry_run(repo_root) -> None:
    out = subprocess.run(
        [
            SNAKEMAKE,
            "-s",
            "workflow/Snakefile",
            "--configfile",
            "configs/paper.yaml",
            "--workflow-profile",
            "workflow/profiles/slurm",
            "--dry-run",
            "--quiet",
        ],
        cwd=repo_root,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stdout + out.stderr
