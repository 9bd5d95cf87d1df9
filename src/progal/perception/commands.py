"""CLI: ``progal pretrain-backbone`` (the shared visual backbone, once per profile),
``progal detector-eval`` (learned against oracle detector on validation scenes),
``progal gsm-error`` (GSM centroid error and attribute accuracy on nominal scenes) and
``progal alignment-accuracy`` (alignment pairs against the demos' stored targets)."""

from __future__ import annotations

import argparse
import time
from collections import defaultdict
from typing import Any

import numpy as np

from progal.command_registry import command
from progal.utils.tables import print_table


def measure_gsm(suites: list[str], episodes: int, frames: int, seed_offset: int = 0) -> dict:
    """Per category: 3-D centroid error (mm) of the GSM's visible entities against the true
    poses, perceived-colour and perceived-size accuracy, on nominal episodes of each suite.

    Frames: the first observation and then ``frames - 1`` more after expert steps (scripted
    expert, so the arm moves into view). Only entities detected in the frame are scored.
    """
    import gymnasium as gym
    from tqdm import tqdm

    from progal.envs.expert import ScriptedExpert
    from progal.envs.tasks import env_id
    from progal.perception.detector import Frame, SimDetector, labels_from_env
    from progal.perception.features import SLICES
    from progal.perception.gsm import GroundedStateModule, entity_colour, entity_size
    from progal.utils.render import setup_render_env

    setup_render_env()
    err: dict[str, list[float]] = defaultdict(list)
    colour_ok: dict[str, list[bool]] = defaultdict(list)
    size_ok: dict[str, list[bool]] = defaultdict(list)
    ms: list[float] = []
    for suite in suites:
        env = gym.make(env_id(suite), obs_mode="rgb+depth+segmentation", render_backend="cpu")
        u = env.unwrapped
        seeds = range(seed_offset, seed_offset + episodes)
        for seed in tqdm(seeds, desc=f"gsm-error {suite}", unit="episode", leave=False):
            obs, _ = env.reset(seed=seed)
            gsm = GroundedStateModule(SimDetector(labels_from_env(env)))
            gsm.reset(seed)
            truth = {e.segmentation_id: e for e in u.entities()}
            expert = ScriptedExpert(env)
            for f in range(frames):
                if f:
                    obs, *_ = env.step(expert.act())
                frame = Frame.from_obs(obs)
                t0 = time.perf_counter()
                state = gsm.update(frame, u.policy_camera_params())
                ms.append(1000 * (time.perf_counter() - t0))
                priv = u.privileged_state()
                for feats, mask in zip(state.feats, state.masks, strict=True):
                    if mask is None:
                        continue
                    ids, counts = np.unique(frame.segmentation[mask], return_counts=True)
                    e = truth[int(ids[np.argmax(counts)])]
                    poses = priv["object_poses"] if e.role == "object" else priv["receptacle_poses"]
                    d = feats[SLICES["centroid"]] - poses[e.index][:3]
                    err[e.spec.category].append(1000 * float(np.linalg.norm(d)))
                    colour_ok[e.spec.category].append(entity_colour(feats) == e.spec.colour)
                    size_ok[e.spec.category].append(entity_size(feats) == e.spec.size)
        env.close()
    return {"error_mm": err, "colour_ok": colour_ok, "size_ok": size_ok, "gsm_ms": ms}


def _rows(m: dict[str, Any]) -> list[dict]:
    cats = sorted(m["error_mm"])
    rows = []
    for cat in [*cats, "all"]:
        pick = cats if cat == "all" else [cat]
        e = np.concatenate([m["error_mm"][c] for c in pick])
        col = np.concatenate([m["colour_ok"][c] for c in pick])
        siz = np.concatenate([m["size_ok"][c] for c in pick])
        rows.append(
            {
                "category": cat,
                "n": len(e),
                "err_mean_mm": float(e.mean()),
                "err_p95_mm": float(np.percentile(e, 95)),
                "err_max_mm": float(e.max()),
                "colour_acc": float(col.mean()),
                "size_acc": float(siz.mean()),
            }
        )
    return rows


def _configure_error(p: argparse.ArgumentParser) -> None:
    p.add_argument("--suite", default="all", help="a suite, a comma list, or 'all'")
    p.add_argument("--episodes", type=int, default=20, help="episodes per suite")
    p.add_argument("--frames", type=int, default=1, help="frames per episode (expert steps)")
    p.add_argument("--seed-offset", type=int, default=0, help="the first scene seed")


@command(
    "gsm-error",
    "GSM 3-D centroid error (mm) and colour/size accuracy on nominal scenes",
    _configure_error,
    table=True,
)
def gsm_error(args: argparse.Namespace) -> int:
    from progal.envs.commands import _suites

    m = measure_gsm(_suites(args.suite), args.episodes, args.frames, args.seed_offset)
    rows = _rows(m)
    ms = np.asarray(m["gsm_ms"])
    title = (
        f"GSM on nominal scenes ({args.suite}, {args.episodes} episodes x {args.frames} "
        f"frames); GSM update {ms.mean():.1f} ms mean, {np.median(ms):.1f} ms median"
    )
    print_table(rows, as_json=args.json, title=title)
    return 0


def _configure_alignment(p: argparse.ArgumentParser) -> None:
    p.add_argument("demos", nargs="+", help="suite directories (index.json) or shard .h5 files")


@command(
    "alignment-accuracy",
    "alignment pairs e+ against the demos' stored targets",
    _configure_alignment,
    table=True,
)
def alignment_accuracy_cmd(args: argparse.Namespace) -> int:
    from progal.perception.alignment import alignment_accuracy

    r = alignment_accuracy(args.demos)
    rows = [
        {"suite": s, "pairs": v["pairs"], "accuracy": v["accuracy"]}
        for s, v in sorted(r["per_suite"].items())
    ]
    rows.append({"suite": "all", "pairs": r["pairs"], "accuracy": r["accuracy"]})
    title = (
        f"alignment pairs ({r['episodes']} demos, "
        f"{r['episodes_with_one_event_per_subgoal']} with one event per sub-goal)"
    )
    print_table(rows, as_json=args.json, title=title)
    return 0


@command(
    "pretrain-backbone",
    "pretrain the shared visual backbone on the profile's demo frames "
    "(dense labels of every object; resumes)",
    profile=True,
)
def pretrain_backbone_cmd(args: argparse.Namespace) -> int:
    """Writes ``results/<profile>/checkpoints/backbone/``: ``backbone.pt`` (the weights with
    their config and provenance), ``train_state.pt`` (resume), ``pretrain.json`` (frames,
    steps, seconds, the last losses) and ``run.json``."""
    import dataclasses

    import torch

    from progal.config import TrainConfig, load_profile, repo_relative, write_run_record
    from progal.perception.backbone import (
        BackbonePretraining,
        class_weights,
        pretraining_frames,
        save_backbone,
    )
    from progal.training.data import backbone_path, demo_dirs
    from progal.training.runs import BACKBONE_THREADS
    from progal.training.trainer import seed_everything, train
    from progal.utils.io import write_record

    profile = load_profile(args.profile)
    cfg = profile.backbone
    out = backbone_path(profile).parent
    torch.set_num_threads(BACKBONE_THREADS)  # fixed, whatever the job's cores: same bits
    dirs = demo_dirs(profile)
    t0 = time.perf_counter()
    frames = pretraining_frames(dirs, cfg)
    load_s = time.perf_counter() - t0
    print(
        f"[progal] {len(frames['rgb'])} pretraining frames from {len(dirs)} suites ({load_s:.0f} s)"
    )
    seed_everything(cfg.seed)
    model = BackbonePretraining(cfg, class_weights(frames["class"]))
    tcfg = TrainConfig(
        steps=cfg.steps,
        batch_size=cfg.batch_size,
        lr=cfg.lr,
        warmup_steps=min(100, cfg.steps),
        checkpoint_every=500,
    )
    source = {"demos": [repo_relative(d) for d in dirs], "frames": len(frames["rgb"])}
    meta = {"config": cfg.to_dict(), "name": "backbone", "data": source}
    result = train(model, frames, tcfg, cfg.seed, out / "train_state.pt", meta)
    save_backbone(backbone_path(profile), model.net, cfg, {"data": source})
    summary = {
        "frames": len(frames["rgb"]),
        "steps": result.steps,
        "batch_size": cfg.batch_size,
        "resumed_from": result.resumed_from,
        "final_losses": result.final_losses,
        "frame_load_seconds": round(load_s, 1),
        "train_seconds": round(result.seconds, 1),
        "parameters": sum(p.numel() for p in model.net.parameters()),
    }
    write_record(out / "pretrain.json", summary)  # the seconds to pretrain.timing.json
    write_run_record(out, cfg, profile=profile.to_dict(), train=dataclasses.asdict(tcfg))
    print(
        f"[progal] backbone: {result.steps} steps in {result.seconds:.0f} s; "
        f"losses {result.final_losses}"
    )
    return 0


def _configure_detector_eval(p: argparse.ArgumentParser) -> None:
    p.add_argument("--backbone", help="a backbone.pt (default: the profile's pretrained one)")
    p.add_argument(
        "--perturbation",
        help="a perturbation NAME:LEVEL, e.g. sensor/gaussian:5, or a development one, "
        "dev/<family>:<arg> (progal.evaluation.dev_perturbations), e.g. dev/noise:3",
    )
    p.add_argument("--suite", default="all", help="a suite, a comma list, or 'all'")
    p.add_argument("--episodes", type=int, default=10, help="validation scenes per suite")
    p.add_argument("--frames", type=int, default=4, help="frames per scene")
    p.add_argument("--stride", type=int, default=12, help="expert steps between frames")
    p.add_argument("--out", help="also write the rows to this JSON file (atomically)")


@command(
    "detector-eval",
    "learned against oracle detector on validation scenes: precision, "
    "recall, attributes, centroid error",
    _configure_detector_eval,
    table=True,
    profile=True,
)
def detector_eval_cmd(args: argparse.Namespace) -> int:
    from pathlib import Path

    from progal.config import load_profile, repo_relative
    from progal.envs.commands import _suites
    from progal.envs.perturbations import make_perturbation
    from progal.perception.detector import labels_from_env
    from progal.perception.detector_eval import evaluate_detectors, summarise
    from progal.perception.detector_factory import make_detector
    from progal.training.data import backbone_path
    from progal.utils.io import atomic_write_json

    profile = load_profile(args.profile)
    from progal.evaluation.dev_perturbations import is_dev_name, make_dev_perturbation

    if is_dev_name(args.perturbation):  # the development set (validation seeds, as always)
        perturbation = make_dev_perturbation(args.perturbation)
    else:
        perturbation = make_perturbation(args.perturbation) if args.perturbation else None
    backbone = Path(args.backbone) if args.backbone else backbone_path(profile)
    learned = make_detector("learned", backbone=backbone)  # a clear error when it is missing
    detectors = {
        "learned": lambda env: learned,
        "oracle": lambda env: make_detector("oracle", labels=labels_from_env(env)),
    }
    pooled = evaluate_detectors(
        detectors,
        _suites(args.suite),
        args.episodes,
        args.frames,
        args.stride,
        profile.render.resolution,
        perturbation,
    )
    rows = [
        {"detector": name, "perturbation": args.perturbation or "nominal", **summarise(p)}
        for name, p in pooled.items()
    ]
    if args.out:
        atomic_write_json(
            args.out,
            {
                "backbone": repo_relative(backbone),
                "suite": args.suite,
                "episodes_per_suite": args.episodes,
                "frames": args.frames,
                "stride": args.stride,
                "split": "validation",
                "rows": rows,
            },
        )
    title = (
        f"detectors on validation scenes ({args.suite}, {args.episodes} scenes x "
        f"{args.frames} frames), {args.perturbation or 'nominal'}"
    )
    print_table(rows, as_json=args.json, title=title)
    return 0
