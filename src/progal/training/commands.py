"""``progal train`` and ``progal rollout``: one (variant, seed) of a profile, resumable.

Layout: ``results/<profile>/checkpoints/<variant>/seed<S>/`` holds ``policy.pt`` (the final
policy with its resolved config and commit), ``train_state.pt`` (for resume), ``train.json``
(last losses, steps, wall time, number of samples), ``losses.jsonl`` (the loss curve: a row
every ``train.log_every`` steps, :class:`progal.training.trainer.LossLog`) and ``run.json``
(profile, config, machine).
``results/<profile>/rollouts/<variant>/seed<S>/<suite>.json`` holds the episodes of a nominal
rollout and its success rate with the Wilson interval; ``<suite>.timing.json`` beside it the
seconds of each episode (kept apart so that the same seed gives a byte-identical result file).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import TYPE_CHECKING

from progal.cli import command, non_negative_int, positive_int
from progal.config import ConfigError, load_profile, repo_relative, write_run_record
from progal.utils.io import atomic_write_json
from progal.utils.tables import print_table

if TYPE_CHECKING:
    import torch

CHUNK = 8  # action-chunk length stored in the arrays (>= every variant's chunk)


def run_dir(profile, variant: str, seed: int) -> Path:
    return profile.results_dir / "checkpoints" / variant / f"seed{seed}"


def _configure_train(p: argparse.ArgumentParser) -> None:
    p.add_argument("--variant", required=True, help="a variant name (progal variants lists them)")
    p.add_argument("--seed", type=non_negative_int, required=True)
    p.add_argument("--profile", default="default", help="profile name or YAML path")
    p.add_argument("--steps", type=positive_int, help="override the profile's train.steps")


def train_variant(profile, variant: str, seed: int, out: Path, tcfg=None,
                  snapshots: tuple[int, ...] = (), **overrides) -> dict:  # fmt: skip
    """Train ``variant`` (with config ``overrides``) on the profile's arrays into ``out``:
    ``policy.pt``, ``train_state.pt`` (resume), ``train.json`` and ``run.json``, and a
    ``policy_s<N>.pt`` at every step count N of ``snapshots`` (a learning curve along one run).
    Returns the train.json summary. Shared by ``progal train`` and the sweep."""
    import dataclasses

    import torch

    from progal.models.checkpoint import save_checkpoint
    from progal.models.configuration import MonolithicConfig, detector_of, variant_config
    from progal.models.modeling import make_policy
    from progal.training.data import policy_inputs, training_arrays
    from progal.training.trainer import seed_everything, train

    cfg = variant_config(variant, **overrides)
    tcfg = tcfg or profile.train
    torch.set_num_threads(max(1, min(2, torch.get_num_threads())))
    arrays = training_arrays(profile, chunk=CHUNK, detector=detector_of(cfg))
    if cfg.encoder == "backbone" and "tokens" in arrays:  # the profile's backbone's width
        overrides = {**overrides, "token_dim": int(arrays["tokens"].shape[-1])}
        cfg = variant_config(variant, **overrides)
    data = policy_inputs(arrays, cfg)
    seed_everything(seed)
    policy = make_policy(cfg)
    if isinstance(cfg, MonolithicConfig):
        policy.set_instructions(arrays["instructions"])
        policy.set_input_stats(data["proprio"])  # saved with the weights: rollouts reuse them
    else:  # the statistics of L, saved with the weights (ProgalModel.set_input_stats)
        policy.model.set_input_stats(arrays["instruction_emb"])
    meta = {"config": cfg.to_dict(), "name": f"{variant}/seed{seed}",
            "train": dataclasses.asdict(tcfg), "data": arrays["source"]}  # fmt: skip
    t0 = time.perf_counter()
    provenance = {"seed": seed, "profile": profile.name, "train": dataclasses.asdict(tcfg),
                  "data": arrays["source"]}  # fmt: skip
    for n in sorted(x for x in snapshots if x < tcfg.steps):
        snap = out / f"policy_s{n}.pt"
        if snap.exists():
            continue
        train(policy, data, tcfg, seed, out / "train_state.pt", meta, stop_at=n)
        save_checkpoint(snap, policy, variant=variant, **provenance, steps=n)
    result = train(policy, data, tcfg, seed, out / "train_state.pt", meta)
    save_checkpoint(out / "policy.pt", policy, variant=variant, **provenance)
    n = len(data["actions"])
    summary = {"variant": variant, "seed": seed, "steps": result.steps,
               "resumed_from": result.resumed_from, "samples": n,
               "demos": int(arrays["episode"].max()) + 1, "lr": tcfg.lr,
               "batch_size": tcfg.batch_size, "final_losses": result.final_losses,
               "overrides": overrides, "train_seconds": round(result.seconds, 1),
               "wall_seconds": round(time.perf_counter() - t0, 1)}  # fmt: skip
    atomic_write_json(out / "train.json", summary)
    write_run_record(out, cfg, profile=profile.to_dict(), seed=seed)
    print(f"[progal] {variant} seed {seed}: {result.steps} steps on {n} samples in "
          f"{result.seconds:.0f} s; losses {result.final_losses}")  # fmt: skip
    return summary


@command("train", "train one variant and seed on the profile's demos (resumes)", _configure_train)
def train_cmd(args: argparse.Namespace) -> int:
    """A swept variant trains with its sweep's selected lr, width, chunk and number of steps
    (``results/<profile>/sweep/<variant>/best.json``, :mod:`progal.training.sweep`), a
    variant of the full model that is not swept with the full model's lr and steps; the cosine
    schedule is fitted to the selected steps. ``--steps`` overrides the step count."""
    import dataclasses

    from progal.models.configuration import trained_as
    from progal.training.sweep import selected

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
        tcfg = dataclasses.replace(tcfg, lr=best["lr"], steps=best["steps"],
                                   warmup_steps=min(tcfg.warmup_steps, best["steps"]))  # fmt: skip
    if args.steps is not None:
        tcfg = dataclasses.replace(tcfg, steps=args.steps)
    train_variant(profile, args.variant, args.seed, run_dir(profile, args.variant, args.seed),
                  tcfg, **overrides)  # fmt: skip
    return 0


def _configure_arrays(p: argparse.ArgumentParser) -> None:
    from progal.perception.detector import DETECTOR_KINDS

    p.add_argument("--profile", default="default", help="profile name or YAML path")
    p.add_argument(
        "--detector",
        default="learned",
        choices=DETECTOR_KINDS,
        help="what the GSM perceives through (learned: the pretrained backbone)",
    )


@command("arrays", "build the profile's training arrays from its demos (GSM on every frame)",
         _configure_arrays)  # fmt: skip
def arrays_cmd(args: argparse.Namespace) -> int:
    import torch

    from progal.training.data import arrays_path, training_arrays

    profile = load_profile(args.profile)
    torch.set_num_threads(max(1, min(2, profile.cores)))  # the backbone's batched passes
    t0 = time.perf_counter()
    arrays = training_arrays(profile, chunk=CHUNK, detector=args.detector)
    where = arrays_path(profile, args.detector)
    print(f"[progal] {len(arrays['actions'])} samples from {arrays['episode'].max() + 1} episodes "
          f"in {where} ({time.perf_counter() - t0:.0f} s)")  # fmt: skip
    return 0


def _configure_rollout(p: argparse.ArgumentParser) -> None:
    from progal.envs.episode import suite_list

    p.add_argument("--variant", required=True)
    p.add_argument("--seed", type=non_negative_int, default=0,
                   help="training seed (picks the checkpoint)")  # fmt: skip
    p.add_argument("--profile", default="default")
    p.add_argument("--checkpoint", help="a policy.pt (default: the profile's for variant/seed)")
    p.add_argument("--suite", type=suite_list, default="all",
                   help="spatial, object, goal, long, a comma list of them, or all")  # fmt: skip
    p.add_argument("--episodes", type=positive_int,
                   help="per suite (default: the profile's eval size)")  # fmt: skip
    p.add_argument("--out", help="write the episodes and rates here (a directory)")
    p.add_argument("--execute", type=positive_int,
                   help="actions run per predicted chunk (default: all)")  # fmt: skip
    p.add_argument(
        "--split",
        default="validation",
        choices=("validation", "evaluation"),
        help="scene seeds: validation (every development choice) or evaluation (the final "
        "evaluation only; the workflow's nominal rollouts)",
    )


@command("rollout", "closed-loop nominal rollouts of a trained policy, success per suite",
         _configure_rollout, table=True)  # fmt: skip
def rollout_cmd(args: argparse.Namespace) -> int:
    from progal.envs.episode import SUITE_NAMES

    profile = load_profile(args.profile)
    from progal.models.configuration import trained_as

    ckpt = Path(args.checkpoint) if args.checkpoint else (
        run_dir(profile, trained_as(args.variant), args.seed) / "policy.pt")  # fmt: skip
    suites = SUITE_NAMES if args.suite == "all" else tuple(args.suite.split(","))
    episodes = profile.eval.episodes_per_cell if args.episodes is None else args.episodes
    out = Path(args.out) if args.out else None
    rows = rollout_suites(profile, args.variant, args.seed, ckpt, suites, episodes, out=out,
                          execute=args.execute, split=args.split)  # fmt: skip
    print_table(rows, as_json=args.json)
    return 0


def rollout_suites(profile, variant: str, seed: int, ckpt: Path, suites, episodes: int,
                   out: Path | None = None, execute: int | None = None,
                   split: str = "validation") -> list[dict]:  # fmt: skip
    """Nominal rollouts of checkpoint ``ckpt`` per suite: a table row per suite and the pooled
    ``all`` row; with ``out``, one ``<suite>.json`` each (episodes, rate, Wilson interval).
    ``split``: the scene seeds (:mod:`progal.evaluation.seeds`); ``evaluation`` is the final
    evaluation's, and only the workflow's final rollouts ask for it."""
    import torch

    from progal.evaluation.agents import make_agent
    from progal.evaluation.metrics import wilson
    from progal.evaluation.rollout import evaluate
    from progal.evaluation.seeds import split_base
    from progal.models.checkpoint import load_checkpoint
    from progal.models.configuration import trained_as
    from progal.training.data import backbone_path

    if episodes < 1:  # 0 episodes "succeed" at 0/0 with a NaN rate: refuse, write nothing
        raise ConfigError(f"episodes={episodes}: a rollout needs at least 1 episode per suite")
    policy, _ = load_checkpoint(ckpt, variant=trained_as(variant))
    torch.set_num_threads(1)
    agent = make_agent(policy, variant, backbone=backbone_path(profile))
    rows, total_s, total_n = [], 0, 0
    for suite in suites:
        results = evaluate(agent, suite, episodes, seed=seed, seed_base=split_base(split),
                           final=split == "evaluation",
                           resolution=profile.render.resolution, execute=execute)  # fmt: skip
        rate = wilson(sum(r.success for r in results), len(results))
        total_s, total_n = total_s + rate.successes, total_n + rate.n
        outcomes = {
            o: sum(r.outcome == o for r in results)
            for o in ("grounding_fail", "grasp_fail", "planning_fail", "clarify")
        }
        rows.append({"suite": suite, "success": f"{rate.successes}/{rate.n}",
                     "rate % [Wilson 95%]": str(rate), **outcomes})  # fmt: skip
        if out is not None:  # the result (same seed -> same bytes) and, apart, its timing
            episodes_ = [r.result_dict() for r in results]
            atomic_write_json(out / f"{suite}.json", {
                "variant": variant, "seed": seed, "checkpoint": repo_relative(ckpt), "split": split,
                "successes": rate.successes, "n": rate.n, "rate": rate.rate,
                "wilson95": [rate.low, rate.high], "episodes": episodes_})  # fmt: skip
            atomic_write_json(out / f"{suite}.timing.json", {
                "wall_s": [round(r.wall_s, 3) for r in results],
                "latency_ms": [r.extra.get("latency_ms", {}) for r in results]})  # fmt: skip
    mean = wilson(total_s, total_n)
    rows.append({"suite": "all", "success": f"{total_s}/{total_n}",
                 "rate % [Wilson 95%]": str(mean)})  # fmt: skip
    return rows


def _configure_nominal(p: argparse.ArgumentParser) -> None:
    p.add_argument("--variant", default="progal", help="a variant, or 'all' (the profile's)")
    p.add_argument("--profile", default="default")


def pooled_nominal(profile, variant: str) -> dict[str, dict]:
    """Per suite (and ``all``): successes and episodes pooled over the profile's seeds that
    have rollout files, the Wilson interval, and the per-seed counts. Empty when none."""
    return pool_rollouts(profile.results_dir / "rollouts" / variant, profile.seeds)


def pool_rollouts(root: Path, seeds) -> dict[str, dict]:
    """:func:`pooled_nominal` of the rollout folder ``root`` (``<variant>/``, one ``seed<S>/``
    per seed of ``seeds``); ``all`` also lists the scene-seed splits the files name."""
    from progal.envs.episode import SUITE_NAMES
    from progal.evaluation.metrics import wilson
    from progal.utils.io import read_json

    out, total, seeds_seen, splits = {}, [0, 0], set(), set()
    for suite in SUITE_NAMES:
        found = {seed: read_json(f) for seed in seeds
                 if (f := root / f"seed{seed}" / f"{suite}.json").exists()}  # fmt: skip
        if not found:
            continue
        seeds_seen |= set(found)
        splits |= {r.get("split", "validation") for r in found.values()}
        s = sum(r["successes"] for r in found.values())
        n = sum(r["n"] for r in found.values())
        total = [total[0] + s, total[1] + n]
        per_seed = {seed: f"{r['successes']}/{r['n']}" for seed, r in found.items()}
        out[suite] = {"successes": s, "n": n, "rate": wilson(s, n), "per_seed": per_seed}
    if out:
        out["all"] = {"successes": total[0], "n": total[1], "rate": wilson(*total),
                      "seeds": sorted(seeds_seen), "splits": sorted(splits)}  # fmt: skip
    return out


@command("nominal", "nominal success per suite pooled over the profile's seeds (reads rollouts)",
         _configure_nominal, table=True)  # fmt: skip
def nominal_cmd(args: argparse.Namespace) -> int:
    """Pool the per-seed rollout files: for one variant, a row per suite with the per-seed
    counts; for ``--variant all``, a row per variant of the profile with every suite's rate
    and Wilson 95% interval. Variants without rollouts are listed as such."""
    from progal.envs.episode import SUITE_NAMES

    profile = load_profile(args.profile)
    if args.variant == "all":
        rows = []
        for variant in profile.variants:
            pooled = pooled_nominal(profile, variant)
            row = {"variant": variant, "seeds": ",".join(map(str, pooled.get("all", {}).get(
                "seeds", []))) or "none yet"}  # fmt: skip
            for suite in (*SUITE_NAMES, "all"):
                cell = pooled.get(suite)
                row[suite] = f"{cell['successes']}/{cell['n']} {cell['rate']}" if cell else "-"
            rows.append(row)
        print_table(rows, as_json=args.json,
                    title=f"nominal success % [Wilson 95%], profile {profile.name}")  # fmt: skip
        return 0
    pooled = pooled_nominal(profile, args.variant)
    if not pooled:
        root = profile.results_dir / "rollouts" / args.variant
        raise FileNotFoundError(f"no rollouts under {root}: run the rollout_nominal rule first")
    rows = []
    for suite, cell in pooled.items():
        per_seed = ", ".join(cell.get("per_seed", {}).values())
        seeds = len(cell["per_seed"]) if "per_seed" in cell else len(cell["seeds"])
        rows.append({"suite": suite, "seeds": seeds, "success": f"{cell['successes']}/{cell['n']}",
                     "rate % [Wilson 95%]": str(cell["rate"]), "per seed": per_seed})  # fmt: skip
    print_table(rows, as_json=args.json, title=f"{args.variant}, profile {profile.name}, nominal")
    return 0


def _configure_summary(p: argparse.ArgumentParser) -> None:
    p.add_argument("--profile", default="default")


def training_summary(profile) -> list[dict]:
    """One row per variant of the profile: the demos and frames it trained on, its gradient
    steps x batch, the training seconds of each seed (``train.json``), and for a swept
    baseline the sweep's points and their summed training seconds (``best.json``, or the
    points' own ``train.json`` before selection). This is the fairness record:
    every variant sees the same demos and the same step budget (a variant that
    evaluates another's network, such as ``entropy_only``, says whose). Reads files only;
    ``demos`` falls back to the profile's demo index for checkpoints written before
    ``train.json`` recorded it."""
    from progal.models.configuration import trained_as
    from progal.training.data import demo_count
    from progal.training.sweep import sweep_dir
    from progal.utils.io import read_json

    rows, fallback = [], None
    for variant in profile.variants:
        if trained_as(variant) != variant:
            rows.append({"variant": variant, "seeds": f"{trained_as(variant)}'s network"})
            continue
        runs = {seed: read_json(f) for seed in profile.seeds
                if (f := run_dir(profile, variant, seed) / "train.json").exists()}  # fmt: skip
        row = {"variant": variant, "seeds": ",".join(map(str, runs)) or "none yet"}
        first = next(iter(runs.values()), None)
        if first is not None and "demos" not in first and fallback is None:
            fallback = demo_count(profile)
        row["demos"] = first.get("demos", fallback) if first else "-"
        row["frames"] = first["samples"] if first else "-"
        row["steps x batch"] = f"{first['steps']} x {first['batch_size']}" if first else "-"
        row["train s per seed"] = (
            " / ".join(f"{r['train_seconds']:.0f}" for r in runs.values()) or "-"
        )
        sdir = sweep_dir(profile, variant)
        if variant in profile.sweep.variants and sdir.exists():
            if (sdir / "best.json").exists():
                table = read_json(sdir / "best.json")["table"]  # a row per (point, snapshot)
                trained = {p.get("point", i): p["train s"] for i, p in enumerate(table)}
                points, secs = len(trained), sum(trained.values())
            else:
                done = [read_json(f) for f in sorted(sdir.glob("*/train.json"))]
                points, secs = len(done), sum(t["train_seconds"] for t in done)
            row["sweep points"], row["sweep train s"] = points, round(secs)
        else:
            row["sweep points"], row["sweep train s"] = "-", "-"
        rows.append(row)
    return rows


@command("train-summary", "demos, gradient steps and training seconds of every variant and seed",
         _configure_summary, table=True)  # fmt: skip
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
    p.add_argument("--profile", default="default", help="profile name or YAML path (its arrays)")
    p.add_argument("--variants", default="all", help="comma-separated variants (default: all)")
    p.add_argument("--steps", type=positive_int, default=20,
                   help="timed steps per variant (after 3 warm)")  # fmt: skip
    p.add_argument("--width", type=positive_int,
                   help="override MonolithicConfig.dim of the baselines")  # fmt: skip


@command("train-bench", "time training steps per variant on the profile's arrays (budgeting)",
         _configure_bench, table=True)  # fmt: skip
def train_bench_cmd(args: argparse.Namespace) -> int:
    """Milliseconds per optimiser step (forward, backward, AdamW) at the profile's batch size,
    on the real training arrays, with the threads ``progal train`` uses; and what the profile's
    step budget then costs per (variant, seed). Measure here before changing a budget."""
    import torch

    from progal.models.configuration import VARIANTS, MonolithicConfig, trained_as, variant_config
    from progal.models.modeling import make_policy
    from progal.training.data import policy_inputs, training_arrays
    from progal.training.trainer import batches, seed_everything

    profile = load_profile(args.profile)
    torch.set_num_threads(max(1, min(2, torch.get_num_threads())))
    arrays = training_arrays(profile, chunk=CHUNK)
    names = list(VARIANTS) if args.variants == "all" else args.variants.split(",")
    rows = []
    for name in names:
        if trained_as(name) != name:
            continue
        cfg = variant_config(name)
        if isinstance(cfg, MonolithicConfig) and args.width:
            cfg = variant_config(name, dim=args.width)
        seed_everything(0)
        policy = make_policy(cfg)
        if isinstance(cfg, MonolithicConfig):
            policy.set_instructions(arrays["instructions"])
        opt = torch.optim.AdamW(policy.parameters(), lr=profile.train.lr)
        it = batches(policy_inputs(arrays, cfg), profile.train.batch_size, 0)
        for i in range(3 + args.steps):
            if i == 3:
                t0 = time.perf_counter()
            loss, _ = policy(next(it))
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
        ms = (time.perf_counter() - t0) / args.steps * 1e3
        budget = round(ms * profile.train.steps / 6e4, 1)
        rows.append({"variant": name, "ms/step": round(ms, 1),
                     "params": sum(p.numel() for p in policy.parameters()),
                     f"min per {profile.train.steps} steps": budget})  # fmt: skip
    print_table(rows, as_json=args.json, title=f"batch {profile.train.batch_size}, "
                f"{torch.get_num_threads()} threads")  # fmt: skip
    return 0


ACTION_NAMES = ("dx", "dy", "dz", "droll", "dpitch", "dyaw", "gripper")


def predicted_first_actions(policy: torch.nn.Module, batch: dict[str, torch.Tensor]):
    """The first action of each row's predicted chunk, (B, 7), whatever the policy class:
    pi_fast's chunk (ProGAL variants), Base OFT's regressed chunk, Base VLA's greedy bins."""
    from progal.models.baselines import from_bins
    from progal.models.configuration import ProgalConfig

    if isinstance(policy.config, ProgalConfig):
        return policy.model(batch)[0][:, 0]
    if hasattr(policy, "logits"):
        return from_bins(policy.logits(batch).argmax(-1))
    return policy.predict(batch)[:, 0]


def _configure_fit(p: argparse.ArgumentParser) -> None:
    p.add_argument("--checkpoint", required=True, help="a policy.pt")
    p.add_argument("--profile", default="default", help="profile whose training arrays to read")
    p.add_argument("--rows", type=positive_int, default=3000, help="random rows (seeded)")
    p.add_argument("--split", choices=("train", "validation"), default="train",
                   help="the training arrays, or the sweep's held-out validation demos "
                        "(progal sweep-validation)")  # fmt: skip


@command("action-fit", "how well a policy fits demo actions, training or held-out (R^2 per dim)",
         _configure_fit, table=True)  # fmt: skip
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
    from progal.models.configuration import MonolithicConfig
    from progal.training.data import policy_inputs, training_arrays
    from progal.training.sweep import load_validation_arrays

    profile = load_profile(args.profile)
    torch.set_num_threads(max(1, min(2, torch.get_num_threads())))
    ckpt = Path(args.checkpoint)
    policy, _ = load_checkpoint(ckpt)
    policy.eval()
    train = args.split == "train"
    arrays = training_arrays(profile, chunk=CHUNK) if train else load_validation_arrays(profile)
    if isinstance(policy.config, MonolithicConfig):
        policy.set_instructions(arrays["instructions"])
    data = policy_inputs(arrays, policy.config)
    n = len(data["actions"])
    rows = torch.randperm(n, generator=torch.Generator().manual_seed(0))[: args.rows]
    with torch.no_grad():
        pred = torch.cat([
            predicted_first_actions(policy, {k: v[rows[i : i + 250]] for k, v in data.items()})
            for i in range(0, len(rows), 250)
        ]).numpy()  # fmt: skip
    true = data["actions"][rows, 0].numpy()
    table = []
    for j, name in enumerate(ACTION_NAMES):
        varies = bool(np.ptp(true[:, j]) > 0)
        table.append({"action": name,
                      "r2": round(float(r2_score(true[:, j], pred[:, j])), 4) if varies else None,
                      "mae": round(float(mean_absolute_error(true[:, j], pred[:, j])), 4),
                      "target_std": round(float(true[:, j].std()), 4)})  # fmt: skip
    name = "action_fit.json" if train else "action_fit_validation.json"
    atomic_write_json(ckpt.parent / name,
                      {"checkpoint": repo_relative(ckpt), "profile": profile.name,
                       "split": args.split, "rows": len(rows), "of": n, "dims": table})  # fmt: skip
    print_table(table, as_json=args.json, title=f"{repo_relative(ckpt)}: {len(rows)} of {n} "
                f"{args.split} rows (first action of the chunk)")  # fmt: skip
    return 0
