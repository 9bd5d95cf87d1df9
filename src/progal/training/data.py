"""Where a profile's demonstrations live, and their training arrays cached once per profile.

Every variant of a profile trains on the same arrays, built once from the same demos by
:func:`progal.perception.dataset.build_training_arrays` (the GSM run over every stored frame,
plus the frames and instruction ids the image baselines read), so no model sees other data.
There is one cache per detector (``learned``, the default, or the ``oracle`` control), keyed by
the demos' index files, the chunk length and, for the learned detector, the pretrained
backbone's bytes; a stale or corrupt cache is rebuilt, never silently reused.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import torch

from progal.builds import data_key_of, one_build  # noqa: F401  (re-exported: older callers)
from progal.config import ConfigError, Profile, repo_relative
from progal.envs.episode import SUITE_NAMES
from progal.models.configuration import VariantConfig
from progal.utils.io import atomic_save, file_digest

# 4: tokens with the sub-cell centre channels; 3: one cache per detector;
# 2: chunks cut at sub-goal ends, positive_uv
CACHE_FORMAT = 4


def demo_root(profile: Profile) -> Path:
    """Where the workflow's ``record_demos`` rule writes (one folder per suite)."""
    return profile.results_dir / "demos"


def demo_dirs(profile: Profile, suites: tuple[str, ...] = SUITE_NAMES) -> list[Path]:
    """The suite directories with a finished demo index; a clear error when there are none."""
    root = demo_root(profile)
    dirs = [root / s for s in suites if (root / s / "index.json").exists()]
    missing = [s for s in suites if not (root / s / "index.json").exists()]
    if missing:
        raise ConfigError(
            f"no finished demonstrations for suite(s) {', '.join(missing)} under {root}: run "
            f"'./reproduce.sh --profile {profile.name}' (rule record_demos) or 'progal demos'"
        )
    return dirs


def demo_count(profile: Profile) -> int:
    """How many demonstrations the profile's training arrays are built from (every suite)."""
    return sum(json.loads((d / "index.json").read_text())["episodes"] for d in demo_dirs(profile))


def manifest_path(profile: Profile) -> Path:
    """The committed record of the profile's demos (:data:`progal.envs.demos.MANIFEST_NAME`)."""
    from progal.envs.demos import MANIFEST_NAME

    return profile.results_dir / "data" / MANIFEST_NAME


def demo_groups(profile: Profile) -> dict[str, list[Path]]:
    """The profile's recorded demo folders by group: ``train`` (the training demos, all four
    suites) and ``validation`` (the sweep's validation demos, the suites recorded so far)."""
    root = profile.results_dir / "sweep" / "validation_demos"
    validation = [root / s for s in SUITE_NAMES if (root / s / "index.json").exists()]
    return {"train": demo_dirs(profile), **({"validation": validation} if validation else {})}


def demos_match_manifest(profile: Profile, dirs: list[Path]) -> bool | None:
    """Whether the training demos in ``dirs`` are the profile's recorded ones (None: none
    recorded);
    a warning on stderr when they are not, since results trained on them will not match the
    committed ones."""
    import sys

    from progal.envs.demos import demo_manifest, manifest_differences
    from progal.utils.io import read_json

    path = manifest_path(profile)
    if not path.exists():
        return None
    differences = manifest_differences(
        demo_manifest({"train": dirs}), {"train": read_json(path)["train"]}
    )
    if differences:
        print(
            f"[progal] warning: these demos are not the ones {repo_relative(path)} records "
            f"({len(differences)} differences; `progal data-check --profile {profile.name}` "
            "lists them): what trains on them will not match the committed results",
            file=sys.stderr,
        )
    return not differences


def backbone_path(profile: Profile) -> Path:
    """Where the workflow's ``pretrain_backbone`` rule writes the profile's backbone."""
    return profile.results_dir / "checkpoints" / "backbone" / "backbone.pt"


def _key(dirs: list[Path], chunk: int, detector: str, backbone: Path | None) -> str:
    h = hashlib.sha256(f"{CACHE_FORMAT}:{chunk}:{detector}".encode())
    for d in dirs:
        h.update((d / "index.json").read_bytes())
    if backbone is not None:
        h.update(file_digest(backbone).encode())
    return h.hexdigest()[:16]


def arrays_path(profile: Profile, detector: str = "learned") -> Path:
    return profile.results_dir / "cache" / f"train_arrays_{detector}.pt"


def training_arrays(
    profile: Profile, chunk: int, detector: str = "learned", progress: bool = True
) -> dict[str, Any]:
    """The profile's training arrays (with images) with E_t from ``detector``, from the cache
    or built and cached. The learned detector needs the profile's pretrained backbone."""
    from progal.models.checkpoint import CheckpointError
    from progal.perception.dataset import build_training_arrays

    dirs = demo_dirs(profile)
    backbone = backbone_path(profile) if detector == "learned" else None
    if backbone is not None and not backbone.exists():
        raise CheckpointError(
            f"no pretrained backbone at {repo_relative(backbone)}: run `progal pretrain-backbone "
            f"--profile {profile.name}` (the workflow's pretrain_backbone rule) first"
        )
    key = _key(dirs, chunk, detector, backbone)
    path = arrays_path(profile, detector)
    if path.exists():
        try:
            arrays = torch.load(path, weights_only=False)
            if json.loads(arrays["source"])["key"] == key:
                return arrays
            print(f"[progal] {path} was built from other demos: rebuilding it")
        except Exception as err:  # a cut-off file from an interrupted run: rebuild it
            print(f"[progal] rebuilding unreadable cache {path} ({type(err).__name__})")
    canonical = demos_match_manifest(profile, dirs)
    if progress:
        print(f"[progal] building training arrays from {len(dirs)} suites (GSM on every frame)")
    arrays = build_training_arrays(
        dirs, chunk=chunk, with_images=True, detector=detector, backbone=backbone
    )
    arrays["source"] = json.dumps(
        {
            "demos": [repo_relative(d) for d in dirs],
            "chunk": chunk,
            "key": key,
            "recorded_demos": canonical,
            "detector": detector,
            "backbone": None
            if backbone is None
            else {"path": repo_relative(backbone), "sha256": file_digest(backbone)},
        }
    )
    atomic_save(path, lambda p: torch.save(arrays, p))
    return arrays


def phase_index(arrays: dict[str, Any]) -> torch.Tensor:
    """(B,) the active sub-goal's index within its episode, from the arrays' own columns.

    The arrays store each frame's active template, in (episode, step) order; consecutive
    sub-goals always differ (grasp, then place_on), so the index is the number of template
    changes since the episode's first frame: the count of gripper events a scheduler makes
    online (``no_slow_phase`` reads it, clipped, as its phase).
    """
    ep, tokens = arrays["episode"], arrays["template_tokens"]
    if len(ep) > 1 and not bool((ep[1:] >= ep[:-1]).all()):
        raise ConfigError("the training arrays are not in episode order: rebuild them")
    change = torch.zeros(len(ep), dtype=torch.long)
    if len(ep) > 1:
        same_episode = ep[1:] == ep[:-1]
        differs = (tokens[1:] != tokens[:-1]).any(-1)
        change[1:] = (same_episode & differs).long()
    total = change.cumsum(0)
    first = torch.ones(len(ep), dtype=torch.bool)
    first[1:] = ep[1:] != ep[:-1]
    # the count at each episode's first frame, carried forward (counts never decrease)
    start = torch.cummax(torch.where(first, total, -1), 0).values
    return total - start


def action_valid(arrays: dict[str, Any]) -> torch.Tensor:
    """(B,) long: how many of each row's chunk steps lie inside its active sub-goal, the rest
    being the hold padding :func:`progal.perception.dataset.subgoal_chunk` appends (a
    monolithic baseline's loss skips them: ``MonolithicConfig.mask_padding``).

    From the arrays' own columns: rows are frames in (episode, step) order, a sub-goal is a
    run of rows of one episode and one phase (:func:`phase_index`), and a chunk starting at row
    t keeps min(K, rows left in the run)."""
    ep, chunk = arrays["episode"], arrays["actions"].shape[1]
    # arrays without templates (hand-made ones) hold one sub-goal an episode
    key = ep * 1024 + (phase_index(arrays) if "template_tokens" in arrays else 0)
    n = len(key)
    if n == 0:
        return torch.zeros(0, dtype=torch.long)
    last = torch.ones(n, dtype=torch.bool)  # the last row of each run
    last[:-1] = key[1:] != key[:-1]
    idx = torch.arange(n)
    # the index of each row's run end: the first run end at or after it
    ends = torch.where(last, idx, torch.full_like(idx, n))
    run_end = ends.flip(0).cummin(0).values.flip(0)
    return (run_end - idx + 1).clamp(max=chunk)


def episode_subset(arrays: dict[str, Any], fraction: float, seed: int = 0) -> dict[str, Any]:
    """The rows of a seeded ``fraction`` of the demo episodes (the data axis of a learning
    curve: success against demos). The kept episodes are a prefix of one seeded permutation
    of all episodes, so a smaller fraction's demos are a subset of a larger one's (the curve
    adds data, it does not redraw it); whole episodes are kept or dropped, never single
    frames. ``fraction`` 1 returns ``arrays`` itself."""
    if not 0 < fraction <= 1:
        raise ConfigError(f"demos fraction {fraction}: choose a value in (0, 1]")
    if fraction == 1:
        return arrays
    episodes = torch.unique(arrays["episode"])
    order = episodes[torch.randperm(len(episodes), generator=torch.Generator().manual_seed(seed))]
    kept = order[: max(1, round(fraction * len(episodes)))]
    rows = torch.isin(arrays["episode"], kept)
    n = len(rows)
    out = {
        k: (v[rows] if isinstance(v, torch.Tensor) and len(v) == n else v)
        for k, v in arrays.items()
    }
    out["source"] = json.dumps(
        {
            **json.loads(arrays["source"]),
            "demos_fraction": fraction,
            "demos_kept": len(kept),
            "subset_seed": seed,
        }
    )
    return out


def policy_inputs(arrays: dict[str, Any], cfg: VariantConfig) -> dict[str, torch.Tensor]:
    """The tensors variant ``cfg`` trains on (all rows; the trainer batches them): the
    config's ``input_keys`` (``no_gsm`` reads frames, not E_t), named as its network reads
    them (``input_renames``: the image baselines' q_t is ``proprio``)."""
    keys = cfg.input_keys
    if "phase" in keys and "phase" not in arrays:
        arrays = {**arrays, "phase": phase_index(arrays)}
    if "action_valid" in keys and "action_valid" not in arrays:
        arrays = {**arrays, "action_valid": action_valid(arrays)}
    missing = [k for k in keys if k not in arrays]
    if missing:
        raise ConfigError(
            f"the training arrays lack {missing} (built by older code, or without the "
            f"pretrained backbone): delete the cache file and rerun 'progal arrays' to rebuild it"
        )
    data = {k: arrays[k] for k in keys}
    if "entity_mask" in data:  # a frame in which the GSM perceived nothing teaches nothing
        seen = data["entity_mask"].any(-1)
        if not bool(seen.all()):
            data = {k: v[seen] for k, v in data.items()}
    if "rgb" in data:  # resized once here, as the agents resize every test frame
        from progal.models.vision import resize_frames

        data["rgb"] = resize_frames(data["rgb"], cfg.image_size)
    for key, name in cfg.input_renames.items():
        data[name] = data.pop(key)
    return data
