"""Base OFT train/test input check: the inputs the training arrays hold for a demo frame
against the inputs :class:`progal.evaluation.agents.MonolithicAgent` computes live at rollout
on the same frame (the demo's scene re-created with its reset kwargs, its executed actions
replayed in a state-mode env that renders on demand, as the rollout does).

Usage: python scripts/diagnostics/oft_inputs_check.py OUT.json [--suite object] [--steps 0,10,30]
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import torch


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("out")
    ap.add_argument("--suite", default="object")
    ap.add_argument("--steps", default="0,10,25,40")
    ap.add_argument("--profile", default="default")
    args = ap.parse_args()
    torch.set_num_threads(1)

    from progal.config import load_profile
    from progal.envs.demos import iter_demos
    from progal.envs.episode import SUITE_NAMES
    from progal.evaluation.agents import frame_inputs, proprio
    from progal.evaluation.rollout import make_eval_env
    from progal.models.configuration import variant_config
    from progal.training.data import arrays_path, backbone_path, demo_root

    profile = load_profile(args.profile)
    arrays = torch.load(arrays_path(profile), mmap=True, weights_only=False)
    # episode index of the first noise-free demo of the suite (arrays order: SUITE_NAMES)
    ep_base = 0
    for s in SUITE_NAMES:
        if s == args.suite:
            break
        ep_base += json.loads((demo_root(profile) / s / "index.json").read_text())["episodes"]
    for i, (meta, traj) in enumerate(iter_demos(demo_root(profile) / args.suite)):  # noqa: B007
        if meta["noise_std"] == 0:
            break
    ep = ep_base + i
    rows = torch.nonzero(arrays["episode"] == ep).flatten()
    assert meta["instruction"] == arrays["instructions"][int(arrays["instr_id"][rows[0]])]
    executed = np.asarray(traj["actions"], np.float32)
    cfg = variant_config("base_oft", token_dim=int(arrays["tokens"].shape[-1]))
    env = make_eval_env(args.suite, profile.render.resolution)
    report = {
        "suite": args.suite,
        "episode_seed": meta["episode_seed"],
        "arrays_episode": ep,
        "instruction": meta["instruction"],
        "env_instruction": None,
        "frames": [],
    }
    try:
        env.reset(**meta["reset_kwargs"])
        u = env.unwrapped
        report["env_instruction"] = u.instruction
        want = sorted(int(s) for s in args.steps.split(","))
        for t in range(max(want) + 1):
            if t in want:
                obs = u.observe()
                row = int(rows[t])
                assert int(arrays["step"][row]) == t
                live = frame_inputs(obs, cfg, backbone_path(profile))["tokens"].float()
                cached = arrays["tokens"][row].float()
                q_live = torch.from_numpy(proprio(obs))
                rgb_live = np.asarray(obs["sensor_data"]["base_camera"]["rgb"])[0]
                rgb_demo = np.asarray(traj["obs"]["sensor_data"]["base_camera"]["rgb"][t])
                report["frames"].append({
                    "t": t,
                    "tokens_max_abs_diff": float((live - cached).abs().max()),
                    "tokens_scale_max_abs": float(cached.abs().max()),
                    "rgb_live_vs_demo_max_abs": int(
                        np.abs(rgb_live.astype(int) - rgb_demo.astype(int)).max()),
                    "rgb_arrays_vs_demo_equal": bool(
                        (arrays["rgb"][row].numpy() == rgb_demo).all()),
                    "q_max_abs_diff": float((q_live - arrays["q"][row]).abs().max()),
                    "q_live": [round(float(x), 5) for x in q_live],
                })  # fmt: skip
            env.step(executed[t])
    finally:
        env.close()
    # the same frames one at a time, from the stored demo pixels (the replay above drifts from
    # the recorded physics once objects are in contact, so its later frames are not the same)
    from progal.perception.backbone import frame_tokens, load_backbone

    cam = traj["obs"]["sensor_data"]["base_camera"]
    net = load_backbone(backbone_path(profile))
    diffs = [float((frame_tokens(net, cam["rgb"][t : t + 1], cam["depth"][t : t + 1, ..., 0])[0]
                    .float() - arrays["tokens"][int(rows[t])].float()).abs().max())
             for t in range(len(rows))]  # fmt: skip
    report["stored_frames_tokens_max_abs_diff"] = max(diffs)
    report["stored_frames_tokens_mean_of_max_abs_diff"] = float(np.mean(diffs))
    report["stored_frames"] = len(rows)
    with open(args.out, "w") as f:
        json.dump(report, f, indent=2)
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
