"""The cluster path for real: scripts/local-slurm.sh brings up a one-node SLURM cluster, the
workflow's record_environment rule runs through it as an sbatch job with the slurm workflow
profile, and the cluster goes down again (only when this test brought it up)."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

SNAKEMAKE = str(Path(sys.executable).parent / "snakemake")  # the venv's, beside this python
DAEMONS = ["slurmctld", "slurmd", "munged", "mungekey", "sbatch", "squeue", "scontrol", "srun"]


def _which(name: str) -> str | None:
    return shutil.which(name) or shutil.which(name, path="/usr/sbin:/usr/bin:/sbin:/bin")


def _skip_reason() -> str | None:
    if os.geteuid() != 0:
        return "needs root: slurmd and munged run as root (scripts/local-slurm.sh)"
    missing = [d for d in DAEMONS if _which(d) is None]
    if missing:
        return (
            f"Debian's SLURM packages are absent ({', '.join(missing)} not found): "
            "scripts/local-slurm.sh install"
        )
    return None


pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(_skip_reason() is not None, reason=_skip_reason() or ""),
]


def _cluster(repo_root: Path, verb: str, check: bool = True) -> subprocess.CompletedProcess:
    out = subprocess.run(
        ["bash", str(repo_root / "scripts/local-slurm.sh"), verb],
        capture_output=True,
        text=True,
        timeout=180,
    )
    if check:
        assert out.returncode == 0, f"local-slurm.sh {verb}:\n{out.stdout}{out.stderr}"
    return out


@pytest.fixture
def cluster(repo_root: Path):
    was_up = _cluster(repo_root, "status", check=False).returncode == 0
    _cluster(repo_root, "up")
    _cluster(repo_root, "up")  # idempotent: a second up only checks
    try:
        yield
    finally:
        if not was_up:
            _cluster(repo_root, "down")
            _cluster(repo_root, "down")  # and so is down


def test_one_rule_runs_as_a_slurm_job(repo_root: Path, tmp_path: Path, cluster) -> None:
    sinfo = subprocess.run(
        ["sinfo", "-h", "-o", "%P %a %D %t %N"], capture_output=True, text=True, check=True
    )
    assert re.search(r"^standard\* up 1 (idle|mix|alloc)", sinfo.stdout), sinfo.stdout

    out = subprocess.run(
        [
            SNAKEMAKE,
            "--snakefile",
            str(repo_root / "workflow/Snakefile"),
            "--configfile",
            str(repo_root / "configs/smoke.yaml"),
            "--directory",
            str(tmp_path),
            "--workflow-profile",
            str(repo_root / "workflow/profiles/slurm"),
            "--slurm-keep-successful-logs",
            "--slurm-init-seconds-before-status-checks",
            "5",
            "--cores",
            "1",
            "record_environment",
        ],
        capture_output=True,
        text=True,
        timeout=240,
    )
    assert out.returncode == 0, out.stdout + out.stderr
    doctor = tmp_path / "results/smoke/record_environment/doctor.json"
    assert doctor.stat().st_size > 0

    # The job ran under SLURM: its log is named by the SLURM job id, and the controller
    # (MinJobAge one hour) still knows it as COMPLETED, on the rule's resources.
    logs = list((tmp_path / ".snakemake/slurm_logs/rule_record_environment").glob("*.log"))
    assert len(logs) == 1, out.stderr
    jobid = logs[0].stem
    assert jobid.isdigit()
    job = subprocess.run(
        ["scontrol", "show", "job", jobid], capture_output=True, text=True, check=True
    ).stdout
    assert "JobState=COMPLETED" in job, job
    assert "Partition=standard" in job, job
    assert re.search(r"MinMemoryNode=2000M", job), job  # set-resources: record_environment
    assert "TimeLimit=00:10:00" in job, job
