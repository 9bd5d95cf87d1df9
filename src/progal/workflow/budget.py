"""What a profile costs from scratch, priced by the stage times it has measured.

``progal budget --profile P`` lists every job of the profile's workflow as a run from an empty
results tree would schedule it (Snakemake's dry run with ``--forceall``) and prices each by
the CPU seconds of a benchmark file (``<results>/benchmarks/*.tsv``, one per job; the manifest
reads the same files):

- ``measured``: the job's own benchmark file, from a run of this profile;
- ``kin``: the median of the measured jobs of the same rule and variant (another seed of it);
- ``sweep point``: a final training of a swept variant that has no measured training is priced
  by the variant's measured sweep points, which train to the same cap and then roll out their
  validation snapshots (so an upper bound of the training alone);
- ``kin of R`` / ``sweep point of R``: the same, for the variant's reference R
  (:func:`progal.models.configuration.reference_of`: Base OFT for Base VLA and for
  base_oft_oracle, whose networks are of its kind), when the variant itself has none;
- ``the sweep's run``: the final training of the sweep seed of a swept variant whose selection
  is at the sweep's cap starts from the sweep point's finished run and trains nothing
  (:func:`progal.training.sweep.start_from_sweep`): priced at 0 until its own benchmark exists;
- ``measured, resumed``: a training job (a sweep point, a final training) that was
  interrupted and resumed measured only its last leg in its benchmark file; its price is the
  larger of that and the training seconds its record sums over every leg (``train.json``'s
  timing file, :func:`resumed_training_seconds`);
- ``rule``: the median of the measured jobs of the same rule (other variants: a rough guess,
  which the table flags);
- ``unpriced``: no job of the rule has run on this profile; counted, not guessed.

The projection is the priced CPU seconds and the wall time if the jobs packed the profile's
cores perfectly (CPU seconds / cores): a lower bound of a real run's wall time, which waits on
the DAG's critical path too. CPU time is used rather than wall time because the measured jobs
ran beside other work on the cores, which inflates their wall time and not their CPU time.
"""

from __future__ import annotations

import re
import statistics
import subprocess
from dataclasses import dataclass, field
from pathlib import Path

from progal.config import CONFIG_DIR, REPO_ROOT, ConfigError

_BLOCK = re.compile(r"^(?:local)?rule (\w+):$")


@dataclass
class PlannedJob:
    """One job of the dry run: its rule, wildcards, benchmark file and threads."""

    rule: str
    wildcards: dict[str, str] = field(default_factory=dict)
    benchmark: str | None = None
    threads: int = 1

    @property
    def variant(self) -> str | None:
        return self.wildcards.get("variant")


def parse_dry_run(text: str) -> list[PlannedJob]:
    """The jobs of ``snakemake --dry-run`` output (one block per job: ``rule NAME:`` and its
    indented ``benchmark:``, ``wildcards:`` and ``threads:`` lines)."""
    jobs: list[PlannedJob] = []
    for line in text.splitlines():
        m = _BLOCK.match(line.strip())
        if m:
            jobs.append(PlannedJob(m.group(1)))
            continue
        if not jobs or not line.startswith("    "):
            continue
        key, _, value = line.strip().partition(": ")
        if key == "benchmark":
            jobs[-1].benchmark = value
        elif key == "wildcards":
            jobs[-1].wildcards = dict(kv.split("=", 1) for kv in value.split(", ") if "=" in kv)
        elif key == "threads":
            jobs[-1].threads = int(value)
    return jobs


def profile_file(name_or_path: str) -> Path:
    """The YAML file of a profile argument, as :func:`progal.config.load_profile` finds it."""
    path = Path(name_or_path)
    return path if path.suffix in (".yaml", ".yml") else CONFIG_DIR / f"{name_or_path}.yaml"


def dry_run(name_or_path: str, cores: int) -> str:
    """Snakemake's dry run of the profile's default target from an empty results tree."""
    cmd = [
        "snakemake",
        "--snakefile",
        "workflow/Snakefile",
        "--configfile",
        str(profile_file(name_or_path).resolve()),
        "--dry-run",
        "--forceall",
        "--cores",
        str(cores),
    ]
    try:
        out = subprocess.run(cmd, cwd=REPO_ROOT, capture_output=True, text=True, check=False)
    except FileNotFoundError:
        raise ConfigError("snakemake is not on PATH: run through ./reproduce.sh") from None
    if out.returncode != 0:
        tail = (out.stderr or out.stdout).strip().splitlines()[-3:]
        raise ConfigError(f"the workflow's dry run failed: {' / '.join(tail)}")
    return out.stdout


def price(
    jobs: list[PlannedJob],
    measured: dict[str, float],
    reused: frozenset[str] = frozenset(),
    resumed: dict[str, float] | None = None,
) -> list[dict]:
    """One row per planned job: its CPU seconds and the basis of the price (module docstring).
    ``measured``: CPU seconds per benchmark file stem; ``reused``: the stems of final trainings
    that start from their sweep point's finished run (:func:`reused_trainings`); ``resumed``:
    the summed training seconds of resumed trainings (:func:`resumed_training_seconds`)."""
    resumed = {k: v for k, v in (resumed or {}).items() if k in measured and v > measured[k]}
    measured = {**measured, **resumed}  # kin prices read the corrected figures too

    def stem(job: PlannedJob) -> str | None:
        return Path(job.benchmark).stem if job.benchmark else None

    done = [(j, measured[stem(j)]) for j in jobs if stem(j) in measured]

    def median(pick) -> float | None:
        xs = [s for j, s in done if pick(j)]
        return statistics.median(xs) if xs else None

    def from_relatives(job: PlannedJob) -> tuple[str, float | None]:
        from progal.models.configuration import reference_of

        for v in dict.fromkeys([job.variant, reference_of(job.variant)]):
            of = "" if v == job.variant else f" of {v}"
            cpu = median(lambda k, v=v: k.rule == job.rule and k.variant == v)
            if cpu is not None:
                return f"kin{of}", cpu
            if job.rule == "train_policy":
                cpu = median(lambda k, v=v: k.rule == "sweep_point" and k.variant == v)
                if cpu is not None:
                    return f"sweep point{of}", cpu
        return "rule", None

    rows = []
    for j in sorted(jobs, key=lambda j: (j.rule, j.benchmark or "")):
        if j.benchmark is None:
            continue  # aggregate rules (all, sweep_select) do no work of their own
        basis, cpu = "measured", measured.get(stem(j))
        if stem(j) in resumed:
            basis = "measured, resumed"
        if cpu is None and stem(j) in reused:
            basis, cpu = "the sweep's run", 0.0
        if cpu is None and j.variant is not None:
            basis, cpu = from_relatives(j)
        if cpu is None:
            basis, cpu = "rule", median(lambda k, r=j.rule: k.rule == r)
        if cpu is None:
            basis = "unpriced"
        rows.append(
            {
                "rule": j.rule,
                "job": stem(j),
                "variant": j.variant or "",
                "threads": j.threads,
                "cpu_s": cpu,
                "basis": basis,
            }
        )
    return rows


def reused_trainings(profile) -> frozenset[str]:
    """The benchmark stems of the final trainings that will start from their sweep point's
    run: the sweep seed of each swept variant whose recorded selection is at the cap. (The
    sweep's layout and cap as :mod:`progal.training.sweep` defines them, read here without
    importing it: the workflow layer sits below the training layer.)"""
    from progal.utils.io import read_json

    cap = (profile.sweep.curve or (profile.train.steps,))[-1]
    out = set()
    for v in profile.sweep.variants:
        best = profile.results_dir / "sweep" / v / "best.json"
        if best.exists() and int(read_json(best)["steps"]) == cap:
            out.add(f"train_policy_{v}_seed{profile.sweep.seed}")
    return frozenset(out)


def resumed_training_seconds(profile, jobs: list[PlannedJob]) -> dict[str, float]:
    """Benchmark stem -> the training seconds summed over every leg, for each planned training
    job whose record says it resumed (``resumed_from`` > 0) from its own earlier legs, not
    from a sweep point's run (``started_from``, priced as reused). The records' layout is
    :mod:`progal.training.runs`' and :mod:`progal.training.sweep`'s, read here without
    importing them (the workflow layer sits below the training layer)."""
    from progal.utils.io import read_record

    out = {}
    for j in jobs:
        w = j.wildcards
        if j.rule == "sweep_point":
            path = profile.results_dir / "sweep" / w["variant"] / w["point"] / "train.json"
        elif j.rule == "train_policy":
            path = (
                profile.results_dir
                / "checkpoints"
                / w["variant"]
                / f"seed{w['seed']}"
                / "train.json"
            )
        else:
            continue
        if not (j.benchmark and path.exists()):
            continue
        rec = read_record(path)
        if rec.get("resumed_from") and "started_from" not in rec and "train_seconds" in rec:
            out[Path(j.benchmark).stem] = float(rec["train_seconds"])
    return out


def summary(rows: list[dict], cores: int) -> list[dict]:
    """Per rule: jobs, CPU seconds by basis, and the unpriced jobs; then the total with the
    perfectly packed wall time on ``cores`` (a lower bound)."""
    out: dict[str, dict] = {}
    for r in rows:
        s = out.setdefault(
            r["rule"],
            {"rule": r["rule"], "jobs": 0, "measured_s": 0.0, "estimated_s": 0.0, "unpriced": 0},
        )
        s["jobs"] += 1
        if r["basis"] == "unpriced":
            s["unpriced"] += 1
        elif r["basis"].startswith("measured"):
            s["measured_s"] += r["cpu_s"]
        else:
            s["estimated_s"] += r["cpu_s"]
    table = sorted(out.values(), key=lambda s: -(s["measured_s"] + s["estimated_s"]))
    cpu = sum(s["measured_s"] + s["estimated_s"] for s in table)
    total = {
        "rule": "[total]",
        "jobs": sum(s["jobs"] for s in table),
        "measured_s": sum(s["measured_s"] for s in table),
        "estimated_s": sum(s["estimated_s"] for s in table),
        "unpriced": sum(s["unpriced"] for s in table),
        "cpu_h": cpu / 3600,
        "wall_h_lower_bound": cpu / 3600 / cores,
    }
    return [*table, total]
