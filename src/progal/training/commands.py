"""``progal train`` and ``progal rollout``: one (variant, seed) of a profile, resumable.

The run and its checkpoint directory are :func:`progal.training.runs.train_variant`, the nominal
rollouts and their result files :func:`progal.evaluation.nominal.rollout_suites`; the sweep
(:mod:`progal.training.sweep`) shares both. Like every module that registers commands, this one
sits above the stages it calls, and no stage imports it.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import TYPE_CHECKING

from progal.command_registry import (
    command,
    non_negative_int,
    positive_int,
    variant_name,
    variant_or_all,
)
from progal.config import ConfigError, load_profile, output_folder, repo_relative
from progal.evaluation.nominal import pool_rollouts, rollout_suites
from progal.training.runs import CHUNK, run_dir, train_variant
from progal.utils.io import atomic_write_json
from progal.utils.tables import print_table

if TYPE_CHECKING:
    import torch

    from progal.models.policy import Policy


def _configure_train(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--variant", type=variant_name, required=True, help="a variant (progal variants lists them)"
    )
    p.add_argument("--seed", type=non_negative_int, required=True, help="the training seed")
    p.add_argument("--steps", type=positive_int, help="override the profile's train.steps")


@command(
    "train",
    "train one variant and seed on the profile's demos (resumes)",
    _configure_train,
    profile=True,
)
def train_cmd(args: argparse.Namespace) -> int:
    """A swept variant trains with its sweep's selected lr, width, chunk and number of steps
    (``results/<profile>/sweep/<variant>/best.json``, :mod:`progal.training.sweep`), a
    variant of the full model that is not swept with the full model's lr and steps; the cosine
    schedule is fitted to the selected steps. ``--steps`` overrides the step count.

    The sweep seed at the selected point and the cap is the sweep point's own run: it starts
    from the point's finished training state rather than train again
    (:func:`progal.training.sweep.start_from_sweep`; refused and retrained from scratch when
    the point was trained with other settings)."""
    import dataclasses

    from progal.errors import CheckpointError
    from progal.models.configuration import trained_as
    from progal.training.sweep import discard_sweep_start, selected, start_from_sweep

    profile = load_profile(args.profile)
    if trained_as(args.variant) != args.variant:
        raise ConfigError(
            f"{args.variant} evaluates the network of {trained_as(args.variant)} and trains "
            f"nothing of its own: train {trained_as(args.variant)} instead"
        )
    tcfg, overrides = profile.train, {}
    best = selected(profile, args.variant)
    if best is not None:  # the sweep's lr, width, chunk and budget (progal.training.sweep)
        overrides = best["overrides"]
        tcfg = dataclasses.replace(
            tcfg,
            lr=best["lr"],
            steps=best["steps"],
            warmup_steps=min(tcfg.warmup_steps, best["steps"]),
        )
    if args.steps is not None:
        tcfg = dataclasses.replace(tcfg, steps=args.steps)
    out = run_dir(profile, args.variant, args.seed)
    origin = None
    if args.steps is None:  # the sweep seed at the cap: the sweep point's run, not repeated
        origin = start_from_sweep(profile, args.variant, args.seed, tcfg.steps, out)
    if origin is not None:
        print(
            f"[progal] {args.variant} seed {args.seed} is the sweep's run: starting from "
            f"{repo_relative(origin)}"
        )
    try:
        train_variant(profile, args.variant, args.seed, out, tcfg, origin=origin, **overrides)
    except CheckpointError as err:
        if origin is None:
            raise
        print(f"[progal] the sweep's run differs ({err}): training from scratch")
        discard_sweep_start(out)
        train_variant(profile, args.variant, args.seed, out, tcfg, **overrides)
    return 0


def _configure_arrays(p: argparse.ArgumentParser) -> None:
    from progal.perception.features import DETECTOR_KINDS

    p.add_argument(
        "--detector",
        default="learned",
        choices=DETECTOR_KINDS,
        help="what the GSM perceives through (learned: the pretrained backbone)",
    )


@command(
    "arrays",
    "build the profile's training arrays from its demos (GSM on every frame)",
    _configure_arrays,
    profile=True,
)
def arrays_cmd(args: argparse.Namespace) -> int:
    import torch

    from progal.training.data import arrays_path, training_arrays
    from progal.training.runs import BACKBONE_THREADS

    profile = load_profile(args.profile)
    # the backbone's and the text encoder's batched passes, at a fixed thread count (the
    # embeddings' last bits depend on it: at the profile's cores, 1 or 2, they differed)
    torch.set_num_threads(BACKBONE_THREADS)
    t0 = time.perf_counter()
    arrays = training_arrays(profile, chunk=CHUNK, detector=args.detector)
    where = arrays_path(profile, args.detector)
    print(
        f"[progal] {len(arrays['actions'])} samples from {arrays['episode'].max() + 1} episodes "
        f"in {where} ({time.perf_counter() - t0:.0f} s)"
    )
    return 0


def _configure_rollout(p: argparse.ArgumentParser) -> None:
    from progal.envs.episode import suite_list

    p.add_argument(
        "--variant",
        type=variant_name,
        required=True,
        help="a variant of the profile (its checkpoint)",
    )
    p.add_argument(
        "--seed", type=non_negative_int, default=0, help="training seed (picks the checkpoint)"
    )
    p.add_argument("--checkpoint", help="a policy.pt (default: the profile's for variant/seed)")
    p.add_argument(
        "--suite",
        type=suite_list,
        default="all",
        help="spatial, object, goal, long, a comma list of them, or all",
    )
    p.add_argument(
        "--episodes", type=positive_int, help="per suite (default: the profile's eval size)"
    )
    p.add_argument("--out", help="write the episodes and rates here (a directory)")
    p.add_argument(
        "--execute", type=positive_int, help="actions run per predicted chunk (default: all)"
    )
    p.add_argument(
        "--split",
        default="validation",
        choices=("validation", "evaluation"),
        help="scene seeds: validation (every development choice) or evaluation (the final "
        "evaluation only; the workflow's nominal rollouts)",
    )


@command(
    "rollout",
    "closed-loop nominal rollouts of a trained policy, success per suite",
    _configure_rollout,
    table=True,
    profile=True,
)
def rollout_cmd(args: argparse.Namespace) -> int:
    from progal.envs.episode import SUITE_NAMES

    profile = load_profile(args.profile)
    from progal.models.configuration import trained_as

    ckpt = (
        Path(args.checkpoint)
        if args.checkpoint
        else (run_dir(profile, trained_as(args.variant), args.seed) / "policy.pt")
    )
    suites = SUITE_NAMES if args.suite == "all" else tuple(args.suite.split(","))
    episodes = profile.eval.episodes_per_cell if args.episodes is None else args.episodes
    out = output_folder(args.out) if args.out else None  # checked before the work
    rows = rollout_suites(
        profile,
        args.variant,
        args.seed,
        ckpt,
        suites,
        episodes,
        out=out,
        execute=args.execute,
        split=args.split,
    )
    print_table(
        rows,
        as_json=args.json,
        title=f"{args.variant} seed {args.seed}, {args.split} scenes: success % [Wilson 95%]",
    )
    return 0


def _configure_nominal(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--variant",
        type=variant_or_all,
        default="progal",
        help="a variant, or 'all' (the profile's)",
    )


def pooled_nominal(profile, variant: str) -> dict[str, dict]:
    """Per suite (and ``all``): successes and episodes pooled over the profile's seeds that
    have rollout files, the Wilson interval, and the per-seed counts. Empty when none."""
    return pool_rollouts(profile.results_dir / "rollouts" / variant, profile.seeds)


@command(
    "nominal",
    "nominal success per suite pooled over the profile's seeds (reads rollouts)",
    _configure_nominal,
    table=True,
    profile=True,
)
def nominal_cmd(args: argparse.Namespace) -> int:
    """Pool the per-seed rollout files: for one variant, a row per suite with the per-seed
    counts; for ``--variant all``, a row per variant of the profile with every suite's rate
    and Wilson 95% interval. A variant without rollouts is a row of no seeds and no rates."""
    from progal.envs.episode import SUITE_NAMES
    from progal.reporting.robustness import across_seeds

    profile = load_profile(args.profile)
    if args.variant == "all":
        rows = []
        for variant in profile.variants:
            pooled = pooled_nominal(profile, variant)
            total = pooled.get("all", {})
            row = {"variant": variant, "seeds": total.get("seeds", [])}
            row["split"] = total.get("splits")
            # the demo build its seeds trained on (rollouts record it from December 2026)
            row["data"] = ", ".join(total.get("data_keys") or []) or (
                "unrecorded" if total else None
            )
            for suite in (*SUITE_NAMES, "all"):
                cell = pooled.get(suite)
                row[suite] = cell["rate"] if cell else None
            row.update(across_seeds(pooled))
            rows.append(row)
        print_table(
            rows,
            as_json=args.json,
            title=f"nominal success % [Wilson 95%], profile {profile.name}; across training seeds: "
            "stratified bootstrap 95% of 'all' and the IQM of the seed x suite rates (rliable)",
        )
        return 0
    pooled = pooled_nominal(profile, args.variant)
    if not pooled:
        root = profile.results_dir / "rollouts" / args.variant
        raise FileNotFoundError(f"no rollouts under {root}: run the rollout_nominal rule first")
    rows = []
    for suite, cell in pooled.items():
        seeds = len(cell["per_seed"]) if "per_seed" in cell else len(cell["seeds"])
        rows.append(
            {
                "suite": suite,
                "seeds": seeds,
                "success": cell["rate"],
                "per seed": cell.get("per_seed", {}),
            }
        )
    print_table(
        rows,
        as_json=args.json,
        title=f"{args.variant}, profile {profile.name}, nominal success % [Wilson 95%]",
    )
    return 0


def training_summary(profile) -> list[dict]:
    """One row per variant of the profile: the demos and frames it trained on, its gradient
    steps x batch, the training seconds of each seed (``train.json`` and its timing file), and
    for a swept baseline the sweep's points and their summed training seconds (each point's
    ``train.json``; None where one has no seconds). This is the fairness record:
    every variant sees the same demos (``data``: the demo build's key per seed) and the same
    step budget (a variant that
    evaluates another's network, such as ``entropy_only``, says whose). Reads files only;
    ``demos`` falls back to the profile's demo index for checkpoints written before
    ``train.json`` recorded it."""
    from progal.models.configuration import trained_as
    from progal.training.data import demo_count
    from progal.training.sweep import sweep_dir
    from progal.utils.io import read_record

    rows, fallback = [], None
    for variant in profile.variants:
        if trained_as(variant) != variant:
            rows.append({"variant": variant, "seeds": f"{trained_as(variant)}'s network"})
            continue
        runs = {
            seed: read_record(f)
            for seed in profile.seeds
            if (f := run_dir(profile, variant, seed) / "train.json").exists()
        }
        row = {"variant": variant, "seeds": list(runs)}
        first = next(iter(runs.values()), None)
        if first is not None and "demos" not in first and fallback is None:
            fallback = demo_count(profile)
        row["demos"] = first.get("demos", fallback) if first else None
        row["frames"] = first["samples"] if first else None
        # the demo build each seed trained on: its arrays' key (train.json records it from
        # December 2026; older runs read "unrecorded"); seeds of one variant on different
        # builds show every key, so a table never pools them unseen
        keys = {r.get("data_key") or "unrecorded" for r in runs.values()}
        row["data"] = ", ".join(sorted(keys)) if runs else None
        if len(keys) > 1:
            row["data"] += " (MIXED)"
        row["steps"] = first["steps"] if first else None
        row["batch"] = first["batch_size"] if first else None
        row["train s per seed"] = {
            seed: None if r.get("train_seconds") is None else round(r["train_seconds"])
            for seed, r in runs.items()
        }
        sdir = sweep_dir(profile, variant)
        if variant in profile.sweep.variants and sdir.exists():
            done = [read_record(f) for f in sorted(sdir.glob("*/train.json"))]  # a point each
            secs = [t.get("train_seconds") for t in done]
            row["sweep points"] = len(done)
            row["sweep train s"] = None if None in secs else round(sum(secs))
        else:
            row["sweep points"], row["sweep train s"] = None, None
        rows.append(row)
    return rows


@command(
    "train-summary",
    "demos, gradient steps and training seconds of every variant and seed",
    table=True,
    profile=True,
)
def train_summary_cmd(args: argparse.Namespace) -> int:
    """Print :func:`training_summary` for a profile (reads ``train.json`` and ``best.json``)."""
    profile = load_profile(args.profile)
    print_table(
        training_summary(profile),
        as_json=args.json,
        title=f"training record, profile {profile.name} (seconds on this machine)",
    )
    return 0


def _configure_bench(p: argparse.ArgumentParser) -> None:
    p.add_argument("--variants", default="all", help="comma-separated variants (default: all)")
    p.add_argument(
        "--steps", type=positive_int, default=20, help="timed steps per variant (after 3 warm)"
    )
    p.add_argument(
        "--width", type=positive_int, help="override MonolithicConfig.dim of the baselines"
    )
    p.add_argument(
        "--plain-batches",
        action="store_true",
        help="plain shuffled batches for every variant, even those that train on "
        "length-grouped ones (MonolithicConfig.group_by_length): what the grouping saves",
    )


@command(
    "train-bench",
    "time training steps per variant on the profile's arrays (budgeting)",
    _configure_bench,
    table=True,
    profile="profile name or YAML path (its arrays)",
)
def train_bench_cmd(args: argparse.Namespace) -> int:
    """Milliseconds per optimiser step (forward, backward, AdamW) at the profile's batch size,
    on the real training arrays, with the threads ``progal train`` uses; and what the profile's
    step budget then costs per (variant, seed). Measure here before changing a budget."""
    import torch

    from progal.models.configuration import VARIANTS, trained_as, variant_config
    from progal.models.modeling import make_policy
    from progal.training.data import policy_inputs, training_arrays
    from progal.training.trainer import batches, seed_everything, timed_steps

    profile = load_profile(args.profile)
    torch.set_num_threads(max(1, min(2, torch.get_num_threads())))
    arrays = training_arrays(profile, chunk=CHUNK)
    names = list(VARIANTS) if args.variants == "all" else args.variants.split(",")
    rows = []
    for name in names:
        if trained_as(name) != name:
            continue
        cfg = variant_config(name)
        if args.width:  # the baselines' width: a variant that sweeps none overrides nothing
            cfg = variant_config(name, **cfg.point_overrides(args.width, cfg.chunk))
        seed_everything(0)
        policy = make_policy(cfg)
        policy.prepare(arrays, fit_stats=False)
        data = policy_inputs(arrays, cfg)
        lengths = None if args.plain_batches else policy.batch_lengths(data)
        it = batches(data, profile.train.batch_size, 0, lengths)
        ms = sum(timed_steps(policy, it, profile.train.lr, args.steps)) / args.steps * 1e3
        budget = round(ms * profile.train.steps / 6e4, 1)
        rows.append(
            {
                "variant": name,
                "batches": "plain" if lengths is None else "length-grouped",
                "ms/step": round(ms, 1),
                "params": sum(p.numel() for p in policy.parameters()),
                f"min per {profile.train.steps} steps": budget,
            }
        )
    print_table(
        rows,
        as_json=args.json,
        title=f"batch {profile.train.batch_size}, {torch.get_num_threads()} threads",
    )
    return 0


ACTION_NAMES = ("dx", "dy", "dz", "droll", "dpitch", "dyaw", "gripper")


def predicted_first_actions(policy: Policy, batch: dict[str, torch.Tensor]) -> torch.Tensor:
    """The first action of each row's predicted chunk, (B, 7), whatever the policy class:
    pi_fast's chunk (ProGAL variants), Base OFT's regressed chunk, Base VLA's greedy bins
    (:meth:`progal.models.policy.Policy.predict_chunk`)."""
    return policy.predict_chunk(batch)[:, 0]


def _configure_fit(p: argparse.ArgumentParser) -> None:
    p.add_argument("--checkpoint", required=True, help="a policy.pt")
    p.add_argument("--rows", type=positive_int, default=3000, help="random rows (seeded)")
    p.add_argument(
        "--split",
        choices=("train", "validation"),
        default="train",
        help="the training arrays, or the sweep's held-out validation demos "
        "(progal sweep-validation)",
    )


@command(
    "action-fit",
    "how well a policy fits demo actions, training or held-out (R^2 per dim)",
    _configure_fit,
    table=True,
    profile="profile whose training arrays to read",
)
def action_fit_cmd(args: argparse.Namespace) -> int:
    """R^2 (sklearn ``r2_score``) and mean absolute error of the first predicted action against
    the demonstrations' action, per action dimension, on ``--rows`` random rows of the
    training arrays or (``--split validation``) of the expert demos on the sweep's held-out
    validation scenes. The two together separate "has not learned the actions" (low R^2 on
    both) from "memorised the training scenes" (high on train, low on validation).

    The offline check behind the baselines' keypoint token: an R^2 near 0 on a translation
    dimension means the policy predicts no better than a constant there, i.e. it has not
    learned where to move (the rotation dimensions other than yaw are constant in the demos,
    so their R^2 is undefined and printed as NaN). Writes ``action_fit.json`` beside the
    checkpoint (``action_fit_validation.json`` for the validation split)."""
    import numpy as np
    import torch
    from sklearn.metrics import mean_absolute_error, r2_score

    from progal.models.checkpoint import load_checkpoint
    from progal.models.configuration import detector_of
    from progal.training.data import policy_inputs, training_arrays
    from progal.training.sweep import load_validation_arrays

    profile = load_profile(args.profile)
    torch.set_num_threads(max(1, min(2, torch.get_num_threads())))
    ckpt = Path(args.checkpoint)
    policy, _ = load_checkpoint(ckpt)
    policy.eval()
    train = args.split == "train"
    arrays = (
        training_arrays(profile, chunk=CHUNK)
        if train  # held out: E_t of the detector the policy perceives through
        else load_validation_arrays(profile, detector_of(policy.config))
    )
    policy.prepare(arrays, fit_stats=False)  # the checkpoint's own input statistics
    data = policy_inputs(arrays, policy.config)
    n = len(data["actions"])
    rows = torch.randperm(n, generator=torch.Generator().manual_seed(0))[: args.rows]
    with torch.no_grad():
        pred = torch.cat(
            [
                predicted_first_actions(policy, {k: v[rows[i : i + 250]] for k, v in data.items()})
                for i in range(0, len(rows), 250)
            ]
        ).numpy()
    true = data["actions"][rows, 0].numpy()
    table = []
    for j, name in enumerate(ACTION_NAMES):
        varies = bool(np.ptp(true[:, j]) > 0)
        table.append(
            {
                "action": name,
                "r2": round(float(r2_score(true[:, j], pred[:, j])), 4) if varies else None,
                "mae": round(float(mean_absolute_error(true[:, j], pred[:, j])), 4),
                "target_std": round(float(true[:, j].std()), 4),
            }
        )
    name = "action_fit.json" if train else "action_fit_validation.json"
    atomic_write_json(
        ckpt.parent / name,
        {
            "checkpoint": repo_relative(ckpt),
            "profile": profile.name,
            "split": args.split,
            # the detector whose E_t the rows carry, and the arrays' source (demo build)
            "detector": detector_of(policy.config),
            "arrays": str(arrays.get("source")),
            "rows": len(rows),
            "of": n,
            "dims": table,
        },
    )
    print_table(
        table,
        as_json=args.json,
        title=f"{repo_relative(ckpt)}: {len(rows)} of {n} "
        f"{args.split} rows (first action of the chunk)",
    )
    return 0
