"""``progal train`` and ``progal rollout``: one (variant, seed) of a profile, resumable.

Layout: ``results/<profile>/checkpoints/<variant>/seed<S>/`` holds ``policy.pt`` (the final
policy with its resolved config and commit), ``train_state.pt`` (for resume), ``train.json``
(losses, steps, wall time, number of samples) and ``run.json`` (profile, config, machine).
``results/<profile>/rollouts/<variant>/seed<S>/<suite>.json`` holds the episodes of a nominal
rollout and its success rate with the Wilson interval.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import torch

from progal.cli import command
from progal.config import load_profile, repo_relative, write_run_record
from progal.evaluation.metrics import wilson
from progal.utils.io import atomic_write_json
from progal.utils.tables import print_table

CHUNK = 8  # action-chunk length stored in the arrays (>= every variant's chunk)


def run_dir(profile, variant: str, seed: int) -> Path:
    return profile.results_dir / "checkpoints" / variant / f"seed{seed}"


def _configure_train(p: argparse.ArgumentParser) -> None:
    p.add_argument("--variant", required=True, help="a variant name (progal variants lists them)")
    p.add_argument("--seed", type=int, required=True)
    p.add_argument("--profile", default="default", help="profile name or YAML path")
    p.add_argument("--steps", type=int, help="override the profile's train.steps")


@command("train", "train one variant and seed on the profile's demos (resumes)", _configure_train)
def train_cmd(args: argparse.Namespace) -> int:
    import dataclasses

    from progal.models.checkpoint import save_checkpoint
    from progal.models.configuration import MonolithicConfig, variant_config
    from progal.models.modeling import make_policy
    from progal.training.data import policy_inputs, training_arrays
    from progal.training.trainer import seed_everything, train

    profile = load_profile(args.profile)
    cfg = variant_config(args.variant)
    tcfg = (
        profile.train
        if args.steps is None
        else dataclasses.replace(profile.train, steps=args.steps)
    )
    out = run_dir(profile, args.variant, args.seed)
    torch.set_num_threads(max(1, min(2, torch.get_num_threads())))
    arrays = training_arrays(profile, chunk=CHUNK)
    image = isinstance(cfg, MonolithicConfig)
    data = policy_inputs(arrays, cfg)
    seed_everything(args.seed)
    policy = make_policy(cfg)
    if image:
        policy.set_instructions(arrays["instructions"])
    meta = {"config": cfg.to_dict(), "name": f"{args.variant}/seed{args.seed}",
            "train": dataclasses.asdict(tcfg), "data": arrays["source"]}  # fmt: skip
    t0 = time.perf_counter()
    result = train(policy, data, tcfg, args.seed, out / "train_state.pt", meta)
    save_checkpoint(out / "policy.pt", policy, seed=args.seed, profile=profile.name,
                    train=dataclasses.asdict(tcfg), data=arrays["source"])  # fmt: skip
    n = len(data["actions"])
    summary = {"variant": args.variant, "seed": args.seed, "steps": result.steps,
               "resumed_from": result.resumed_from, "samples": n,
               "batch_size": tcfg.batch_size, "final_losses": result.final_losses,
               "train_seconds": round(result.seconds, 1),
               "wall_seconds": round(time.perf_counter() - t0, 1)}  # fmt: skip
    atomic_write_json(out / "train.json", summary)
    write_run_record(out, cfg, profile=profile.to_dict(), seed=args.seed)
    print(f"[progal] {args.variant} seed {args.seed}: {result.steps} steps on {n} samples in "
          f"{result.seconds:.0f} s; losses {result.final_losses}")  # fmt: skip
    return 0


def _configure_arrays(p: argparse.ArgumentParser) -> None:
    p.add_argument("--profile", default="default", help="profile name or YAML path")


@command("arrays", "build the profile's training arrays from its demos (GSM on every frame)",
         _configure_arrays)  # fmt: skip
def arrays_cmd(args: argparse.Namespace) -> int:
    from progal.training.data import arrays_path, training_arrays

    profile = load_profile(args.profile)
    t0 = time.perf_counter()
    arrays = training_arrays(profile, chunk=CHUNK)
    print(f"[progal] {len(arrays['actions'])} samples from {arrays['episode'].max() + 1} episodes "
          f"in {arrays_path(profile)} ({time.perf_counter() - t0:.0f} s)")  # fmt: skip
    return 0


def _configure_rollout(p: argparse.ArgumentParser) -> None:
    p.add_argument("--variant", required=True)
    p.add_argument("--seed", type=int, default=0, help="training seed (picks the checkpoint)")
    p.add_argument("--profile", default="default")
    p.add_argument("--checkpoint", help="a policy.pt (default: the profile's for variant/seed)")
    p.add_argument("--suite", default="all", help="spatial, object, goal, long or all")
    p.add_argument("--episodes", type=int, help="per suite (default: the profile's eval size)")
    p.add_argument("--out", help="write the episodes and rates here (a directory)")
    p.add_argument("--execute", type=int, help="actions run per predicted chunk (default: all)")


@command("rollout", "closed-loop nominal rollouts of a trained policy, success per suite",
         _configure_rollout, table=True)  # fmt: skip
def rollout_cmd(args: argparse.Namespace) -> int:
    from progal.envs.episode import SUITE_NAMES
    from progal.evaluation.agents import make_agent
    from progal.evaluation.rollout import evaluate
    from progal.models.checkpoint import load_checkpoint

    profile = load_profile(args.profile)
    ckpt = Path(args.checkpoint) if args.checkpoint else (
        run_dir(profile, args.variant, args.seed) / "policy.pt")  # fmt: skip
    policy, _ = load_checkpoint(ckpt)
    torch.set_num_threads(1)
    agent = make_agent(policy, args.variant)
    suites = SUITE_NAMES if args.suite == "all" else (args.suite,)
    episodes = args.episodes or profile.eval.episodes_per_cell
    rows, total_s, total_n = [], 0, 0
    for suite in suites:
        results = evaluate(agent, suite, episodes, seed=args.seed,
                           resolution=profile.render.resolution, execute=args.execute)  # fmt: skip
        rate = wilson(sum(r.success for r in results), len(results))
        total_s, total_n = total_s + rate.successes, total_n + rate.n
        outcomes = {
            o: sum(r.outcome == o for r in results)
            for o in ("grounding_fail", "grasp_fail", "planning_fail", "clarify")
        }
        rows.append({"suite": suite, "success": f"{rate.successes}/{rate.n}",
                     "rate % [Wilson 95%]": str(rate), **outcomes})  # fmt: skip
        if args.out:
            atomic_write_json(Path(args.out) / f"{suite}.json", {
                "variant": args.variant, "seed": args.seed, "checkpoint": repo_relative(ckpt),
                "successes": rate.successes, "n": rate.n, "rate": rate.rate,
                "wilson95": [rate.low, rate.high],
                "episodes": [r.to_dict() for r in results]})  # fmt: skip
    mean = wilson(total_s, total_n)
    rows.append({"suite": "all", "success": f"{total_s}/{total_n}",
                 "rate % [Wilson 95%]": str(mean)})  # fmt: skip
    print_table(rows, as_json=args.json)
    return 0


def _configure_nominal(p: argparse.ArgumentParser) -> None:
    p.add_argument("--variant", default="progal")
    p.add_argument("--profile", default="default")


@command("nominal", "nominal success per suite pooled over the profile's seeds (reads rollouts)",
         _configure_nominal, table=True)  # fmt: skip
def nominal_cmd(args: argparse.Namespace) -> int:
    """Pool the per-seed rollout files of one variant: per suite, successes / episodes with the
    Wilson interval, and the per-seed rates beside them (SPEC section 6)."""
    from progal.envs.episode import SUITE_NAMES
    from progal.utils.io import read_json

    profile = load_profile(args.profile)
    root = profile.results_dir / "rollouts" / args.variant
    rows, total = [], [0, 0]
    for suite in SUITE_NAMES:
        files = {seed: root / f"seed{seed}" / f"{suite}.json" for seed in profile.seeds}
        found = {seed: read_json(f) for seed, f in files.items() if f.exists()}
        if not found:
            continue
        s = sum(r["successes"] for r in found.values())
        n = sum(r["n"] for r in found.values())
        total = [total[0] + s, total[1] + n]
        per_seed = ", ".join(f"{r['successes']}/{r['n']}" for r in found.values())
        rows.append({"suite": suite, "seeds": len(found), "success": f"{s}/{n}",
                     "rate % [Wilson 95%]": str(wilson(s, n)), "per seed": per_seed})  # fmt: skip
    if not rows:
        raise FileNotFoundError(f"no rollouts under {root}: run the rollout_nominal rule first")
    rows.append({"suite": "all", "seeds": len(profile.seeds), "success": f"{total[0]}/{total[1]}",
                 "rate % [Wilson 95%]": str(wilson(*total)), "per seed": ""})  # fmt: skip
    print_table(rows, as_json=args.json, title=f"{args.variant}, profile {profile.name}, nominal")
    return 0
