"""Recompute only the ``tokens`` column of a profile's cached arrays after the token
definition changed (``CACHE_FORMAT``), instead of rebuilding them whole.

A fresh build (``progal train`` / the workflow's ``build_arrays`` rule) makes the same tokens:
:func:`progal.perception.backbone.frame_tokens` of every stored demo frame, in demo order.
Every other column (E_t from the detector, q_t, actions, ...) does not depend on the token
definition, so rebuilding them (27 min on the 2-core CPU for the default profile) would only
reproduce them. The training arrays get the current cache key, so ``training_arrays`` accepts
them; the validation arrays carry no key. Written atomically; the old file stays until then.

Usage: python scripts/refresh_tokens.py [--profile default]
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import torch

from progal.config import load_profile, repo_relative
from progal.envs.episode import SUITE_NAMES
from progal.perception.alignment import iter_demo_files
from progal.perception.backbone import frame_tokens, load_backbone
from progal.training.data import _key, arrays_path, backbone_path, demo_dirs
from progal.training.runs import CHUNK
from progal.training.sweep import validation_arrays_path
from progal.utils.io import atomic_save


def tokens_of(dirs: list, net) -> torch.Tensor:
    out = []
    for _meta, traj in iter_demo_files(dirs):
        n = len(np.asarray(traj["expert_actions"]))
        cam = traj["obs"]["sensor_data"]["base_camera"]
        rgb = np.asarray(cam["rgb"], np.uint8)[:n]
        depth = np.asarray(cam["depth"])[:n, ..., 0]
        out.append(frame_tokens(net, rgb, depth))
    return torch.cat(out)


def refresh(path, dirs, net, key: str | None) -> None:
    arrays = torch.load(path, weights_only=False)
    tokens = tokens_of(dirs, net)
    if len(tokens) != len(arrays["q"]):
        raise SystemExit(f"{path}: {len(tokens)} demo frames but {len(arrays['q'])} rows")
    old = tuple(arrays["tokens"].shape)
    arrays["tokens"] = tokens
    if key is not None:
        source = json.loads(arrays["source"])
        arrays["source"] = json.dumps({**source, "key": key})
    atomic_save(path, lambda p: torch.save(arrays, p))
    print(f"{repo_relative(path)}: tokens {old} -> {tuple(tokens.shape)}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--profile", default="default")
    profile = load_profile(ap.parse_args().profile)
    torch.set_num_threads(1)
    backbone = backbone_path(profile)
    net = load_backbone(backbone)
    dirs = demo_dirs(profile)
    refresh(arrays_path(profile, "learned"), dirs, net, _key(dirs, CHUNK, "learned", backbone))
    vroot = profile.results_dir / "sweep" / "validation_demos"
    vdirs = [vroot / s for s in SUITE_NAMES]
    refresh(validation_arrays_path(profile), vdirs, net, None)


if __name__ == "__main__":
    main()
