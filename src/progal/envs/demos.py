"""Scripted-expert demonstrations in ManiSkill's trajectory format (.h5 + .json).

``collect_demos(suite, episodes, out_dir)`` writes ``out_dir/<suite>/shard_XXXX.{h5,json}``
(``episodes_per_shard`` seeds each) and, when every shard is there,
``out_dir/<suite>/index.json``. Layout of one shard, as ManiSkill's ``RecordEpisode`` writes
it (``traj_<i>`` groups; the json has ``env_info`` and ``episodes``), plus our fields:

- ``traj_i/obs/agent/{qpos,qvel}``, ``obs/extra/tcp_pose`` (q_t), ``obs/sensor_data/base_camera/
  {rgb,depth,segmentation}`` (uint8 RGB, int16 depth in mm, int16 per-actor ids),
  ``obs/sensor_param/base_camera/{intrinsic_cv,extrinsic_cv,cam2world_gl}`` (the true ones):
  T+1 entries (the last observation after the last action), every step rendered.
- ``actions`` (T, 7): the executed actions (bit-exact replay); ``expert_actions`` (T, 7): the
  clean expert action, the behaviour-cloning label (they differ only in DART-noise episodes).
- ``terminated``, ``truncated``, ``success`` (T,), ``env_states`` (for ManiSkill's replay tool).
- ``subgoal_index`` (T+1,): the state-derived sub-goal index; ``gripper_closed`` (T,): the
  gripper command; sub-goal boundaries = the steps where it changes (json:
  ``subgoal_boundaries``, the paper's "segment each demo at gripper events", section 3).
- ``privileged/object_poses`` (T+1, n, 7), ``privileged/receptacle_poses``: for evaluating the
  GSM only; no model trains on them.
- ``shard_XXXX.timing.json``: its wall time (kept apart: the shard's bytes depend only on its
  seeds and settings). ``index.json``: per shard episodes, steps, bytes (deterministic too).
- json per episode: ``episode_seed``, ``reset_kwargs`` (with the EpisodeSpec), ``instruction``,
  ``instruction_type``, ``templates``, ``targets``, ``target_segmentation_ids``, ``entities``
  (role, spec, segmentation id), ``nominal_camera`` (the calibration a policy may use),
  ``noise_std``.

Only successful episodes are kept (as ManiSkill's replay tool does without
``--allow-failure``); the json lists the skipped seeds. A shard is written to temporary
files and renamed into place, the json last, so an interrupted run leaves no file a later
stage reads; a rerun skips shards whose json exists (resumable). Same arguments -> same
episodes (seeds ``seed_offset + i``; DART noise from the seed).
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from progal.errors import DemoError
from progal.utils.io import atomic_path, atomic_write_json, file_digest, read_json

IMAGE_MODE = "rgb+depth+segmentation"


@dataclass(frozen=True)
class DemoSettings:
    """How demonstrations are made; every field is recorded in the shard's json."""

    resolution: int = 128
    noise_fraction: float = 0.5
    noise_std: float = 0.06
    episodes_per_shard: int = 10
    compression: int = 4

    def __post_init__(self) -> None:
        if not 0.0 <= self.noise_fraction <= 1.0:
            raise ValueError(f"noise_fraction={self.noise_fraction!r}: must be in [0, 1]")
        if not 0.0 <= self.noise_std <= 0.3:
            raise ValueError(f"noise_std={self.noise_std!r}: must be in [0, 0.3]")
        if self.episodes_per_shard < 1:
            raise ValueError(f"episodes_per_shard={self.episodes_per_shard!r}: at least 1")


def _episode_noise(seed: int, settings: DemoSettings) -> tuple[float, np.random.Generator]:
    rng = np.random.default_rng(np.random.SeedSequence([seed, 7]))
    noisy = rng.random() < settings.noise_fraction
    return (settings.noise_std if noisy else 0.0), rng


def _stack(items: list[Any]) -> Any:
    """Stack a list of (nested dicts of) arrays along a new first axis."""
    if isinstance(items[0], dict):
        return {k: _stack([it[k] for it in items]) for k in items[0]}
    return np.stack([np.asarray(it) for it in items])


def _to_numpy(tree: Any) -> Any:
    if isinstance(tree, dict):
        return {k: _to_numpy(v) for k, v in tree.items()}
    if hasattr(tree, "cpu"):
        return tree.cpu().numpy()[0]
    return np.asarray(tree)


def _write_group(group, tree: dict[str, Any], compression: int) -> None:
    """Write nested dicts of arrays; sorted keys and no timestamps make the bytes a function
    of the data (ManiSkill's state dicts come in per-process hash order)."""
    for k, v in sorted(tree.items()):
        if isinstance(v, dict):
            _write_group(group.create_group(k, track_order=True), v, compression)
        else:
            big = v.ndim >= 3
            group.create_dataset(
                k,
                data=v,
                compression="gzip" if big else None,
                compression_opts=compression if big else None,
                shuffle=big,
                track_times=False,
            )


def run_expert_episode(env, seed: int, settings: DemoSettings, record: bool) -> dict | None:
    """One expert episode; with ``record`` returns its arrays and metadata (None on failure)."""
    from progal.envs.expert import ScriptedExpert
    from progal.envs.tasks import MAX_EPISODE_STEPS

    u = env.unwrapped
    noise_std, rng = _episode_noise(seed, settings)
    expert = ScriptedExpert(env, noise_std=noise_std, rng=rng)
    obs, info = env.reset(seed=seed)
    observations = [_to_numpy(obs)] if record else []
    states = [_to_numpy(u.get_state_dict())] if record else []
    subgoal = [u.subgoal_index]
    privileged = [u.privileged_state()] if record else []
    executed, clean, term, trunc, succ = [], [], [], [], []
    for _ in range(MAX_EPISODE_STEPS[u.SUITE]):
        a_exec, a_clean = expert.step_action()
        obs, _, terminated, truncated, info = env.step(a_exec)
        executed.append(a_exec)
        clean.append(a_clean)
        term.append(bool(terminated))
        trunc.append(bool(truncated))
        succ.append(bool(info["success"]))
        subgoal.append(u.subgoal_index)
        if record:
            observations.append(_to_numpy(obs))
            states.append(_to_numpy(u.get_state_dict()))
            privileged.append(u.privileged_state())
        if terminated or truncated:
            break
    success = bool(info["success"])
    result = {
        "success": success,
        "steps": len(executed),
        "outcome": u.outcome(),
        "category": u.episode.target(0).spec.category,
    }
    if not record:
        return result
    if not success:
        return None
    gripper_closed = np.array([a[6] < 0 for a in clean])
    boundaries = [int(t) for t in np.flatnonzero(np.diff(gripper_closed.astype(int))) + 1]
    arrays = {
        "obs": _stack(observations),
        "actions": np.stack(executed).astype(np.float32),
        "expert_actions": np.stack(clean).astype(np.float32),
        "terminated": np.array(term),
        "truncated": np.array(trunc),
        "success": np.array(succ),
        "env_states": _stack(states),
        "subgoal_index": np.array(subgoal, dtype=np.int16),
        "gripper_closed": gripper_closed,
        "privileged": {
            "object_poses": np.stack([p["object_poses"] for p in privileged]),
            "receptacle_poses": np.stack([p["receptacle_poses"] for p in privileged]),
        },
    }
    meta = {
        "episode_seed": seed,
        "reset_kwargs": {"seed": seed, "options": {"episode": u.episode.to_dict()}},
        "control_mode": u.control_mode,
        "elapsed_steps": len(executed),
        "success": True,
        "instruction": u.instruction,
        "instruction_type": u.episode.instruction_type,
        "templates": list(u.templates),
        "targets": list(u.episode.targets),
        "target_segmentation_ids": u.target_segmentation_ids(),
        # pretraining labels of the backbone: the robot's links and the table and floor
        "robot_segmentation_ids": {str(k): v for k, v in u.robot_segmentation_ids().items()},
        "surface_segmentation_ids": u.surface_segmentation_ids(),
        "entities": [
            {
                "role": e.role,
                "index": e.index,
                "name": e.spec.name,
                "category": e.spec.category,
                "colour": e.spec.colour,
                "size": e.spec.size,
                "segmentation_id": e.segmentation_id,
                "is_target": e.is_target,
            }
            for e in u.entities()
        ],
        "nominal_camera": {k: v.tolist() for k, v in u.policy_camera_params().items()},
        "subgoal_boundaries": boundaries,
        "noise_std": noise_std,
    }
    return {"arrays": arrays, "meta": meta, **result}


def single_thread_simulation() -> None:
    """One torch and one lavapipe thread per simulation process.

    The per-step tensors of ManiSkill are tiny; with two intra-op threads on two shared cores
    every small op spin-waits, which measured 2.7x slower for a recorded demo step here.
    Parallelism comes from worker processes instead (two gave 1.6-1.9x the throughput of one).
    """
    import torch

    os.environ.setdefault("LP_NUM_THREADS", "1")
    torch.set_num_threads(1)


def make_demo_env(suite: str, settings: DemoSettings, obs_mode: str = IMAGE_MODE):
    import gymnasium as gym

    from progal.envs.tasks import env_id
    from progal.utils.render import keep_render_context, setup_render_env

    setup_render_env()
    single_thread_simulation()
    backend = "none" if obs_mode in ("state", "state_dict") else "cpu"
    keep_render_context(backend)
    return gym.make(
        env_id(suite),
        obs_mode=obs_mode,
        render_backend=backend,
        camera_resolution=settings.resolution,
    )


def write_shard(
    suite: str, shard: int, seeds: list[int], out: Path, settings: DemoSettings, env=None
) -> dict:
    """Record the episodes of one shard and move ``shard_XXXX.{h5,json}`` into place.

    The recording workflow gives every shard an env of its own (``env=None``). This was the
    first fix for episodes that depended on their env's history: when the PhysX scene was kept
    across resets, a worker that kept its env between shards recorded other trajectories for
    the same seeds depending on which shards it had drawn before, which the pool's scheduling
    decides (measured: one shard re-recorded after another shard in the same env differed in
    50 of its arrays, actions included, from the same shard recorded first). Every reset now
    builds a new scene (:class:`progal.envs.tasks.ProGALTableEnv`), so an episode is a function
    of its seed and settings in any env; the env per shard stays, and costs little since the
    render context is kept (:func:`progal.utils.render.keep_render_context`)."""
    import h5py

    from progal.envs.tasks import MAX_EPISODE_STEPS, env_id

    own_env = env is None
    env = env or make_demo_env(suite, settings)
    h5_path, json_path = out / f"shard_{shard:04d}.h5", out / f"shard_{shard:04d}.json"
    episodes, skipped, t0 = [], [], time.perf_counter()
    try:
        with atomic_path(h5_path) as tmp, h5py.File(tmp, "w") as f:
            for seed in seeds:
                ep = run_expert_episode(env, seed, settings, record=True)
                if ep is None:
                    skipped.append(seed)
                    continue
                ep["meta"]["episode_id"] = len(episodes)
                group = f.create_group(f"traj_{len(episodes)}", track_order=True)
                _write_group(group, ep["arrays"], settings.compression)
                episodes.append(ep["meta"])
    finally:
        if own_env:
            env.close()
    record = {
        "env_info": {
            "env_id": env_id(suite),
            "max_episode_steps": MAX_EPISODE_STEPS[suite],
            "env_kwargs": {
                "obs_mode": IMAGE_MODE,
                "render_backend": "cpu",
                "control_mode": "pd_ee_delta_pose",
                "camera_resolution": settings.resolution,
            },
        },
        "source_type": "scripted_expert",
        "source_desc": "progal.envs.expert.ScriptedExpert (privileged state, DART noise)",
        "settings": settings.__dict__,
        "seeds": seeds,
        "skipped_seeds": skipped,
        "episodes": episodes,
    }
    # The wall time goes beside the shard, so that the shard itself is a function of its
    # arguments (same seeds and settings -> the same bytes).
    atomic_write_json(
        out / f"shard_{shard:04d}.timing.json", {"wall_s": round(time.perf_counter() - t0, 2)}
    )
    atomic_write_json(json_path, record)
    return record


def shard_seeds(episodes: int, seed_offset: int, per_shard: int) -> list[list[int]]:
    seeds = list(range(seed_offset, seed_offset + episodes))
    return [seeds[i : i + per_shard] for i in range(0, episodes, per_shard)]


def _shard_job(job: tuple) -> dict:
    """One shard in a worker process, in an env of its own (:func:`write_shard`)."""
    suite, shard, seeds, out, settings = job
    return write_shard(suite, shard, seeds, Path(out), settings)


def collect_demos(
    suite: str,
    episodes: int,
    out_dir: str | Path,
    seed_offset: int = 0,
    settings: DemoSettings | None = None,
    workers: int = 1,
    progress: bool = True,
) -> dict:
    """Write the demos of one suite (module docstring); return the index record."""
    from progal.envs.tasks import env_id

    env_id(suite)  # a clear error for an unknown suite
    if episodes < 1:
        raise ValueError(f"episodes={episodes!r}: at least 1")
    from progal.seeds import block_of, check_scene_seeds

    settings = settings or DemoSettings()
    plan = shard_seeds(episodes, seed_offset, settings.episodes_per_shard)
    # demos come from the demonstration block (the sweep's held-out demos from validation);
    # the evaluation and retired blocks are refused
    check_scene_seeds([s for seeds in plan for s in seeds], block_of(seed_offset))
    out = Path(out_dir) / suite
    out.mkdir(parents=True, exist_ok=True)
    jobs = [
        (suite, k, seeds, str(out), settings)
        for k, seeds in enumerate(plan)
        if not _shard_done(out, k, seeds)
    ]
    from tqdm import tqdm

    bar = tqdm(
        total=len(plan),
        initial=len(plan) - len(jobs),
        desc=f"demos {suite}",
        unit="shard",
        disable=not progress,
    )
    if workers > 1 and len(jobs) > 1:
        import multiprocessing as mp

        with mp.get_context("spawn").Pool(min(workers, len(jobs))) as pool:
            for _ in pool.imap_unordered(_shard_job, jobs):
                bar.update(1)
    else:
        for job in jobs:
            _shard_job(job)
            bar.update(1)
    bar.close()
    return write_index(out, plan, settings)


def _shard_done(out: Path, k: int, seeds: list[int]) -> bool:
    path = out / f"shard_{k:04d}.json"
    if not path.exists() or not (out / f"shard_{k:04d}.h5").exists():
        return False
    return read_json(path).get("seeds") == seeds


def recorded_wall_s(suite_dir: str | Path) -> float:
    """The summed wall time of a suite's shards, from their timing files (seconds)."""
    return sum(read_json(p)["wall_s"] for p in Path(suite_dir).glob("shard_*.timing.json"))


def write_index(out: Path, plan: list[list[int]], settings: DemoSettings) -> dict:
    shards = []
    for k, seeds in enumerate(plan):
        rec = read_json(out / f"shard_{k:04d}.json")
        if rec.get("seeds") != seeds:
            raise ValueError(f"{out}/shard_{k:04d}.json holds other seeds: delete it and rerun")
        shards.append(
            {
                "h5": f"shard_{k:04d}.h5",
                "json": f"shard_{k:04d}.json",
                "episodes": len(rec["episodes"]),
                "skipped_seeds": rec["skipped_seeds"],
                "steps": sum(e["elapsed_steps"] for e in rec["episodes"]),
                "bytes": (out / f"shard_{k:04d}.h5").stat().st_size,
                "sha256": file_digest(out / f"shard_{k:04d}.h5"),
            }
        )
    index = {
        "suite": out.name,
        "settings": settings.__dict__,
        "episodes": sum(s["episodes"] for s in shards),
        "skipped": sum(len(s["skipped_seeds"]) for s in shards),
        "steps": sum(s["steps"] for s in shards),
        "bytes": sum(s["bytes"] for s in shards),
        "shards": shards,
    }
    atomic_write_json(out / "index.json", index)
    return index


#: The committed record of a profile's canonical demos: every suite's index (its shards'
#: sizes and sha256), under ``results/<profile>/data/`` (the demos themselves are never
#: committed). ``progal data-check`` compares a checkout's demos with it.
MANIFEST_NAME = "demos_manifest.json"


def demo_manifest(groups: dict[str, list[Path]]) -> dict:
    """``{group: {suite: index}}`` of finished suite folders (their ``index.json``), e.g. the
    training demos and the sweep's validation demos."""
    return {
        group: {Path(d).name: read_json(Path(d) / "index.json") for d in dirs}
        for group, dirs in groups.items()
    }


def manifest_differences(current: dict, recorded: dict) -> list[str]:
    """What differs between two demo manifests, one line per suite and field (empty when the
    demos are the same bytes): a group or suite only one side has, its settings, its episode
    or step counts, and the shards whose sha256 differ (an index written before shards
    carried a sha256 compares by size)."""
    lines = []
    for group in sorted(set(current) | set(recorded)):
        cur, rec = current.get(group, {}), recorded.get(group, {})
        for suite in sorted(set(cur) | set(rec)):
            name = f"{group}/{suite}"
            if suite not in cur or suite not in rec:
                lines.append(f"{name}: only in the {'recorded' if suite in rec else 'local'} demos")
                continue
            a, b = cur[suite], rec[suite]
            for field in ("settings", "episodes", "steps"):
                if a.get(field) != b.get(field):
                    lines.append(f"{name}: {field} {a.get(field)!r}, recorded {b.get(field)!r}")
            shards = a["shards"] + b["shards"]
            key = "sha256" if all("sha256" in x for x in shards) else "bytes"
            differ = [
                x["h5"]
                for x, y in zip(a["shards"], b["shards"], strict=False)
                if x["h5"] != y["h5"] or x.get(key) != y.get(key)
            ]
            if len(a["shards"]) != len(b["shards"]):
                lines.append(f"{name}: {len(a['shards'])} shards, recorded {len(b['shards'])}")
            if differ:
                lines.append(f"{name}: {len(differ)} shards differ ({key}): {', '.join(differ)}")
    return lines


def iter_demos(suite_dir: str | Path):
    """Yield ``(meta, arrays)`` for every episode of a suite's demos, in index.json order;
    ``arrays`` is the episode's h5 group read into nested dicts of numpy arrays."""
    import h5py

    suite_dir = Path(suite_dir)
    index = read_json(suite_dir / "index.json")
    for shard in index["shards"]:
        meta = read_json(suite_dir / shard["json"])
        h5 = suite_dir / shard["h5"]
        redo = (
            f"delete {h5} and {h5.with_suffix('.json')} and rerun the demos "
            f"(rule record_demos or 'progal demos'; finished shards are kept)"
        )
        size = h5.stat().st_size if h5.exists() else None
        if size is None:
            raise DemoError(f"demo shard {h5} is missing: {redo}")
        if "bytes" in shard and size != shard["bytes"]:  # cut off (or replaced) after indexing
            raise DemoError(
                f"demo shard {h5} has {size} bytes, its index says {shard['bytes']}: it is "
                f"truncated or was replaced; {redo}"
            )
        try:  # h5py's messages do not name the file: ours do
            f = h5py.File(h5, "r")
        except OSError as err:
            raise DemoError(f"demo shard {h5} is unreadable ({err}): {redo}") from err
        with f:
            for ep in meta["episodes"]:  # one episode in memory at a time
                try:
                    arrays = _read_group(f[f"traj_{ep['episode_id']}"])
                except (OSError, KeyError, ValueError) as err:
                    msg = f"demo shard {h5}: episode {ep['episode_id']} is unreadable ({err})"
                    raise DemoError(f"{msg}: {redo}") from err
                yield ep, arrays


def iter_demo_files(paths: list[str | Path]) -> Iterator[tuple[dict[str, Any], Any]]:
    """``(episode meta, h5 group)`` for shard files (``shard_XXXX.h5``, json beside) or suite
    directories (with ``index.json``, :func:`iter_demos`), in the given order."""
    import h5py

    for p in map(Path, paths):
        if p.is_dir():
            yield from iter_demos(p)
            continue
        meta = json.loads(p.with_suffix(".json").read_text())
        with h5py.File(p, "r") as f:
            for ep in meta["episodes"]:
                yield ep, f[f"traj_{ep['episode_id']}"]


def _read_group(group) -> dict[str, Any]:
    return {k: _read_group(v) if hasattr(v, "keys") else v[()] for k, v in group.items()}
