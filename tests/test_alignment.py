"""Alignment pairs on real expert demos (paper section 3) and the training arrays built from them.

The demos are recorded here with helper A's writer (``progal.envs.demos.write_shard``), one
spatial and one long episode, so the test reads the real .h5 + .json format.
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch

from progal.envs.demos import DemoSettings, write_shard
from progal.envs.tasks import MAX_EPISODE_STEPS, env_id
from progal.models.configuration import ProgalConfig
from progal.models.modeling import ProgalPolicy
from progal.perception.alignment import (
    active_subgoal,
    alignment_accuracy,
    alignment_pairs,
    gripper_events,
    iter_demo_files,
    pair_correct,
    track_demo,
)
from progal.perception.dataset import build_training_arrays
from progal.perception.features import ENTITY_FEATURE_DIM

#: Fixtures that build SAPIEN scenes: the tests using them are marked render (conftest).
RENDER_FIXTURES = ("demo_files",)


@pytest.fixture(scope="module")
def demo_files(tmp_path_factory) -> list[Path]:
    out = tmp_path_factory.mktemp("demos")
    paths = []
    settings = DemoSettings(noise_fraction=1.0)  # DART noise: executed != clean actions
    for suite in ("spatial", "long"):
        env = gym.make(
            env_id(suite),
            obs_mode="rgb+depth+segmentation",
            render_backend="cpu",
            max_episode_steps=MAX_EPISODE_STEPS[suite],
        )
        (out / suite).mkdir()
        rec = write_shard(suite, 0, [0], out / suite, settings, env=env)
        env.close()
        assert len(rec["episodes"]) == 1, rec["skipped_seeds"]
        paths.append(out / suite / "shard_0000.h5")
    return paths


def test_gripper_events_and_active_subgoal() -> None:
    a = np.zeros((8, 7))
    a[:, 6] = [1, 1, -1, -1, -1, 1, 1, 1]
    assert gripper_events(a) == [2, 5]
    assert [active_subgoal(t, [2, 5]) for t in range(8)] == [0, 0, 0, 1, 1, 1, 2, 2]


def test_alignment_pairs_equal_the_true_targets(demo_files) -> None:
    for meta, traj in iter_demo_files(demo_files):
        states = track_demo(meta, traj)
        pairs = alignment_pairs(meta, traj, states)
        assert len(pairs) == len(meta["templates"])
        assert [p.template for p in pairs] == meta["templates"]
        assert all(pair_correct(meta, traj, states, pairs)), meta["templates"]
    r = alignment_accuracy(demo_files)
    assert r["accuracy"] == 1.0 and r["pairs"] == 6


def test_training_arrays_shapes_determinism_and_a_policy_step(demo_files) -> None:
    cfg = ProgalConfig()
    a = build_training_arrays(demo_files, chunk=cfg.chunk, detector="oracle")
    b = build_training_arrays(demo_files, chunk=cfg.chunk, detector="oracle")
    n = len(a["q"])
    assert a["entity_feats"].shape == (n, 16, ENTITY_FEATURE_DIM)
    assert a["entity_mask"].shape == (n, 16) and a["entity_mask"].any(1).all()
    assert a["q"].shape == (n, cfg.q_dim) and a["actions"].shape == (n, cfg.chunk, 7)
    assert a["template_tokens"].shape == (n, 8) and a["instruction_emb"].shape == (n, 384)
    for k in a:
        assert torch.equal(a[k], b[k]), k
    pos = a["positive"]
    assert (pos >= 0).float().mean() > 0.8
    valid = pos >= 0
    assert a["entity_mask"][valid, pos[valid]].all()
    # the chunk of step t starts with the clean expert action of step t
    for _meta, traj in iter_demo_files(demo_files[:1]):
        clean = torch.from_numpy(np.asarray(traj["expert_actions"]))
        first = a["episode"] == 0
        assert torch.equal(a["actions"][first][:, 0], clean)
        assert torch.equal(a["actions"][first][-1, 1:, :6], torch.zeros(cfg.chunk - 1, 6))
    policy = ProgalPolicy(cfg)
    batch = {k: v[:32] for k, v in a.items() if k not in ("episode", "step")}
    loss, logs = policy(batch)
    assert torch.isfinite(loss) and logs["l_gac"] > 0
