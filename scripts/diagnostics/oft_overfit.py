"""Closed-loop sanity check of an image policy: train it on the training-array rows of a few
demo episodes only, until it fits them, then roll it out on the same scenes (their demo seeds).

A policy that fits its own demos offline but cannot replay them in closed loop points at the
closed loop (inputs at test time, chunk execution, gripper handling), not at the amount of
training. Uses the library's own trainer, agent and rollout; writes one JSON.

Usage: python scripts/diagnostics/oft_overfit.py OUT.json --suite object --count 1 --steps 1500
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time

import numpy as np
import torch


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("out")
    ap.add_argument("--variant", default="base_oft")
    ap.add_argument("--suite", default="object")
    ap.add_argument("--count", type=int, default=1, help="noise-free demos of the suite")
    ap.add_argument("--steps", type=int, default=1500)
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--width", type=int, default=64)
    ap.add_argument("--execute", type=int, default=None)
    ap.add_argument("--profile", default="default")
    ap.add_argument("--override", action="append", default=[], help="config key=value (int)")
    ap.add_argument(
        "--trace",
        action="store_true",
        help="per episode, where the closed-loop TCP path leaves the demo's (first frame whose "
        "TCP lies > 2 cm from every demo TCP position) and the action there against the "
        "expert's at the nearest demo frame",
    )
    args = ap.parse_args()
    torch.set_num_threads(1)

    from progal.config import load_profile
    from progal.envs.demos import iter_demos
    from progal.envs.episode import SUITE_NAMES
    from progal.evaluation.agents import make_agent
    from progal.evaluation.rollout import make_eval_env, run_episode
    from progal.models.configuration import variant_config
    from progal.models.modeling import make_policy
    from progal.seeds import check_scene_seeds
    from progal.training.data import arrays_path, backbone_path, demo_root, policy_inputs
    from progal.training.trainer import seed_everything, train

    profile = load_profile(args.profile)
    arrays = torch.load(arrays_path(profile), mmap=True, weights_only=False)
    ep_base = 0
    for s in SUITE_NAMES:
        if s == args.suite:
            break
        ep_base += json.loads((demo_root(profile) / s / "index.json").read_text())["episodes"]
    chosen = []  # (arrays episode index, demo meta)
    for i, (meta, _) in enumerate(iter_demos(demo_root(profile) / args.suite)):
        if meta["noise_std"] == 0:
            chosen.append((ep_base + i, meta))
        if len(chosen) == args.count:
            break
    eps = torch.tensor([e for e, _ in chosen])
    rows = torch.nonzero(torch.isin(arrays["episode"], eps)).flatten()
    overrides = {"dim": args.width, "token_dim": int(arrays["tokens"].shape[-1])}
    overrides |= {k: int(v) for k, v in (o.split("=") for o in args.override)}
    cfg = variant_config(args.variant, **overrides)
    sub = {k: (v[rows] if isinstance(v, torch.Tensor) else v) for k, v in arrays.items()}
    data = policy_inputs(sub, cfg)
    seed_everything(0)
    policy = make_policy(cfg)
    policy.set_instructions(arrays["instructions"])
    if hasattr(policy, "set_input_stats"):  # as train_variant does (q_t standardised)
        policy.set_input_stats(data["proprio"])
    tcfg = dataclasses.replace(
        profile.train, steps=args.steps, lr=args.lr, warmup_steps=min(100, args.steps),
        checkpoint_every=10**9,
    )  # fmt: skip
    t0 = time.perf_counter()
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        res = train(policy, data, tcfg, 0, f"{tmp}/state.pt", {"name": "overfit"}, progress=False)
    train_s = time.perf_counter() - t0
    policy.eval()
    with torch.no_grad():
        pred = policy.predict_chunk(data)  # Base OFT's regression, Base VLA's decoded tokens
        l1 = float((pred - data["actions"][:, : pred.shape[1]]).abs().mean())
        l1_first = (pred[:, 0] - data["actions"][:, 0]).abs().mean(0).tolist()
    seeds = [int(m["episode_seed"]) for _, m in chosen]
    check_scene_seeds(seeds, "demos")  # training scenes only (never validation/evaluation)
    env = make_eval_env(args.suite, profile.render.resolution)
    agent = make_agent(policy, args.variant, backbone=backbone_path(profile))
    episodes = []
    from progal.evaluation.agents import proprio

    seen = []  # the TCP position at every frame the agent acts on, and its first action
    act = agent.act

    def traced(obs):
        step = act(obs)
        seen.append((proprio(obs)[:3].copy(), np.asarray(step.actions)[0].copy()))
        return step

    if args.trace:
        agent.act = traced
    try:
        for (ep, meta), seed in zip(chosen, seeds, strict=True):
            seen.clear()
            r = run_episode(env, agent, seed, execute=args.execute)
            trace = {}
            if args.trace:
                demo = (arrays["episode"] == ep).nonzero().flatten()
                demo_tcp = arrays["q"][demo, :3].numpy()
                demo_act = arrays["actions"][demo, 0].numpy()
                dist = [float(np.linalg.norm(demo_tcp - pos, axis=1).min()) for pos, _ in seen]
                off = next((i for i, d in enumerate(dist) if d > 0.02), None)
                trace = {"frames_traced": len(seen), "max_dist_m": round(max(dist), 4),
                         "first_frame_off_path": off}  # fmt: skip
                if off is not None:
                    pos, a = seen[off]
                    near = int(np.linalg.norm(demo_tcp - pos, axis=1).argmin())
                    trace["demo_frame_nearest"] = near
                    trace["action_there"] = [round(float(x), 3) for x in a]
                    trace["expert_action_there"] = [round(float(x), 3) for x in demo_act[near]]
                    trace["dist_before_m"] = [round(d, 4) for d in dist[max(0, off - 5) : off + 1]]
            episodes.append({"arrays_episode": ep, "seed": seed,
                             "demo_steps": meta["elapsed_steps"],
                             "instruction_matches": r.instruction == meta["instruction"],
                             **{k: getattr(r, k) for k in ("success", "outcome", "steps",
                                                            "frames")}, **trace})  # fmt: skip
    finally:
        env.close()
    report = {"variant": args.variant, "suite": args.suite, "overrides": overrides,
              "rows": len(rows), "steps": res.steps, "lr": args.lr, "execute": args.execute,
              "train_seconds": round(train_s, 1), "final_train_l1": res.final_losses,
              "eval_l1_all_chunk": l1,
              "eval_l1_first_action_per_dim": [round(x, 4) for x in l1_first],
              "successes": sum(e["success"] for e in episodes), "episodes": episodes,
              "data_key": json.loads(arrays["source"])["key"]}  # fmt: skip
    with open(args.out, "w") as f:
        json.dump(report, f, indent=2)
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
