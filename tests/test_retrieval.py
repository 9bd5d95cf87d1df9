"""Entity retrieval (progal.evaluation.retrieval): Base VLA's attention-mass scorer on planted
arrays, the projected footprints against hand-computed covers, and the validation camera."""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from progal.config import ConfigError
from progal.evaluation.retrieval import box_cover, retrieval_rows, scorer_of
from progal.models.configuration import variant_config
from progal.models.modeling import make_policy
from progal.perception.features import ENTITY_FEATURE_DIM, SLICES

W = 128  # image side (px)
GRID = 8
#: A camera at the world origin looking down +z (OpenCV axes), focal length W px, centred.
CAMERA = {
    "intrinsic_cv": np.array([[W, 0, W / 2], [0, W, W / 2], [0, 0, 1.0]]),
    "extrinsic_cv": np.eye(4)[:3],
}


def _entity(col: int, row: int, size: float = 1 / GRID) -> np.ndarray:
    """An entity node whose box projects onto patch (row, col) exactly (at depth 1 m, x = u -
    0.5 with this camera), ``size`` wide in normalised image units."""
    f = np.zeros(ENTITY_FEATURE_DIM)
    f[SLICES["centroid"]] = ((col + 0.5) / GRID - 0.5, (row + 0.5) / GRID - 0.5, 1.0)
    f[SLICES["extent"]] = (size, size, 0.0)
    return f


def test_box_cover_matches_hand_computed_patch_shares() -> None:
    one = box_cover(_entity(2, 5), CAMERA, W, W, GRID)
    assert one.shape == (GRID * GRID,) and one[5 * GRID + 2] == pytest.approx(1.0)
    assert one.sum() == pytest.approx(1.0)
    # a box 1.5 patches wide centred on patch (1, 1): the whole patch, a quarter of each side
    # neighbour, a sixteenth of each corner one
    half = box_cover(_entity(1, 1, 1.5 / GRID), CAMERA, W, W, GRID).reshape(GRID, GRID)
    assert half[1, 1] == pytest.approx(1.0)
    assert half[1, 0] == pytest.approx(0.25) and half[0, 1] == pytest.approx(0.25)
    assert half[0, 0] == pytest.approx(0.0625) and half[3, 3] == 0.0
    assert half.sum() == pytest.approx(1.5**2)
    # clipped at the image edge, and nothing for an entity behind the camera
    edge = box_cover(_entity(0, 0, 2 / GRID), CAMERA, W, W, GRID).reshape(GRID, GRID)
    assert edge[0, 0] == pytest.approx(1.0) and edge[0, 1] == pytest.approx(0.5)
    behind = _entity(3, 3)
    behind[SLICES["centroid"].start + 2] = -1.0
    assert not box_cover(behind, CAMERA, W, W, GRID).any()
    # batched like the arrays: (frames, entities, F) -> (frames, entities, P)
    stack = np.stack([np.stack([_entity(2, 5), behind])] * 3)
    assert box_cover(stack, CAMERA, W, W, GRID).shape == (3, 2, GRID * GRID)


def _planted_arrays(episodes: int = 16, frames: int = 5) -> dict:
    """Validation-like arrays: each episode's target sits on a patch of its own, beside two
    distractors (on patches no target uses), so the attention scorer can be checked exactly."""
    n = episodes * frames
    feats = np.zeros((n, 16, ENTITY_FEATURE_DIM), np.float32)
    mask = torch.zeros(n, 16, dtype=torch.bool)
    for i in range(n):
        ep = i // frames
        feats[i, 0] = _entity(ep % GRID, ep // GRID)  # rows 0-1: the targets
        feats[i, 1] = _entity(i % GRID, 6)
        feats[i, 2] = _entity(i % GRID, 7)
        mask[i, :3] = True
    g = torch.Generator().manual_seed(0)
    return {
        "positive": torch.zeros(n, dtype=torch.long),
        "episode": torch.arange(n) // frames,
        "entity_feats": torch.from_numpy(feats),
        "entity_mask": mask,
        "rgb": torch.zeros(n, W, W, 3, dtype=torch.uint8),
        "tokens": torch.randn(n, GRID * GRID, 81, generator=g).half(),
        "q": torch.randn(n, 9, generator=g),
        "instr_id": torch.zeros(n, dtype=torch.long),
        "actions": torch.zeros(n, 8, 7),
        "instructions": ["pick up the red mug"],
    }


#: Recall@K of a scorer under which every candidate ties: exactly K/N (the planted arrays hold 3
#: entities a frame, so the hard negatives give 1/3).
ALL_TIED = {
    ("marginal", 8, 1): 1 / 8,
    ("marginal", 8, 5): 5 / 8,
    ("marginal", 16, 1): 1 / 16,
    ("marginal", 32, 1): 1 / 32,
    ("hard (in-scene, N=3)", 3, 1): 1 / 3,
}


def _base_vla(attention):
    """An untrained pixel Base VLA whose patch attention is ``attention(batch)``: every other
    part of the retrieval path (frame choice, inputs, footprints, marginal draws, Recall@K) is
    real."""
    policy = make_policy(variant_config("base_vla_pixels"))
    policy.patch_attention = attention
    return policy


def test_attention_retrieval_is_exact_on_planted_attention() -> None:
    arrays = _planted_arrays()
    cover = torch.from_numpy(box_cover(arrays["entity_feats"].numpy(), CAMERA, W, W, GRID))
    own = {"i": 0}

    def on_target(batch):  # all of the mass on the query frame's own target
        start = own["i"]
        own["i"] += len(batch["tokens"])
        return cover[torch.arange(start, start + len(batch["tokens"])), 0].float()

    rows = retrieval_rows(_base_vla(on_target), arrays, frames=1000, camera=CAMERA)
    assert {r["queries"] for r in rows} == {80}
    assert all(r["recall"] == 1.0 for r in rows), rows
    assert [r["negatives"] for r in rows][-1] == "hard (in-scene, N=3)"

    def uniform(batch):  # every footprint is one patch: every candidate ties
        return torch.full((len(batch["tokens"]), GRID * GRID), 0.5 / GRID**2)

    rows = retrieval_rows(_base_vla(uniform), arrays, frames=1000, camera=CAMERA)
    got = {(r["negatives"], r["n"], r["k"]): r["recall"] for r in rows}
    assert got == pytest.approx(ALL_TIED)


def test_attention_retrieval_with_the_real_network_is_deterministic() -> None:
    arrays = _planted_arrays()
    torch.manual_seed(0)
    policy = make_policy(variant_config("base_vla_pixels"))
    rows = retrieval_rows(policy, arrays, frames=40, camera=CAMERA)
    assert rows == retrieval_rows(policy, arrays, frames=40, camera=CAMERA)
    assert {r["queries"] for r in rows if r["negatives"] == "marginal"} == {40}
    with pytest.raises(ConfigError, match="nominal camera"):
        retrieval_rows(policy, arrays, frames=40)


@pytest.mark.parametrize("name", ["base_vla", "base_oft"])
def test_entity_token_retrieval_ties_exactly_and_is_deterministic(name: str) -> None:
    """The object-token baselines score each candidate by the instruction's attention on its
    token, a candidate of another frame swapped into e+'s slot of the query frame: with every
    entity given the same mass, every candidate ties and Recall@K is exactly K/N; with the real
    network the rows are the same on a second call."""
    arrays = _planted_arrays()
    torch.manual_seed(0)
    policy = make_policy(variant_config(name))
    assert scorer_of(policy) == "entity attention"
    rows = retrieval_rows(policy, arrays, frames=40)
    assert rows == retrieval_rows(policy, arrays, frames=40)
    assert {r["queries"] for r in rows if r["negatives"] == "marginal"} == {40}
    policy.text_entity_attention = lambda b: b["entity_mask"].double() * 0.25
    got = {(r["negatives"], r["n"], r["k"]): r["recall"] for r in retrieval_rows(policy, arrays)}
    assert got == pytest.approx(ALL_TIED)


def test_a_policy_with_nothing_to_score_entities_is_refused() -> None:
    assert scorer_of(make_policy(variant_config("base_vla_pixels"))) == "attention mass"
    assert scorer_of(make_policy(variant_config("base_vla"))) == "entity attention"
    assert scorer_of(make_policy(variant_config("progal"))) == "SACA logits"
    for name in ("base_oft_pixels", "cond_L"):
        with pytest.raises(ConfigError, match="no SACA"):
            scorer_of(make_policy(variant_config(name)))


def test_validation_camera_is_the_one_camera_of_the_demo_records(tmp_path) -> None:
    from progal.training.sweep import validation_camera

    profile = SimpleNamespace(results_dir=tmp_path, name="t")
    root = tmp_path / "sweep" / "validation_demos"
    with pytest.raises(ConfigError, match="0 nominal cameras"):
        validation_camera(profile)
    cam = {k: v.tolist() for k, v in CAMERA.items()}

    def shard(suite: str, k: int, camera: dict) -> None:  # a record, its index and timing
        folder = root / suite
        folder.mkdir(parents=True, exist_ok=True)
        name = f"shard_{k:04d}.json"
        (folder / name).write_text(json.dumps({"episodes": [{"nominal_camera": camera}] * 2}))
        (folder / f"shard_{k:04d}.timing.json").write_text(json.dumps({"wall_s": 1.0}))
        index = folder / "index.json"
        shards = json.loads(index.read_text())["shards"] if index.exists() else []
        index.write_text(json.dumps({"shards": [*shards, {"json": name}]}))

    for suite in ("spatial", "goal"):
        shard(suite, 0, cam)
    got = validation_camera(profile)
    assert all(np.array_equal(got[k], CAMERA[k]) for k in CAMERA)
    shard("goal", 1, {**cam, "intrinsic_cv": (2 * CAMERA["intrinsic_cv"]).tolist()})
    with pytest.raises(ConfigError, match="2 nominal cameras"):
        validation_camera(profile)
