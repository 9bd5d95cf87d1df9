"""``progal eval``: a benchmark's episodes for one variant or any protocol policy.

Rows go to ``results/<profile>/eval/<benchmark>/<name>/seed<k>.jsonl``
(:mod:`progal.evaluation.evaluator`); the command then prints success per dimension with
Wilson intervals and both totals: the episode-weighted micro-average (LIBERO-Plus's) and the
mean of the dimensions.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from progal.command_registry import command, non_negative_int, variant_name
from progal.config import ConfigError, load_profile, output_folder
from progal.utils.machine import machine
from progal.utils.tables import print_table


def _positive(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"{value}: give a positive integer")
    return value


def _subject_args(p: argparse.ArgumentParser, *, policies: bool, variant_help: str = "") -> None:
    """--variant (or, where any policy may be evaluated, --policy), --seed and --checkpoint:
    who is evaluated, shared by the evaluation commands (which take ``profile=True``)."""
    help_ = variant_help or "a trained variant of the profile"
    if policies:
        who = p.add_mutually_exclusive_group(required=True)
        who.add_argument("--variant", type=variant_name, help=help_)
        who.add_argument("--policy", help="any policy class, package.module:Class (the protocol)")
    else:
        p.add_argument("--variant", type=variant_name, required=True, help=help_)
    p.add_argument(
        "--seed", type=non_negative_int, default=0, help="the training seed's checkpoint"
    )
    p.add_argument("--checkpoint", type=Path, help="another checkpoint of the variant")


def _split_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--split",
        choices=("validation", "evaluation"),
        default="validation",
        help="scene seeds; evaluation needs --final",
    )
    p.add_argument("--final", action="store_true", help="the final evaluation's one read")


def _check_split(args: argparse.Namespace) -> None:
    if args.split == "evaluation" and not args.final:
        raise ConfigError("the evaluation block is read once: develop on validation, or --final")


def _subject(args: argparse.Namespace, profile):
    """(agent spec, identity, name) of --variant (its checkpoint) or --policy."""
    if getattr(args, "variant", None):
        spec, identity = _variant_spec(profile, args.variant, args.seed, False, args.checkpoint)
        return spec, identity, args.variant
    return _policy_subject(args.policy)


def _policy_subject(policy: str):
    """(agent spec, identity, name) of a reader's ``--policy``: checked before anything is
    planned; its result files name it and say whether it reads the simulator's state (its
    rows are then labelled ``privileged``)."""
    from progal.evaluation.evaluator import AgentSpec
    from progal.evaluation.protocol import policy_class

    cls = policy_class(policy)
    name = policy.replace(":", ".")
    identity = {"policy": name, "privileged": bool(getattr(cls, "privileged", False))}
    return AgentSpec(name, policy=policy), identity, name


def _save_result(
    profile, args: argparse.Namespace, kind: str, name: str, identity: dict, **payload
) -> None:
    """``results/<profile>/eval/<kind>/<split>/<name>/seed<k>.json`` (a checkpoint other than
    the variant's own goes under ``other/<sha>``), with the identity, split and commit."""
    from progal.config import git_commit
    from progal.utils.io import atomic_write_json

    out = profile.results_dir / "eval" / kind / args.split / name
    if getattr(args, "checkpoint", None):
        out = out / "other" / identity["checkpoint_sha256"][:12]
    doc = {**identity, "split": args.split, "commit": git_commit()["commit"], **payload}
    atomic_write_json(out / f"seed{args.seed}.json", doc)


def _configure(p: argparse.ArgumentParser) -> None:
    from progal.evaluation.evaluator import BENCHMARKS

    p.add_argument(
        "--benchmark",
        choices=(*BENCHMARKS, "cab"),
        default="perturbations",
        help="what to run (cab: as progal cab-eval; --split evaluation --final reads CAB's test)",
    )
    who = p.add_mutually_exclusive_group(required=True)
    who.add_argument(
        "--variant", type=variant_name, help="a trained variant of the profile (its checkpoints)"
    )
    who.add_argument("--policy", help="any policy class, package.module:Class (the protocol)")
    p.add_argument(
        "--seeds", type=non_negative_int, nargs="+", help="training seeds (default: the profile's)"
    )
    p.add_argument("--episodes-per-cell", type=_positive, help="default: the profile's eval size")
    p.add_argument("--only", help="perturbations whose name starts with this (e.g. camera)")
    p.add_argument(
        "--instructions",
        type=_positive,
        help="cab: only N instructions per split, evenly spaced (default: eval.cab_instructions)",
    )
    _split_args(p)
    p.add_argument(
        "--recalibrated",
        action="store_true",
        help="Camera mode: the GSM gets the true calibration (labelled rows)",
    )
    p.add_argument("--workers", type=_positive, help="worker processes (default: profile cores)")
    p.add_argument("--out", type=Path, help="row directory (default under results/<profile>/eval)")


@command(
    "eval",
    "evaluate a variant or any policy on a benchmark: tidy rows, resumable",
    _configure,
    table=True,
    profile=True,
)
def eval_cmd(args: argparse.Namespace) -> int:
    from progal.config import git_commit
    from progal.evaluation.evaluator import (
        AgentSpec,
        config_hash,
        plan_cells,
        run_cells,
        summarise,
    )
    from progal.evaluation.protocol import policy_class
    from progal.seeds import split_base

    profile = load_profile(args.profile)
    _check_split(args)
    if not args.variant:
        policy_class(args.policy)  # a bad --policy is refused before anything is planned
    if args.out is not None:
        output_folder(args.out)  # not a file, not committed results
    if args.instructions and args.benchmark != "cab":
        raise ConfigError("--instructions counts CAB instructions: give it with --benchmark cab")
    seeds = args.seeds if args.seeds is not None else list(profile.seeds)
    if args.benchmark == "cab":
        return _eval_cab(profile, args, seeds if args.variant else [0])
    sizes = {
        "nominal": profile.eval.episodes_per_cell,
        "perturbations": profile.eval.perturbation_episodes,
    }
    per_cell = args.episodes_per_cell or sizes[args.benchmark]
    cells = plan_cells(
        args.benchmark,
        seeds,
        per_cell,
        split_base(args.split),
        only=args.only,
        levels=profile.eval.perturbation_levels,
    )
    name = args.variant or args.policy.replace(":", ".")
    mode = f"{args.benchmark}_recalibrated" if args.recalibrated else args.benchmark
    out = args.out or profile.results_dir / "eval" / mode / args.split / name
    workers = args.workers or profile.cores
    rows = []
    for seed in seeds:
        seed_cells = [c for c in cells if c.seed == seed]
        if args.variant:
            spec, identity = _variant_spec(profile, args.variant, seed, args.recalibrated)
        else:
            spec = AgentSpec(name, policy=args.policy, recalibrated=args.recalibrated)
            identity = {
                "policy": name,
                "checkpoint_sha256": "",
                "config_hash": config_hash({"policy": args.policy}),
            }
        identity["split"] = args.split
        files = run_cells(
            spec,
            seed_cells,
            out,
            identity,
            workers=workers,
            resolution=profile.render.resolution,
            final=args.final,
            extra={"commit": git_commit()["commit"]},
            max_steps=profile.eval.max_steps,
        )
        rows += list(files[seed].rows.values())
    print_table(summarise(rows), as_json=args.json, title=f"{name}: {args.benchmark}, {out}")
    return 0


def _eval_cab(profile, args: argparse.Namespace, seeds: list[int]) -> int:
    """``progal eval --benchmark cab``: :func:`run_cab` per seed (a policy has one), CAB's val
    split, and its test split with ``--split evaluation --final``."""
    if args.policy:
        spec, identity, name = _policy_subject(args.policy)
    else:
        name = args.variant
    out = args.out or profile.results_dir / "eval" / "cab" / name
    final = args.split == "evaluation"
    tables = []
    for seed in seeds:
        if args.variant:
            spec, identity = _variant_spec(profile, args.variant, seed, False)
        table = run_cab(
            profile,
            spec,
            identity,
            out,
            seed=seed,
            final=final,
            limit=args.instructions,
            rollout=True,
        )
        tables += [{"seed": seed, **t} for t in table]
    print_table(tables, as_json=args.json, title=f"CAB, {name}")
    return 0


def _variant_spec(profile, variant: str, seed: int, recalibrated: bool, checkpoint=None):
    from progal.evaluation.evaluator import AgentSpec, config_hash
    from progal.models.checkpoint import load_checkpoint
    from progal.models.configuration import trained_as
    from progal.training.data import backbone_path, data_key_of
    from progal.training.runs import run_dir
    from progal.utils.io import file_digest

    ckpt = checkpoint or run_dir(profile, trained_as(variant), seed) / "policy.pt"
    _, meta = load_checkpoint(ckpt)  # a clear error when missing or corrupt
    spec = AgentSpec(
        variant,
        checkpoint=str(ckpt),
        backbone=str(backbone_path(profile)),
        recalibrated=recalibrated,
    )
    identity = {
        "policy": variant,
        "checkpoint_sha256": file_digest(ckpt),
        "config_hash": config_hash(meta.get("config", {})),
        # the demo build the policy trained on (None: a checkpoint from before it was
        # recorded): every evaluation row and file carries it, and the tables refuse to pool
        # two (progal.training.data.one_build)
        "data_key": data_key_of(meta.get("data")),
    }
    return spec, identity


def _configure_cab(p: argparse.ArgumentParser) -> None:
    _subject_args(p, policies=True)
    p.add_argument(
        "--limit",
        type=_positive,
        help="only N instructions per split, evenly spaced (default: "
        "eval.cab_instructions; 0 there = all)",
    )
    p.add_argument("--final", action="store_true", help="also read the test split (once)")
    p.add_argument("--no-rollout", action="store_true", help="first-frame signals only")


@command(
    "cab-eval",
    "the Custom Ambiguity Benchmark for a variant or any policy: rows per instruction, "
    "gates fitted on val, metrics on test (--final) or on val",
    _configure_cab,
    table=True,
    profile=True,
)
def cab_eval_cmd(args: argparse.Namespace) -> int:
    profile = load_profile(args.profile)
    spec, identity, name = _subject(args, profile)
    out = profile.results_dir / "eval" / "cab" / name
    if args.checkpoint and args.variant:
        out = out / "other" / identity["checkpoint_sha256"][:12]
    table = run_cab(
        profile,
        spec,
        identity,
        out,
        seed=args.seed,
        final=args.final,
        limit=args.limit,
        rollout=not args.no_rollout,
    )
    print_table(table, as_json=args.json, title=f"CAB, {name} seed {args.seed}")
    return 0


def _configure_rescore(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--variant", type=variant_name, required=True, help="a variant with CAB rows on disk"
    )
    p.add_argument(
        "--seeds", type=non_negative_int, nargs="+", help="training seeds (default: the profile's)"
    )


@command(
    "cab-rescore",
    "recompute a variant's CAB metrics files from the rows on disk (no scene, no policy)",
    _configure_rescore,
    table=True,
    profile=True,
)
def cab_rescore_cmd(args: argparse.Namespace) -> int:
    from progal.evaluation.cab_eval import rescore
    from progal.utils.io import atomic_write_json

    profile = load_profile(args.profile)
    folder = profile.results_dir / "eval" / "cab" / args.variant
    rows = []
    for seed in args.seeds if args.seeds is not None else list(profile.seeds):
        doc = rescore(folder, seed, args.variant)
        atomic_write_json(folder / f"seed{seed}_metrics.json", doc)
        rows += [{"seed": seed, **t} for t in doc["table"]]
    print_table(rows, as_json=args.json, title=f"CAB rescored, {args.variant}")
    return 0


def run_cab(profile, spec, identity: dict, out: Path, **kw: Any) -> list[dict]:
    """:func:`_run_cab` holding ``out``'s write lock (:mod:`progal.utils.lock`): a second CAB
    evaluation into one folder is refused in one line, never interleaved with the first."""
    from progal.utils.lock import folder_lock

    if spec.policy:
        from progal.evaluation.protocol import policy_class

        if not callable(getattr(policy_class(spec.policy), "ambiguity", None)):
            raise ConfigError(
                f"--policy {spec.policy!r}: CAB scores a policy by its ambiguity() (larger = "
                f"more ambiguous, read after each act); the class has none (see "
                f"progal.evaluation.protocol)"
            )
    with folder_lock(out, "CAB evaluation folder"):
        return _run_cab(profile, spec, identity, out, **kw)


def _run_cab(profile, spec, identity: dict, out: Path, *, seed: int, final: bool, limit, rollout):
    """One subject's CAB evaluation (:func:`progal.evaluation.cab_eval.evaluate_cab`): the
    rows of val (and of test when ``final``) and the metrics of its gate rows, written to
    ``out/seed<k>_<split>.json`` and ``out/seed<k>_metrics.json``; returns the metrics rows.
    A reader's policy is scored by its ``ambiguity()`` (the ``policy_score`` gate), so one
    without it is refused before any scene is built. An interrupted run resumes: each split's
    rows are logged to ``out/seed<k>_<split>.rows.jsonl`` as they finish and a rerun runs only
    the instructions missing there, in a fresh env, and names where it resumed in the split's
    file (``resumed_at``; :func:`~progal.evaluation.cab_eval.evaluate_cab` says why); the logs
    go once the metrics file is written, so a rerun of a whole run runs afresh."""
    from progal.evaluation.cab_eval import evaluate_cab, gates_for, metrics_table
    from progal.evaluation.evaluator import build_agent
    from progal.utils.io import atomic_write_json

    agent = build_agent(spec)
    splits = ("val", "test") if final else ("val",)
    rows = {}
    # what else a logged row hangs on: a log of another run's settings is refused, not pooled
    run = {
        "rollout": rollout,
        "resolution": profile.render.resolution,
        "max_steps": profile.eval.max_steps,
    }
    for split in splits:
        log = out / f"seed{seed}_{split}.rows.jsonl"
        rows[split], resumed = evaluate_cab(
            agent,
            split,
            rollout=rollout,
            final=final,
            resolution=profile.render.resolution,
            limit=limit or profile.eval.cab_instructions or None,
            max_steps=profile.eval.max_steps,
            log=log,
            identity={**identity, **run},
        )
        doc = {**identity, "rows": rows[split]}
        if resumed:  # an interrupted run's rows, then these in a fresh env (evaluate_cab)
            doc["resumed_at"] = resumed
            print(
                f"[progal] CAB {split}: resumed from {log.name} in a fresh env at "
                f"{', '.join(resumed)} (a resumed split is not byte for byte an unbroken one)",
                file=sys.stderr,
            )
        atomic_write_json(out / f"seed{seed}_{split}.json", doc)
    gates = gates_for(spec.name, bool(spec.policy), rows["val"])
    table = metrics_table(gates, rows["val"], rows.get("test"))
    atomic_write_json(out / f"seed{seed}_metrics.json", {**identity, "table": table})
    for split in splits:  # the run is whole: its files hold every row (a rerun runs afresh)
        log = out / f"seed{seed}_{split}.rows.jsonl"
        log.unlink(missing_ok=True)
        log.with_suffix(".timing.jsonl").unlink(missing_ok=True)
    return table


def _configure_li(p: argparse.ArgumentParser) -> None:
    from progal.evaluation.language_ignorance import TYPES

    _subject_args(p, policies=True)
    p.add_argument("--type", choices=(*TYPES, "all"), default="all", help="instruction type")
    p.add_argument("--scenes", type=_positive, help="scenes per type (default: the profile's)")
    p.add_argument("--k", type=_positive, help="probe instructions per scene, >= 2 (profile's)")
    _split_args(p)


@command(
    "language-ignorance",
    "the paper's Lambda per instruction type (lower = language "
    "matters more), with a bootstrap interval over scenes",
    _configure_li,
    table=True,
    profile=True,
)
def language_ignorance_cmd(args: argparse.Namespace) -> int:
    from dataclasses import asdict

    from progal.evaluation.evaluator import build_agent
    from progal.evaluation.language_ignorance import TYPES, language_ignorance
    from progal.seeds import split_base

    _check_split(args)
    profile = load_profile(args.profile)
    args.scenes = args.scenes or profile.eval.li_scenes
    args.k = args.k or profile.eval.li_instructions
    if args.k < 2:
        raise ConfigError(f"--k {args.k}: Lambda needs at least 2 instructions per scene")
    spec, identity, name = _subject(args, profile)
    agent = build_agent(spec)
    kinds = tuple(TYPES) if args.type == "all" else (args.type,)
    table, probes = [], {}
    for kind in kinds:
        row, scene_probes = language_ignorance(
            agent,
            kind,
            args.scenes,
            args.k,
            seed_base=split_base(args.split),
            resolution=profile.render.resolution,
            final=args.final,
        )
        table.append(row)
        probes[kind] = [asdict(p) for p in scene_probes]
    _save_result(profile, args, "language_ignorance", name, identity, table=table, probes=probes)
    print_table(table, as_json=args.json, title=f"Lambda, {name} ({args.split} scenes)")
    return 0


def _configure_latency(p: argparse.ArgumentParser) -> None:
    _subject_args(p, policies=False)
    p.add_argument(
        "--episodes",
        type=_positive,
        help="nominal validation episodes (default: eval.latency_episodes)",
    )


@command(
    "latency",
    "per-component latency (detector, GSM, SACA, pi_fast; render) and FPS over "
    "nominal validation episodes, on this machine",
    _configure_latency,
    table=True,
    profile=True,
)
def latency_cmd(args: argparse.Namespace) -> int:
    from progal.evaluation.evaluator import build_agent
    from progal.evaluation.rollout import evaluate
    from progal.seeds import VALIDATION_SEED_BASE
    from progal.utils.io import atomic_write_json

    profile = load_profile(args.profile)
    args.episodes = args.episodes or profile.eval.latency_episodes
    spec, identity = _variant_spec(profile, args.variant, args.seed, False, args.checkpoint)
    agent = build_agent(spec)
    results = []
    suites = ("object", "spatial", "goal", "long")
    per_suite = -(-args.episodes // len(suites))
    for suite in suites:
        results += evaluate(
            agent,
            suite,
            per_suite,
            seed=args.seed,
            seed_base=VALIDATION_SEED_BASE,
            resolution=profile.render.resolution,
            max_steps=profile.eval.max_steps,
        )
    results = results[: args.episodes]
    table = latency_table(results)
    out = profile.results_dir / "eval" / "latency" / f"{args.variant}.json"
    if args.checkpoint:
        out = out.with_name(f"{args.variant}_{identity['checkpoint_sha256'][:12]}.json")
    atomic_write_json(
        out, {**identity, "machine": machine(), "episodes": len(results), "table": table}
    )
    print_table(table, as_json=args.json, title=f"latency, {args.variant}, {machine()}")
    return 0


def latency_table(results: list) -> list[dict]:
    """Frame-weighted mean ms per component; FPS of the control loop (frames/s while acting,
    render included) and control steps/s over whole episodes."""
    frames = sum(r.frames for r in results)
    comps: dict[str, float] = {}
    for r in results:
        for k, v in r.extra.get("latency_ms", {}).items():
            comps[k] = comps.get(k, 0.0) + v * r.frames
    rows = [
        {"component": k.removesuffix("_ms"), "value": v / max(frames, 1), "unit": "ms/frame"}
        for k, v in sorted(comps.items())
    ]
    per_frame = sum(r["value"] for r in rows if r["component"] in ("render", "agent"))
    wall = sum(r.wall_s for r in results)
    steps = sum(r.steps for r in results)
    fps = 1000.0 / per_frame if per_frame else None
    rows.append({"component": "fps (render + agent)", "value": fps, "unit": "frames/s"})
    rate = steps / wall if wall else None
    rows.append({"component": "control loop (whole episodes)", "value": rate, "unit": "steps/s"})
    return rows


def _configure_retrieval(p: argparse.ArgumentParser) -> None:
    _subject_args(p, policies=False, variant_help="a trained variant with SACA over entities")
    p.add_argument("--frames", type=_positive, help="validation frames (default: the profile's)")


@command(
    "retrieval",
    "entity retrieval Recall@K from SACA logits on validation frames "
    "(marginal negatives; in-scene hard negatives apart)",
    _configure_retrieval,
    table=True,
    profile=True,
)
def retrieval_cmd(args: argparse.Namespace) -> int:
    """Recall@K on the validation frames whose E_t come from the detector the variant
    perceives through (:func:`progal.models.configuration.detector_of`: the learned one for the
    image baselines, whose candidates are then the full model's), scored by SACA's logits or,
    for Base VLA, by its attention mass (:func:`progal.evaluation.retrieval.retrieval_rows`)."""
    from progal.evaluation.retrieval import retrieval_rows, scorer_of
    from progal.models.checkpoint import load_checkpoint
    from progal.models.configuration import detector_of
    from progal.training.sweep import load_validation_arrays, validation_camera
    from progal.utils.io import atomic_write_json

    profile = load_profile(args.profile)
    spec, identity = _variant_spec(profile, args.variant, args.seed, False, args.checkpoint)
    policy, _ = load_checkpoint(spec.checkpoint)
    scorer = scorer_of(policy)  # a clear error before the arrays load
    frames = args.frames or profile.eval.retrieval_frames
    detector = detector_of(policy.config)
    camera = validation_camera(profile) if scorer == "attention mass" else None
    arrays = load_validation_arrays(profile, detector)
    rows = retrieval_rows(policy, arrays, frames, camera=camera)
    out = profile.results_dir / "eval" / "retrieval" / f"{args.variant}.json"
    if args.checkpoint:
        out = out.with_name(f"{args.variant}_{identity['checkpoint_sha256'][:12]}.json")
    meta = {"split": "validation", "detector": detector, "scorer": scorer}
    atomic_write_json(out, {**identity, **meta, "rows": rows})
    print_table(rows, as_json=args.json, title=f"retrieval, {args.variant}")
    return 0


def _configure_probes(p: argparse.ArgumentParser) -> None:
    _subject_args(p, policies=True)
    p.add_argument("--episodes", type=_positive, default=20, help="Goal-suite scenes")
    _split_args(p)


@command(
    "language-probes",
    "LIBERO-Plus's blank-instruction and replaced-goal probes on Goal "
    "scenes, beside the original task",
    _configure_probes,
    table=True,
    profile=True,
)
def language_probes_cmd(args: argparse.Namespace) -> int:
    from progal.evaluation.evaluator import build_agent
    from progal.evaluation.probes import probe_table, run_probes
    from progal.seeds import split_base

    _check_split(args)
    profile = load_profile(args.profile)
    spec, identity, name = _subject(args, profile)
    rows = run_probes(
        build_agent(spec),
        args.episodes,
        seed_base=split_base(args.split),
        resolution=profile.render.resolution,
        final=args.final,
        max_steps=profile.eval.max_steps,
    )
    table = probe_table(rows)
    _save_result(profile, args, "language_probes", name, identity, table=table, rows=rows)
    print_table(table, as_json=args.json, title=f"language probes, {name}")
    return 0


BENCH_HELP = (
    "ms per env step (physics, render, transfer) and per model component, the stack's "
    "amortised overhead, training samples/s, eval episodes/s, demo s/episode, peak memory"
)


def _configure_bench(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", type=Path, help="default: results/<profile>/bench/bench.json")
    p.add_argument("--quick", action="store_true", help="few samples and episodes (1-2 minutes)")


@command("bench", BENCH_HELP, _configure_bench, table=True, profile=True)
def bench_cmd(args: argparse.Namespace) -> int:
    """Measure on this machine (:mod:`progal.evaluation.bench` says what each number
    means) and write the document atomically; ``--json`` prints its rows."""
    from progal.config import repo_relative
    from progal.evaluation.bench import run_bench
    from progal.utils.io import atomic_write_json

    profile = load_profile(args.profile)
    doc = run_bench(profile, quick=args.quick)
    out = args.out or profile.results_dir / "bench" / "bench.json"
    atomic_write_json(out, doc)
    title = f"bench, profile {profile.name}{' (quick)' if args.quick else ''}: {doc['machine']}"
    if doc["warning"]:
        title += f"\n{doc['warning']}"
    print_table(doc["rows"], as_json=args.json, title=title)
    if not args.json:
        print(f"written to {repo_relative(out)}")
    return 0
