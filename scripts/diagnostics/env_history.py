"""Does an episode depend on what its env ran before? The scripted expert on a few seeds of a
suite, three ways: each seed in a fresh env; all in one env with its PhysX scene kept across
resets (``reconfiguration_freq=0``: what the tasks did before they reconfigured on every
reset); all in one env as the tasks are made now (a new scene on every reset). Prints and
writes, per way, each episode's action-array sha256 (first 12 hex digits), its length and the
way's seconds.

If the second way's digests differ from the first's, a kept scene carries its history into
the next episode; the third's must equal the first's.

Usage: python scripts/diagnostics/env_history.py OUT.json --suite long --seeds 0 1 2
"""

from __future__ import annotations

import argparse
import hashlib
import json
import time

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("out")
    ap.add_argument("--suite", default="long")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--resolution", type=int, default=128)
    args = ap.parse_args()

    import torch

    from progal.envs.demos import DemoSettings, make_demo_env, run_expert_episode
    from progal.seeds import check_scene_seeds

    torch.set_num_threads(1)
    check_scene_seeds(args.seeds, "demos")  # demonstration scenes only
    settings = DemoSettings(resolution=args.resolution, noise_fraction=0.5, noise_std=0.06)

    def digest(env, seed: int) -> dict:
        ep = run_expert_episode(env, seed, settings, record=True)
        actions = np.ascontiguousarray(ep["arrays"]["actions"])
        return {"seed": seed, "sha256": hashlib.sha256(actions.tobytes()).hexdigest()[:12],
                "steps": len(actions)}  # fmt: skip

    def one_env(keep_scene: bool) -> list[dict]:
        env = make_demo_env(args.suite, settings)
        if keep_scene:
            env.unwrapped.reconfiguration_freq = 0  # ManiSkill's reset reads it at each call
        try:
            return [digest(env, s) for s in args.seeds]
        finally:
            env.close()

    def fresh() -> list[dict]:
        rows = []
        for s in args.seeds:
            env = make_demo_env(args.suite, settings)
            try:
                rows.append(digest(env, s))
            finally:
                env.close()
        return rows

    report = {"suite": args.suite, "seeds": args.seeds, "ways": {}}
    ways_to_run = (
        ("fresh env per episode", fresh),
        ("one env, scene kept", lambda: one_env(True)),
        ("one env, new scene on reset (default)", lambda: one_env(False)),
    )
    for name, run in ways_to_run:
        t = time.perf_counter()
        rows = run()
        report["ways"][name] = {"episodes": rows, "seconds": round(time.perf_counter() - t, 1)}
        print(name, [r["sha256"] for r in rows], report["ways"][name]["seconds"], "s", flush=True)
    ways = report["ways"]
    first = [r["sha256"] for r in ways["fresh env per episode"]["episodes"]]
    for name in ("one env, scene kept", "one env, new scene on reset (default)"):
        digests = [r["sha256"] for r in ways[name]["episodes"]]
        report[f"{name}: equals fresh"] = digests == first
    with open(args.out, "w") as f:
        json.dump(report, f, indent=2)
    print(json.dumps({k: v for k, v in report.items() if k != "ways"}))


if __name__ == "__main__":
    main()
