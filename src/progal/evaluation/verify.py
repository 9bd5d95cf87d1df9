"""``progal verify``: re-simulate a sample of a profile's committed episodes and compare.

A reviewer's first check that the committed numbers are what the committed code and
checkpoints do. A stratified random sample of the episodes behind the tables (every table and
every variant that has a committed checkpoint represented) is run again, each episode alone in
a fresh env, from the committed checkpoint its record names, and compared field by field with
its committed record:

- **exact**: success, outcome, steps, frames, clarified, the instruction and its type (every
  discrete thing an episode decides);
- **within a tolerance**: ``first_entropy``, the attention entropy of the first decision,
  within :data:`ENTROPY_TOL` nats: another CPU can move the last bits of a float (the same
  thread count and deterministic kernels on another instruction set give another rounding);
  what it changes beyond that shows up in the exact fields.

Tables and their records (:data:`TABLES`): ``nominal``, the final rollouts
(``rollouts/<variant>/seed<k>/<suite>.json``, one record per episode); ``perturbations`` and
``camera-recalibrated``, the evaluator's rows (``eval/perturbations*/evaluation/<variant>/
seed<k>.jsonl``). Only the checkpoints committed in the repository can be re-simulated (seed 0's
final policies of every variant; a record whose checkpoint is not there is reported as such,
never compared).

An episode is a function of its seed (every reset builds a new scene,
:mod:`progal.envs.tasks`), so one episode alone reproduces its record from a run of many;
records written before that change ran after their task's earlier episodes and do not.
"""

from __future__ import annotations

import argparse
import json
import random
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from progal.command_registry import command, positive_int
from progal.config import REPO_ROOT, ConfigError, git_commit, load_profile, repo_relative
from progal.utils.tables import print_table

#: The fields compared exactly.
EXACT = ("success", "outcome", "steps", "frames", "clarified", "instruction", "instruction_type")
#: ``first_entropy`` is compared to this absolute tolerance (nats).
ENTROPY_TOL = 1e-4


@dataclass(frozen=True)
class Sampled:
    """One committed episode to re-simulate."""

    table: str
    variant: str
    seed: int
    checkpoint: Path
    checkpoint_sha256: str
    record: dict
    source: Path


def _nominal_records(results: Path) -> list[Sampled]:
    out = []
    for path in sorted(results.glob("rollouts/*/seed*/*.json")):
        if path.name.endswith(".timing.json") or path.stem == "nominal":
            continue
        rec = json.loads(path.read_text())
        if not isinstance(rec, dict) or "episodes" not in rec:
            continue
        ckpt = REPO_ROOT / rec.get("checkpoint", "")
        for ep in rec["episodes"]:
            out.append(
                Sampled(
                    "nominal",
                    rec["variant"],
                    int(rec["seed"]),
                    ckpt,
                    rec.get("checkpoint_sha256", ""),
                    ep,
                    path,
                )
            )
    return out


def _row_records(results: Path, folder: str, table: str) -> list[Sampled]:
    out = []
    for path in sorted(results.glob(f"eval/{folder}/evaluation/*/seed*.jsonl")):
        if path.name.endswith(".timing.jsonl"):
            continue
        for line in path.read_text().splitlines():
            if not line.strip():
                continue
            row = json.loads(line)
            variant, seed = row["policy"], int(row["seed"])
            ckpt = results / "checkpoints" / variant / f"seed{seed}" / "policy.pt"
            out.append(
                Sampled(table, variant, seed, ckpt, row.get("checkpoint_sha256", ""), row, path)
            )
    return out


#: table -> the function listing its committed records under ``results/<profile>/``.
TABLES = {
    "nominal": _nominal_records,
    "perturbations": lambda r: _row_records(r, "perturbations", "perturbations"),
    "camera-recalibrated": lambda r: _row_records(
        r, "perturbations_recalibrated", "camera-recalibrated"
    ),
}


def sample(records: list[Sampled], per_variant: int, seed: int) -> list[Sampled]:
    """``per_variant`` records of every (table, variant) at random (seeded), among those whose
    checkpoint can be re-simulated; the order is fixed (table, variant, then the draw)."""
    groups: dict[tuple[str, str], list[Sampled]] = {}
    for r in records:
        groups.setdefault((r.table, r.variant), []).append(r)
    rng = random.Random(seed)
    picked = []
    for key in sorted(groups):
        group = groups[key]
        picked += rng.sample(group, min(per_variant, len(group)))
    return picked


def compare(committed: dict, rerun: dict) -> dict[str, tuple[Any, Any]]:
    """The fields that differ: {field: (committed, rerun)}."""
    diff = {k: (committed.get(k), rerun.get(k)) for k in EXACT if committed.get(k) != rerun.get(k)}
    a, b = committed.get("first_entropy"), rerun.get("first_entropy")
    if (a is None) != (b is None) or (a is not None and abs(float(a) - float(b)) > ENTROPY_TOL):
        diff["first_entropy"] = (a, b)
    return diff


def resimulate(profile, item: Sampled) -> dict:
    """Run ``item``'s episode alone, in a fresh env, from its checkpoint; its row, as the
    evaluator writes one (:func:`progal.evaluation.evaluator.episode_row`)."""
    from progal.evaluation.evaluator import AgentSpec, Cell, episode_row, run_task
    from progal.training.data import backbone_path

    rec = item.record
    spec = AgentSpec(
        item.variant,
        checkpoint=str(item.checkpoint),
        backbone=str(backbone_path(profile)),
        recalibrated=item.table == "camera-recalibrated",
    )
    if item.table == "nominal":
        cell = Cell("nominal", item.seed, "", 0, rec["suite"], int(rec["seed"]))
    else:
        cell = Cell(
            rec["benchmark"],
            item.seed,
            rec["perturbation"],
            int(rec["episode"]),
            rec["suite"],
            int(rec["scene_seed"]),
        )
    job = (spec, [cell], profile.render.resolution, True, profile.eval.max_steps)
    ((_, result, privileged),) = run_task(job)
    return episode_row(cell, result, privileged)[0]


def _configure(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--per-variant",
        type=positive_int,
        default=2,
        help="episodes re-simulated per (table, variant) (default 2)",
    )
    p.add_argument("--sample-seed", type=int, default=0, help="the draw of the sample")
    p.add_argument(
        "--tables",
        default=",".join(TABLES),
        help=f"comma-separated tables (default: all: {', '.join(TABLES)})",
    )
    p.add_argument("--out", help="also write the comparison here (JSON)")


@command(
    "verify",
    "re-simulate a sample of the committed episodes from the committed checkpoints, compare",
    _configure,
    table=True,
    profile=True,
)
def verify_cmd(args: argparse.Namespace) -> int:
    """Prints ``k/n episodes identical`` per table; exits 1 when any episode differs (each
    difference named), 0 when all agree."""
    from progal.utils.io import atomic_write_json, file_digest

    profile = load_profile(args.profile)
    tables = [t.strip() for t in args.tables.split(",") if t.strip()]
    unknown = [t for t in tables if t not in TABLES]
    if unknown:
        raise ConfigError(f"--tables {','.join(unknown)}: choose from {', '.join(TABLES)}")
    results = profile.results_dir
    records = [r for t in tables for r in TABLES[t](results)]
    if not records:
        raise ConfigError(
            f"no committed episode records under {repo_relative(results)} for {', '.join(tables)}"
        )
    digests: dict[Path, tuple[str, str] | None] = {}

    def committed(item: Sampled) -> bool:
        """Whether the record's checkpoint is on disk and is the one the record names: the
        rollouts record its content hash (the one in ``policy.pt``), the evaluator's rows the
        file's sha256."""
        from progal.errors import CheckpointError
        from progal.models.checkpoint import load_checkpoint

        if item.checkpoint not in digests:
            digests[item.checkpoint] = None
            if item.checkpoint.is_file():
                try:
                    content = str(load_checkpoint(item.checkpoint)[1].get("sha256"))
                except CheckpointError:
                    content = ""
                digests[item.checkpoint] = (content, file_digest(item.checkpoint))
        known = digests[item.checkpoint]
        return known is not None and item.checkpoint_sha256 in known

    usable = [r for r in records if committed(r)]
    missing = sorted(
        {(r.table, r.variant) for r in records} - {(r.table, r.variant) for r in usable}
    )
    picked = sample(usable, args.per_variant, args.sample_seed)
    rows, t0 = [], time.perf_counter()
    for item in picked:
        diff = compare(item.record, resimulate(profile, item))
        rows.append(
            {
                "table": item.table,
                "variant": item.variant,
                "seed": item.seed,
                "suite": item.record["suite"],
                "scene": item.record.get("scene_seed", item.record.get("seed")),
                "perturbation": item.record.get("perturbation") or "",
                "identical": not diff,
                "differ": {k: list(v) for k, v in diff.items()},
                "record": repo_relative(item.source),
            }
        )
    summary = []
    for table in tables:
        mine = [r for r in rows if r["table"] == table]
        same = sum(r["identical"] for r in mine)
        summary.append(
            {
                "table": table,
                "identical": f"{same}/{len(mine)}",
                "variants": len({r["variant"] for r in mine}),
                "not re-simulable (no committed checkpoint)": ", ".join(
                    v for t, v in missing if t == table
                )
                or "-",
            }
        )
    if args.out:
        atomic_write_json(
            Path(args.out),
            {
                "profile": profile.name,
                "command": "progal " + " ".join(sys.argv[1:]),
                "commit": git_commit(),
                "compared": {"exact": list(EXACT), "first_entropy_abs_tol": ENTROPY_TOL},
                "seconds": round(time.perf_counter() - t0, 1),
                "summary": summary,
                "episodes": rows,
            },
        )
    print_table(summary, as_json=args.json, title=f"verify, profile {profile.name}")
    bad = [r for r in rows if not r["identical"]]
    for r in bad:
        print(
            f"verify: {r['table']} {r['variant']} seed {r['seed']} {r['suite']} scene {r['scene']}"
            f" {r['perturbation']}: {r['differ']} ({r['record']})",
            file=sys.stderr,
        )
    return 1 if bad else 0
