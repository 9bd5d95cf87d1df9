"""CLI of the simulated world: expert-bench, render-bench, demos, suite-frames."""

from __future__ import annotations

import argparse
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

from progal.command_registry import command, non_negative_int, positive_int
from progal.envs.episode import suite_list
from progal.utils.tables import print_table


def _suites(name: str) -> list[str]:
    from progal.envs.tasks import SUITES, env_id

    if name == "all":
        return list(SUITES)
    return [s for s in name.split(",") if env_id(s)]


def _configure_expert(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--suite", type=suite_list, default="all", help="a suite, a comma list, or 'all'"
    )
    p.add_argument("--episodes", type=positive_int, default=100, help="episodes per suite")
    p.add_argument("--seed-offset", type=int, default=0, help="the first scene seed")
    p.add_argument("--noise-std", type=float, default=0.0, help="DART noise on position")


@command(
    "expert-bench",
    "success and mean steps of the scripted expert per suite and category (state-only)",
    _configure_expert,
    table=True,
)
def expert_bench(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from progal.envs.demos import DemoSettings, make_demo_env, run_expert_episode

    settings = DemoSettings(
        noise_fraction=1.0 if args.noise_std > 0 else 0.0, noise_std=args.noise_std
    )
    rows = []
    for suite in _suites(args.suite):
        env = make_demo_env(suite, settings, obs_mode="state_dict")
        by_cat: dict[str, list[dict]] = defaultdict(list)
        t0 = time.perf_counter()
        seeds = range(args.seed_offset, args.seed_offset + args.episodes)
        for seed in tqdm(seeds, desc=f"expert {suite}", unit="episode", leave=False):
            r = run_expert_episode(env, seed, settings, record=False)
            by_cat[r["category"]].append(r)
        wall = time.perf_counter() - t0
        env.close()
        everything = [r for rs in by_cat.values() for r in rs]
        for cat, rs in [*sorted(by_cat.items()), ("all", everything)]:
            ok = [r for r in rs if r["success"]]
            outcomes = defaultdict(int)
            for r in rs:
                outcomes[r["outcome"]] += 1
            rows.append(
                {
                    "suite": suite,
                    "category": cat,
                    "episodes": len(rs),
                    "success": len(ok) / len(rs),
                    "mean_steps": float(np.mean([r["steps"] for r in ok])) if ok else float("nan"),
                    "fails": {k: v for k, v in sorted(outcomes.items()) if k != "success"},
                    "wall_s": round(wall, 1) if cat == "all" else None,
                }
            )
    print_table(rows, as_json=args.json, title="scripted expert (target category)")
    worst = min(r["success"] for r in rows if r["category"] == "all")
    return 0 if worst >= 0.95 else 1


def _configure_render(p: argparse.ArgumentParser) -> None:
    p.add_argument("--suite", default="spatial", help="the suite whose scenes are rendered")
    p.add_argument("--steps", type=int, default=100, help="timed steps per measure")
    p.add_argument("--resolution", type=int, default=128, help="camera resolution (pixels)")
    p.add_argument("--robot", default="panda_lite", help="panda_lite (default) or panda")


@command(
    "render-bench",
    "ms per rendered step (rgb+depth+segmentation) and per state-only step",
    _configure_render,
    table=True,
)
def render_bench(args: argparse.Namespace) -> int:
    import gymnasium as gym

    from progal.envs.demos import single_thread_simulation
    from progal.envs.expert import ScriptedExpert
    from progal.envs.tasks import env_id
    from progal.utils.render import setup_render_env

    setup_render_env()
    single_thread_simulation()
    rows = []
    for label, obs_mode, backend, lazy in (
        ("state-only step", "state_dict", "none", False),
        ("rendered step", "rgb+depth+segmentation", "cpu", False),
        ("render only (observe)", "state_dict", "cpu", True),
    ):
        env = gym.make(
            env_id(args.suite),
            obs_mode=obs_mode,
            render_backend=backend,
            camera_resolution=args.resolution,
            robot_uids=args.robot,
        )
        expert = ScriptedExpert(env)
        env.reset(seed=0)
        for _ in range(5):  # warm-up (the first render compiles shaders)
            env.unwrapped.observe() if lazy else env.step(expert.act())
        times, seed = [], 0
        while len(times) < args.steps:
            a = expert.act()
            t = time.perf_counter()
            if lazy:
                env.unwrapped.observe()
            else:
                _, _, term, trunc, _ = env.step(a)
            times.append(time.perf_counter() - t)
            if not lazy and (term or trunc):
                seed += 1
                env.reset(seed=seed)
        env.close()
        rows.append(
            {
                "measure": label,
                "robot": args.robot,
                "resolution": args.resolution,
                "ms_mean": 1000 * float(np.mean(times)),
                "ms_median": 1000 * float(np.median(times)),
                "ms_p90": 1000 * float(np.percentile(times, 90)),
                "n": len(times),
            }
        )
    print_table(rows, as_json=args.json, title=f"render bench ({args.suite})")
    return 0


def _configure_demos(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--suite", type=suite_list, required=True, help="a suite, a comma list, or 'all'"
    )
    p.add_argument("--episodes", type=positive_int, required=True, help="seeds tried per suite")
    p.add_argument("--out", required=True, help="output directory (one sub-folder per suite)")
    p.add_argument("--seed-offset", type=int, default=0, help="the first scene seed")
    p.add_argument("--resolution", type=int, default=128, help="camera resolution (pixels)")
    p.add_argument("--workers", type=int, default=1, help="worker processes (one shard each)")
    p.add_argument(
        "--noise-fraction",
        type=float,
        default=0.5,
        help="share of episodes with DART noise on the executed actions, in [0, 1]",
    )
    p.add_argument(
        "--noise-std",
        type=float,
        default=0.06,
        help="DART noise on position of a noisy episode, in [0, 0.3]",
    )
    p.add_argument(
        "--episodes-per-shard", type=int, default=10, help="seeds per shard (the unit of resume)"
    )


@command(
    "demos", "record scripted-expert demonstrations (.h5 + .json)", _configure_demos, table=True
)
def demos(args: argparse.Namespace) -> int:
    from progal.envs.demos import DemoSettings, collect_demos, recorded_wall_s

    settings = DemoSettings(
        resolution=args.resolution,
        noise_fraction=args.noise_fraction,
        noise_std=args.noise_std,
        episodes_per_shard=args.episodes_per_shard,
    )
    rows = []
    for suite in _suites(args.suite):
        t0 = time.perf_counter()
        index = collect_demos(
            suite, args.episodes, args.out, args.seed_offset, settings, workers=args.workers
        )
        rows.append(
            {
                "suite": suite,
                "episodes": index["episodes"],
                "skipped": index["skipped"],
                "steps": index["steps"],
                "MB": index["bytes"] / 1e6,
                "wall_s (this run)": round(time.perf_counter() - t0, 1),
                "shard_wall_s": round(recorded_wall_s(Path(args.out) / suite), 1),
            }
        )
    print_table(rows, as_json=args.json, title=f"demos in {args.out}")
    return 0


def _configure_data_check(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--write",
        action="store_true",
        help="record the checkout's demos as the profile's manifest (refused over a different "
        "recorded one unless --replace)",
    )
    p.add_argument(
        "--replace", action="store_true", help="with --write: replace a different manifest"
    )


@command(
    "data-check",
    "compare the profile's demos with its recorded manifest (the shards' sha256)",
    _configure_data_check,
    table=True,
    profile=True,
)
def data_check(args: argparse.Namespace) -> int:
    """Exit 0 when the checkout's demos are the recorded ones (or none is recorded), 1 when
    they differ: results trained on other demos will not match the committed results, even
    with the same seeds and code (:func:`progal.envs.demos.manifest_differences`)."""
    from progal.config import ConfigError, load_profile, repo_relative
    from progal.envs.demos import demo_manifest, manifest_differences
    from progal.training.data import demo_groups, manifest_path
    from progal.utils.io import atomic_write_json, read_json

    profile = load_profile(args.profile)
    current = demo_manifest(demo_groups(profile))
    path = manifest_path(profile)
    recorded = read_json(path) if path.exists() else None
    differences = manifest_differences(current, recorded) if recorded else []
    if args.write:
        if differences and not args.replace:
            raise ConfigError(
                f"{repo_relative(path)} records other demos ({len(differences)} differences): "
                "pass --replace to record these instead"
            )
        atomic_write_json(path, current)
        recorded, differences = current, []
    rows = [
        {
            "demos": f"{group}/{suite}",
            "episodes": index["episodes"],
            "steps": index["steps"],
            "shards": len(index["shards"]),
            "recorded": "none"
            if recorded is None
            else (
                "different"
                if any(d.startswith(f"{group}/{suite}:") for d in differences)
                else "same"
            ),
        }
        for group, suites in current.items()
        for suite, index in suites.items()
    ]
    where = repo_relative(path) if recorded is not None else "no manifest recorded"
    print_table(rows, as_json=args.json, title=f"demos of profile {profile.name} ({where})")
    for line in differences:
        print(f"  {line}")
    return 1 if differences else 0


def _configure_frames(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", default="results/figures", help="the folder of the PNGs")
    p.add_argument("--seed", type=non_negative_int, default=0, help="the scene seed of every suite")
    p.add_argument("--resolution", type=int, default=128, help="camera resolution (pixels)")


@command(
    "suite-frames",
    "save one rendered frame per suite as results/figures/suite_<s>.png",
    _configure_frames,
    table=True,
)
def suite_frames(args: argparse.Namespace) -> int:
    import gymnasium as gym
    from PIL import Image

    from progal.envs.tasks import SUITES
    from progal.utils.io import atomic_save
    from progal.utils.render import setup_render_env

    setup_render_env()
    rows = []
    for suite, eid in SUITES.items():
        env = gym.make(
            eid,
            obs_mode="rgb+depth+segmentation",
            render_backend="cpu",
            camera_resolution=args.resolution,
        )
        obs, _ = env.reset(seed=args.seed)
        cam = obs["sensor_data"]["base_camera"]
        rgb, seg = cam["rgb"][0].numpy(), cam["segmentation"][0, ..., 0].numpy()
        pixels = {
            e.spec.name: int((seg == e.segmentation_id).sum())
            for e in env.unwrapped.entities()
            if e.role == "object"
        }
        path = Path(args.out) / f"suite_{suite}.png"
        atomic_save(path, lambda p, rgb=rgb: Image.fromarray(rgb).save(p, format="PNG"))
        rows.append(
            {
                "suite": suite,
                "file": str(path),
                "instruction": env.unwrapped.instruction,
                "min_object_pixels": min(pixels.values()),
            }
        )
        env.close()
    print_table(rows, as_json=args.json)
    return 0
