"""A short stretch of a sweep point's training run, for A/B checks against its snapshots.

Trains ``--variant`` on the profile's full training arrays exactly as ``progal sweep-point``
trains the point (same seed, batch order, AdamW, warm-up and cosine schedule over ``--cap``
steps) but stops at ``--stop-at`` and saves ``policy.pt`` there, so the result is comparable
step for step with the point's ``policy_s<N>.pt``. ``--raw-proprio`` leaves q_t unnormalised
(the behaviour before ``set_input_stats``). Then score it with ``progal action-fit`` and
``progal rollout --checkpoint ... --split validation``.

Usage: python scripts/diagnostics/oft_short_run.py OUT_DIR [--stop-at 1500] [--raw-proprio]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import torch


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("out")
    ap.add_argument("--variant", default="base_oft")
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--width", type=int, default=64)
    ap.add_argument("--chunk", type=int, default=8)
    ap.add_argument("--cap", type=int, default=6000)
    ap.add_argument("--stop-at", type=int, default=1500)
    ap.add_argument("--raw-proprio", action="store_true")
    ap.add_argument("--profile", default="default")
    args = ap.parse_args()
    torch.set_num_threads(1)

    from progal.config import load_profile
    from progal.models.checkpoint import save_checkpoint
    from progal.models.configuration import variant_config
    from progal.models.modeling import make_policy
    from progal.training.data import policy_inputs, training_arrays
    from progal.training.runs import CHUNK
    from progal.training.trainer import seed_everything, train

    profile = load_profile(args.profile)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    arrays = training_arrays(profile, chunk=CHUNK)
    over = {"dim": args.width, "chunk": args.chunk, "token_dim": int(arrays["tokens"].shape[-1])}
    cfg = variant_config(args.variant, **over)
    data = policy_inputs(arrays, cfg)
    seed = profile.sweep.seed
    seed_everything(seed)
    policy = make_policy(cfg)
    policy.set_instructions(arrays["instructions"])
    if not args.raw_proprio:
        policy.set_input_stats(data["proprio"])
    tcfg = dataclasses.replace(profile.train, lr=args.lr, steps=args.cap,
                               warmup_steps=min(profile.train.warmup_steps, args.cap))  # fmt: skip
    meta = {"config": cfg.to_dict(), "name": f"{args.variant}/short",
            "train": dataclasses.asdict(tcfg), "raw_proprio": args.raw_proprio}  # fmt: skip
    t0 = time.perf_counter()
    res = train(policy, data, tcfg, seed, out / "train_state.pt", meta, stop_at=args.stop_at)
    wall = time.perf_counter() - t0
    save_checkpoint(
        out / "policy.pt", policy, seed=seed, steps=res.steps, raw_proprio=args.raw_proprio
    )
    summary = {"variant": args.variant, "overrides": over, "lr": args.lr, "cap": args.cap,
               "steps": res.steps, "raw_proprio": args.raw_proprio, "seed": seed,
               "batch_size": tcfg.batch_size, "samples": len(data["actions"]),
               "final_losses": res.final_losses, "train_seconds": round(res.seconds, 1),
               "seconds_per_step": round(wall / max(1, res.steps - res.resumed_from), 4),
               "resumed_from": res.resumed_from,
               "threads": torch.get_num_threads()}  # fmt: skip
    (out / "train.json").write_text(json.dumps(summary, indent=2))
    print(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
