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
seed<k>.jsonl``); ``cab``, one row per CAB instruction (``eval/cab/<variant>/seed<k>_<split>.json``:
the first frame's signals exact where discrete, H_t, the token entropy and the margin within the
tolerance, and the pick of the closed-loop rollout exact); ``language-ignorance``, one scene's
probe per record (``eval/language_ignorance/evaluation/<variant>/seed<k>.json``: the K
instructions and the action class of the first chunk under each, exact). The fields each table
compares, and how, are :data:`FIELDS`. Only the checkpoints committed in the repository can
be re-simulated (seed 0's final policies of every variant; a record whose checkpoint is not
there is reported as such, never compared).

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

#: The fields of an episode record compared exactly.
EXACT = ("success", "outcome", "steps", "frames", "clarified", "instruction", "instruction_type")
#: A float field (an entropy in nats, a probability margin) is compared to this absolute
#: tolerance.
ENTROPY_TOL = 1e-4
#: table kind -> (fields compared exactly, float fields compared within :data:`ENTROPY_TOL`).
FIELDS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "episode": (EXACT, ("first_entropy",)),
    "cab": (
        (
            "text",
            "ambiguous",
            "planner_refused",
            "clarified_first_frame",
            "n_entities",
            "n_matches",
            "pick",
            "correct",
        ),
        ("score", "entropy", "token_entropy", "margin"),
    ),
    "language-ignorance": (("instructions", "classes"), ()),
}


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
    split: str = "evaluation"  # a CAB row's split (val or test)

    @property
    def kind(self) -> str:
        """The record's kind in :data:`FIELDS`."""
        return self.table if self.table in FIELDS else "episode"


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


def _seed_of(path: Path) -> int:
    return int(path.stem.split("_")[0].removeprefix("seed"))


def _cab_records(results: Path) -> list[Sampled]:
    out = []
    for path in sorted(results.glob("eval/cab/*/seed*_*.json")):
        split = path.stem.split("_")[-1]
        if split not in ("val", "test") or path.name.endswith(".timing.json"):
            continue
        doc = json.loads(path.read_text())
        variant, seed = str(doc["policy"]), _seed_of(path)
        ckpt = results / "checkpoints" / variant / f"seed{seed}" / "policy.pt"
        sha = str(doc.get("checkpoint_sha256", ""))
        out += [Sampled("cab", variant, seed, ckpt, sha, r, path, split) for r in doc["rows"]]
    return out


def _li_records(results: Path) -> list[Sampled]:
    out = []
    for path in sorted(results.glob("eval/language_ignorance/evaluation/*/seed*.json")):
        if path.name.endswith(".timing.json"):
            continue
        doc = json.loads(path.read_text())
        variant, seed = str(doc["policy"]), _seed_of(path)
        ckpt = results / "checkpoints" / variant / f"seed{seed}" / "policy.pt"
        sha = str(doc.get("checkpoint_sha256", ""))
        out += [
            Sampled("language-ignorance", variant, seed, ckpt, sha, probe, path)
            for probes in doc["probes"].values()
            for probe in probes
        ]
    return out


#: table -> the function listing its committed records under ``results/<profile>/``.
TABLES = {
    "nominal": _nominal_records,
    "perturbations": lambda r: _row_records(r, "perturbations", "perturbations"),
    "camera-recalibrated": lambda r: _row_records(
        r, "perturbations_recalibrated", "camera-recalibrated"
    ),
    "cab": _cab_records,
    "language-ignorance": _li_records,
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


def compare(committed: dict, rerun: dict, kind: str = "episode") -> dict[str, tuple[Any, Any]]:
    """The fields of ``kind`` (:data:`FIELDS`) that differ: {field: (committed, rerun)}.
    JSON has no tuples: a list field compares as a list either way."""

    def plain(v: Any) -> Any:
        return list(v) if isinstance(v, tuple) else v

    exact, tolerant = FIELDS[kind]
    diff = {
        k: (committed.get(k), rerun.get(k))
        for k in exact
        if plain(committed.get(k)) != plain(rerun.get(k))
    }
    for k in tolerant:
        a, b = committed.get(k), rerun.get(k)
        if (a is None) != (b is None) or (a is not None and abs(float(a) - float(b)) > ENTROPY_TOL):
            diff[k] = (a, b)
    return diff


def _agent_spec(profile, item: Sampled):
    from progal.evaluation.evaluator import AgentSpec
    from progal.training.data import backbone_path

    return AgentSpec(
        item.variant,
        checkpoint=str(item.checkpoint),
        backbone=str(backbone_path(profile)),
        recalibrated=item.table == "camera-recalibrated",
    )


def _resimulate_cab(profile, item: Sampled) -> dict:
    """The CAB row of ``item``'s instruction, run alone in a fresh env (with its rollout, as
    the committed CAB evaluation ran: ``progal cab``)."""
    from progal.evaluation.cab_eval import cab_items, cab_row
    from progal.evaluation.evaluator import build_agent
    from progal.evaluation.rollout import make_eval_env

    found = [(s, i) for s, i in cab_items(item.split) if i["id"] == item.record["id"]]
    if not found:
        raise ConfigError(
            f"CAB instruction {item.record['id']!r} of {repo_relative(item.source)} is not in "
            f"the benchmark's {item.split} split: the record and the benchmark file disagree"
        )
    (scene, instr), agent = found[0], build_agent(_agent_spec(profile, item))
    env = make_eval_env("object", profile.render.resolution, max_steps=profile.eval.max_steps)
    try:
        return cab_row(env, agent, scene, instr, rollout=True, seed=int(scene["index"]))
    finally:
        env.close()


def _resimulate_li(profile, item: Sampled) -> dict:
    """One scene's language-ignorance probe (:func:`progal.evaluation.language_ignorance.
    probe_scene`), its probe instructions drawn as the committed run drew them."""
    import numpy as np

    from progal.envs.episode import sample_episode
    from progal.evaluation.evaluator import build_agent
    from progal.evaluation.language_ignorance import TYPES, probe_scene, probe_specs
    from progal.evaluation.rollout import make_eval_env

    rec = item.record
    kind, seed, k = str(rec["kind"]), int(rec["scene_seed"]), len(rec["instructions"])
    suite = TYPES[kind]
    specs = probe_specs(sample_episode(suite, seed), kind, k, np.random.default_rng([seed, k]))
    agent = build_agent(_agent_spec(profile, item))
    env = make_eval_env(suite, profile.render.resolution)
    try:
        probe = probe_scene(env, agent, specs, seed)
    finally:
        env.close()
    return {"instructions": list(probe.instructions), "classes": list(probe.classes)}


def resimulate(profile, item: Sampled) -> dict:
    """Run ``item``'s episode alone, in a fresh env, from its checkpoint; its row, as the
    evaluator writes one (:func:`progal.evaluation.evaluator.episode_row`), or a CAB row or a
    language-ignorance probe."""
    from progal.evaluation.evaluator import Cell, episode_row, run_task

    if item.table == "cab":
        return _resimulate_cab(profile, item)
    if item.table == "language-ignorance":
        return _resimulate_li(profile, item)
    rec = item.record
    spec = _agent_spec(profile, item)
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
        diff = compare(item.record, resimulate(profile, item), item.kind)
        rows.append(
            {
                "table": item.table,
                "variant": item.variant,
                "seed": item.seed,
                "suite": item.record.get("suite") or item.record.get("kind", "cab"),
                "scene": item.record.get(
                    "scene_seed", item.record.get("seed", item.record.get("id"))
                ),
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
                "compared": {
                    t: {"exact": list(e), f"within {ENTROPY_TOL:g}": list(f)}
                    for t, (e, f) in FIELDS.items()
                },
                "seconds": round(time.perf_counter() - t0, 1),
                "summary": summary,
                "episodes": rows,
            },
        )
    print_table(summary, as_json=args.json, title=f"verify, profile {profile.name}")
    if not args.json:
        for kind, (exact, tolerant) in FIELDS.items():
            if any(r.kind == kind for r in picked):
                within = f"; within {ENTROPY_TOL:g}: {', '.join(tolerant)}" if tolerant else ""
                print(f"compared ({kind}): exact: {', '.join(exact)}{within}")
    bad = [r for r in rows if not r["identical"]]
    for r in bad:
        print(
            f"verify: {r['table']} {r['variant']} seed {r['seed']} {r['suite']} scene {r['scene']}"
            f" {r['perturbation']}: {r['differ']} ({r['record']})",
            file=sys.stderr,
        )
    return 1 if bad else 0
