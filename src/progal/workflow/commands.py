"""``progal targets``: the tables and figures, and whether each is built yet."""

from __future__ import annotations

import argparse

from progal.command_registry import command
from progal.config import ConfigError, load_profile
from progal.utils.tables import print_table
from progal.workflow.targets import TARGETS, get_target


def _configure(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--check",
        nargs=2,
        metavar=("KIND", "ID"),
        help="exit 0 if the table/figure ID is built, else say why and exit 2",
    )


@command("targets", "list the tables and figures the workflow regenerates", _configure, table=True)
def targets(args: argparse.Namespace) -> int:
    if args.check:
        kind, target_id = args.check
        target = get_target(kind, target_id)
        print(target.notebook)
        return 0
    rows = [
        {
            "id": t.id,
            "kind": t.kind,
            "paper": t.paper_ref,
            "content": t.content,
            "built": "yes" if t.built else "not yet",
        }
        for t in TARGETS.values()
    ]
    print_table(rows, as_json=args.json)
    return 0


def _configure_profile(p: argparse.ArgumentParser) -> None:
    p.add_argument("name", help="profile name (configs/<name>.yaml) or a YAML path")
    p.add_argument("--field", help="print one top-level field only (for scripts)")


@command("profile", "validate a profile and print it resolved", _configure_profile, table=True)
def profile(args: argparse.Namespace) -> int:
    prof = load_profile(args.name)
    data = prof.to_dict()
    if args.field:
        if args.field not in data:
            raise ConfigError(f"no field {args.field!r}: fields are {', '.join(data)}")
        print(data[args.field])
        return 0
    rows = [{"key": k, "value": v} for k, v in data.items()]
    print_table(rows, as_json=args.json)
    return 0


def _configure_notebook(p: argparse.ArgumentParser) -> None:
    p.add_argument("id", help="a table or figure id (progal targets lists them)")


@command(
    "notebook",
    "execute one target's notebook with papermill on the profile's results",
    _configure_notebook,
    profile=True,
)
def notebook(args: argparse.Namespace) -> int:
    """jupytext source -> executed notebook under ``results/<profile>/notebooks/``; its
    parameters are the profile's results directory and the target's output directory."""
    out = run_notebook(get_target("any", args.id), load_profile(args.profile))
    print(out)
    return 0


def run_notebook(target, profile, overrides: dict | None = None):  # -> Path
    """Execute ``target``'s notebook on ``profile``'s results (:func:`notebook_parameters`),
    with ``overrides`` for parameters its cell declares (a test's, such as the claims
    notebook's ``ours_path``): the executed copy, its timings beside it."""
    import json
    import os
    import tempfile
    from pathlib import Path

    import jupytext
    import papermill
    from papermill.exceptions import PapermillExecutionError

    from progal.config import REPO_ROOT, repo_relative
    from progal.utils.io import atomic_write_json

    out = profile.results_dir / "notebooks" / f"{target.stem}.ipynb"
    out.parent.mkdir(parents=True, exist_ok=True)
    params = notebook_parameters(target, profile)
    if overrides:
        unknown = sorted(set(overrides) - set(declared_parameters(target)))
        if unknown:
            raise ConfigError(f"{target.source.name} declares no parameter {', '.join(unknown)}")
        params.update(overrides)
    # matplotlib stamps a PDF with its creation time unless SOURCE_DATE_EPOCH says which:
    # the kernel inherits it, so a redrawn figure has the same bytes when its data does
    os.environ.setdefault("SOURCE_DATE_EPOCH", "0")
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / f"{target.stem}.ipynb"
        jupytext.write(jupytext.read(target.source), src)
        partial = Path(tmp) / "executed.ipynb"
        try:
            papermill.execute_notebook(
                str(src),
                str(partial),
                parameters=params,
                kernel_name="python3",
                cwd=str(REPO_ROOT),
                progress_bar=False,
                log_output=False,
            )
        except PapermillExecutionError as err:
            failed = out.with_suffix(".failed.ipynb")
            os.replace(partial, failed)
            raise ConfigError(
                f"{target.source.name} failed in cell {err.exec_count}: "
                f"{err.ename}: {err.evalue} (the executed copy: {failed})"
            ) from None
        # papermill records the temporary paths it ran from: keep repository paths instead
        # (no machine paths in results, and the same bytes for the same run)
        nb = json.loads(partial.read_text())
        nb.setdefault("metadata", {}).setdefault("papermill", {}).update(
            input_path=repo_relative(target.source), output_path=repo_relative(out)
        )
        timing = split_timings(nb)
        partial.write_text(json.dumps(nb, indent=1, ensure_ascii=False) + "\n")
        atomic_write_json(out.with_suffix(".timing.json"), timing)
        os.replace(partial, out)
    return out


#: The profile's settings a notebook receives when its parameters cell declares them.
PROFILE_PARAMETERS = {"boot": lambda profile: profile.report.boot}


def declared_parameters(target) -> dict:
    """The parameters ``target``'s notebook declares, as papermill's ``inspect_notebook``
    lists them (name -> inferred type, default, help)."""
    import jupytext
    import papermill

    return papermill.inspect_notebook(jupytext.reads(target.source.read_text(), fmt="py:percent"))


def notebook_parameters(target, profile) -> dict:
    """What papermill passes to ``target``'s notebook: the profile's results directory, the
    target's output directory, and each :data:`PROFILE_PARAMETERS` entry its parameters cell
    declares (papermill's ``inspect_notebook``), so that a notebook never receives a
    parameter it does not read."""
    from progal.config import repo_relative

    params = {
        "results_dir": repo_relative(profile.results_dir),
        "out_dir": repo_relative(profile.results_dir / target.id),
    }
    declared = declared_parameters(target)
    params.update({k: get(profile) for k, get in PROFILE_PARAMETERS.items() if k in declared})
    return params


#: The clock readings papermill and the kernel stamp on a notebook and on each cell.
TIMING_KEYS = ("start_time", "end_time", "duration")


def split_timings(nb: dict) -> dict:
    """Take the clock readings out of an executed notebook (papermill's start, end and
    duration of the run and of each cell, the kernel's per-cell ``execution`` stamps) and
    number its cells ``cell-000``, ... (jupytext and papermill draw random cell ids): the same
    run then gives the same notebook bytes, and its timings go to a file of their own,
    returned here. Nothing a cell printed is touched."""
    meta = nb.setdefault("metadata", {}).setdefault("papermill", {})
    timing: dict = {"notebook": {k: meta.pop(k) for k in TIMING_KEYS if k in meta}, "cells": []}
    for i, cell in enumerate(nb.get("cells", [])):
        cell["id"] = f"cell-{i:03d}"
        cm = cell.setdefault("metadata", {})
        pm = cm.get("papermill", {})
        stamps = {k: pm.pop(k) for k in TIMING_KEYS if k in pm}
        if "execution" in cm:
            stamps["execution"] = cm.pop("execution")
        timing["cells"].append({"id": cell["id"], **stamps})
    return timing


def _configure_manifest(p: argparse.ArgumentParser) -> None:
    p.add_argument("--write", action="store_true", help="also write <results>/manifest.json")


@command(
    "manifest",
    "wall and CPU seconds per workflow job and stage, from Snakemake's "
    "benchmark files (the budget, read from a file)",
    _configure_manifest,
    table=True,
    profile=True,
)
def manifest(args: argparse.Namespace) -> int:
    from progal.utils.io import atomic_write_json

    profile = load_profile(args.profile)
    rows = stage_times(profile.results_dir / "benchmarks")
    if args.write:
        atomic_write_json(
            profile.results_dir / "manifest.json", {"profile": profile.name, "stages": rows}
        )
    print_table(rows, as_json=args.json, title=f"stage times, profile {profile.name}")
    return 0


def _configure_budget(p: argparse.ArgumentParser) -> None:
    p.add_argument("--jobs", action="store_true", help="list every job and its price")
    p.add_argument(
        "--write", action="store_true", help="also write <results>/budget.json (jobs and summary)"
    )


@command(
    "budget",
    "what the profile costs from scratch: every job of its workflow priced by the stage "
    "times it has measured (progal.workflow.budget)",
    _configure_budget,
    table=True,
    profile=True,
)
def budget(args: argparse.Namespace) -> int:
    from progal.workflow.budget import (
        dry_run,
        parse_dry_run,
        price,
        resumed_training_seconds,
        reused_trainings,
        summary,
    )

    profile = load_profile(args.profile)
    measured = {
        j["job"]: j["cpu_s"]
        for j in stage_times(profile.results_dir / "benchmarks")
        if not j["job"].startswith("[") and j["cpu_s"] is not None
    }
    jobs = parse_dry_run(dry_run(args.profile, profile.cores))
    rows = price(jobs, measured, reused_trainings(profile), resumed_training_seconds(profile, jobs))
    table = rows if args.jobs else summary(rows, profile.cores)
    if args.write:
        from progal.utils.io import atomic_write_json

        doc = {"profile": profile.name, "cores": profile.cores, "jobs": rows}
        atomic_write_json(
            profile.results_dir / "budget.json", {**doc, "summary": summary(rows, profile.cores)}
        )
    title = f"profile {profile.name} from scratch, CPU seconds priced by its benchmarks"
    print_table(table, as_json=args.json, title=f"{title} ({profile.cores} cores)")
    return 0


def stage_times(bench_dir) -> list[dict]:
    """Per benchmark file (one workflow job) its wall s, CPU s and peak RSS (MB); then per
    stage (the rule name: the file name up to its first wildcard value) and the total.
    Jobs that ran side by side on the cores overlap, so the wall total is an upper bound of
    the run's wall time, and the CPU total is exact."""
    import csv
    from pathlib import Path

    jobs = []
    for path in sorted(Path(bench_dir).glob("*.tsv")):
        with open(path) as f:
            rec = list(csv.DictReader(f, delimiter="\t"))
        if not rec:
            continue
        last = rec[-1]
        jobs.append(
            {
                "job": path.stem,
                "wall_s": float(last["s"]),
                "cpu_s": _number(last.get("cpu_time")),
                "max_rss_mb": _number(last.get("max_rss")),
            }
        )
    stages: dict[str, dict] = {}
    for j in jobs:
        stage = _stage(j["job"])
        s = stages.setdefault(
            stage, {"job": f"[{stage}]", "wall_s": 0.0, "cpu_s": 0.0, "max_rss_mb": 0.0}
        )
        s["wall_s"] += j["wall_s"]
        s["cpu_s"] += j["cpu_s"] or 0.0
        s["max_rss_mb"] = max(s["max_rss_mb"], j["max_rss_mb"] or 0.0)
    total = {
        "job": "[total]",
        "wall_s": sum(j["wall_s"] for j in jobs),
        "cpu_s": sum(j["cpu_s"] or 0.0 for j in jobs),
        "max_rss_mb": max([j["max_rss_mb"] or 0.0 for j in jobs], default=0.0),
    }
    return jobs + sorted(stages.values(), key=lambda s: s["job"]) + [total]


STAGE_PREFIXES = (
    "record_demos",
    "build_arrays",
    "evaluate_detector",
    "sweep",
    "train_policy",
    "rollout_nominal",
    "pretrain_backbone",
    "notebook",
)


def _stage(job: str) -> str:
    for prefix in STAGE_PREFIXES:
        if job.startswith(prefix):
            return prefix
    return job


def _number(text) -> float | None:
    try:
        return float(text)
    except (TypeError, ValueError):
        return None
