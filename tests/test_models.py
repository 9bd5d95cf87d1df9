"""Contracts of SACA, pi_fast, the GAC loss and checkpoints, over every registered variant."""

from __future__ import annotations

import math

import pytest
import torch

from progal.envs.vocabulary import parse_template
from progal.models.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from progal.models.configuration import VARIANTS, MonolithicConfig, ProgalConfig, variant_config
from progal.models.modeling import attention_entropy, gac_loss, make_policy, template_tokens
from progal.perception.backbone import ORACLE_DIM, TOKEN_GRID
from progal.perception.features import ENTITY_FEATURE_DIM


def _batch(cfg, b: int = 3, n: int = 5, seed: int = 0) -> dict[str, torch.Tensor]:
    """A small batch with the keys the variant's policy reads."""
    g = torch.Generator().manual_seed(seed)
    size = cfg.image_size
    images = {
        "rgb": torch.randint(0, 256, (b, size, size, 3), generator=g, dtype=torch.uint8),
        "tokens": torch.randn(b, TOKEN_GRID**2, cfg.token_dim, generator=g).half(),
        "oracle_maps": torch.rand(b, TOKEN_GRID**2, ORACLE_DIM, generator=g).half(),
    }
    mask = torch.ones(b, n, dtype=torch.bool)
    mask[0, 3:] = False  # padding
    if isinstance(cfg, MonolithicConfig):
        return images | {
            "entity_feats": torch.randn(b, n, ENTITY_FEATURE_DIM, generator=g),
            "entity_mask": mask,
            "proprio": torch.randn(b, cfg.proprio_dim, generator=g),
            "instr_id": torch.tensor([0, 1, 0][:b]),
            "actions": torch.rand(b, cfg.chunk, 7, generator=g) * 2 - 1,
            "action_valid": torch.tensor([cfg.chunk, 1, max(1, cfg.chunk - 1)][:b]),
        }
    templates = ["grasp_red_mug", "place_on_blue_plate", "grasp_block_left_of_green_mug"]
    return {
        "template_tokens": torch.stack([template_tokens(parse_template(t)) for t in templates[:b]]),
        "instruction_emb": torch.randn(b, cfg.instruction_dim, generator=g),
        "entity_feats": torch.randn(b, n, ENTITY_FEATURE_DIM, generator=g),
        "entity_mask": mask,
        "q": torch.randn(b, cfg.q_dim, generator=g),
        "actions": torch.rand(b, cfg.chunk, cfg.action_dim, generator=g) * 2 - 1,
        "positive": torch.tensor([1, -1, 4][:b]),
        "phase": torch.tensor([0, 1, 2][:b]),
        # no_gsm reads the frame's tokens, and its GAC positive is the patch holding e+
        **images,
        "positive_uv": torch.tensor([[0.3, 0.6], [-1.0, -1.0], [0.9, 0.1]][:b]),
    }


def _make(name: str) -> torch.nn.Module:
    policy = make_policy(variant_config(name))
    if hasattr(policy, "set_instructions"):
        policy.set_instructions(["pick up the red mug", "put the block on the blue plate"])
    return policy


def _outputs(policy: torch.nn.Module, batch: dict[str, torch.Tensor]) -> torch.Tensor:
    """The action prediction for a batch, whatever the policy class."""
    if isinstance(policy.config, ProgalConfig):
        return policy.model(batch)[0]
    return policy.logits(batch) if hasattr(policy, "logits") else policy.predict(batch)


@pytest.mark.parametrize("name", sorted(VARIANTS))
def test_forward_shapes_and_backward(name: str) -> None:
    torch.manual_seed(0)
    cfg = variant_config(name)
    policy = _make(name)
    loss, info = policy(_batch(cfg))
    loss.backward()
    assert math.isfinite(float(loss.detach()))
    assert all(p.grad is not None for p in policy.parameters() if p.requires_grad)
    if isinstance(cfg, ProgalConfig):
        assert set(info) >= {"l_action", "l_gac"} | ({"entropy"} if cfg.has_saca else set())
        expected = info["l_action"] + cfg.gac_weight * info["l_gac"]
        expected += info.get("l_ref_gate", 0.0)  # the planner-free variants' hop gate
        assert info["loss"] == pytest.approx(expected, rel=1e-5)
    labels = ("actions", "positive", "positive_uv")
    obs = {k: v[0] for k, v in _batch(cfg).items() if k not in labels}
    out = policy.select_action(obs)
    assert out["action_chunk"].shape == (cfg.chunk, 7)
    assert out["action_chunk"].abs().max() <= 1.0


PROGAL_VARIANTS = [n for n in sorted(VARIANTS) if isinstance(VARIANTS[n](), ProgalConfig)]


@pytest.mark.parametrize(
    "name",
    [n for n in PROGAL_VARIANTS if VARIANTS[n]().has_saca and not VARIANTS[n]().fast_gets_language],
)
def test_pi_fast_cannot_see_language(name: str) -> None:
    """Change L (and s_t) while holding g_t, q_t fixed: pi_fast's action is identical."""
    torch.manual_seed(0)
    cfg = variant_config(name)
    policy = make_policy(cfg).eval()
    b = _batch(cfg)
    inputs, out, _ = policy.model.fast_inputs(b)
    fast = policy.model.pi_fast
    a1 = fast(**inputs)
    b2 = dict(b, instruction_emb=torch.randn_like(b["instruction_emb"]))
    b2["template_tokens"] = b["template_tokens"].flip(0)
    inputs2, out2, _ = policy.model.fast_inputs(b2)
    assert torch.equal(fast(**dict(inputs2, g=out.g)), a1)  # same g_t, q_t -> same action
    assert not torch.allclose(out2.g, out.g)  # the instruction reaches g_t, only through SACA
    with pytest.raises(ValueError):
        fast(out.g, b["q"], language=b["instruction_emb"])
    import inspect

    assert list(inspect.signature(fast.forward).parameters) == ["g", "q", "obs", "language"]


def test_lang_to_fast_does_see_language() -> None:
    torch.manual_seed(0)
    cfg = variant_config("lang_to_fast")
    policy = make_policy(cfg).eval()
    b = _batch(cfg)
    _, out, _ = policy.model(b)
    fast = policy.model.pi_fast
    a1 = fast(out.g, b["q"], language=b["instruction_emb"])
    a2 = fast(out.g, b["q"], language=torch.randn_like(b["instruction_emb"]))
    assert not torch.allclose(a1, a2)


def test_gac_equals_hand_computed_infonce() -> None:
    q = torch.tensor([[1.0, 0.0]])
    keys = torch.tensor([[[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0]]])
    mask = torch.ones(1, 3, dtype=torch.bool)
    tau = 0.5  # the paper's 0.07 makes this case's loss ~1e-6, below float32 resolution
    sims = torch.tensor([1.0, 0.0, -1.0]) / tau
    expected = -(sims[0] - torch.logsumexp(sims, 0))
    got = gac_loss(q, keys, mask, torch.tensor([0]), tau, marginal_negatives=False)
    assert got.item() == pytest.approx(expected.item(), rel=1e-6)
    # masking drops an entity from the denominator
    mask[0, 2] = False
    expected2 = -(sims[0] - torch.logsumexp(sims[:2], 0))
    got2 = gac_loss(q, keys, mask, torch.tensor([0]), tau, marginal_negatives=False)
    assert got2.item() == pytest.approx(expected2.item(), rel=1e-6)


def test_gac_marginal_negatives_add_other_scenes() -> None:
    q = torch.tensor([[1.0, 0.0], [0.0, 1.0]])
    keys = torch.tensor([[[1.0, 0.0], [0.0, 1.0]], [[0.0, 1.0], [1.0, 1.0]]])
    mask = torch.ones(2, 2, dtype=torch.bool)
    tau = 0.5
    all_k = torch.nn.functional.normalize(keys.reshape(4, 2), dim=-1)
    s = q @ all_k.T / tau
    expected = torch.stack([-(s[0, 0] - s[0].logsumexp(0)), -(s[1, 2] - s[1].logsumexp(0))]).mean()
    got = gac_loss(q, keys, mask, torch.tensor([0, 0]), tau, marginal_negatives=True)
    assert got.item() == pytest.approx(expected.item(), rel=1e-6)


def test_attention_entropy_bounds() -> None:
    torch.manual_seed(0)
    for n in (1, 2, 5, 16):
        a = torch.randn(100, n).softmax(-1)
        h = attention_entropy(a)
        assert (h >= -1e-6).all() and (h <= math.log(n) + 1e-6).all()
    assert attention_entropy(torch.tensor([0.0, 1.0, 0.0])).item() == 0.0
    assert attention_entropy(torch.full((4,), 0.25)).item() == pytest.approx(math.log(4))


def test_saca_padding_gets_no_attention() -> None:
    cfg = variant_config("progal")
    policy = make_policy(cfg)
    b = _batch(cfg)
    _, out, _ = policy.model(b)
    assert torch.all(out.attention[0, 3:] == 0)
    assert torch.allclose(out.attention.sum(-1), torch.ones(3))
    assert (out.entropy[0] <= math.log(3) + 1e-6).item()


@pytest.mark.parametrize("name", sorted(VARIANTS))
def test_checkpoint_round_trip(name: str, tmp_path) -> None:
    torch.manual_seed(1)
    cfg = variant_config(name)
    policy = _make(name).eval()
    b = _batch(cfg)
    path = save_checkpoint(tmp_path / "ckpt.pt", policy, step=4)
    loaded, meta = load_checkpoint(path)
    assert meta["config"] == cfg.to_dict() and meta["step"] == 4 and "commit" in meta["git"]
    if hasattr(loaded, "set_instructions"):
        loaded.set_instructions(["pick up the red mug", "put the block on the blue plate"])
    with torch.no_grad():
        assert torch.equal(_outputs(policy, b), _outputs(loaded, b))


def test_checkpoint_errors(tmp_path) -> None:
    with pytest.raises(CheckpointError, match="does not exist: retrain"):
        load_checkpoint(tmp_path / "missing.pt")
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match="corrupt"):
        load_checkpoint(bad)
    policy = make_policy(variant_config("progal"))
    path = save_checkpoint(tmp_path / "ok.pt", policy)
    path.write_bytes(path.read_bytes()[:200])  # truncated
    with pytest.raises(CheckpointError, match="corrupt"):
        load_checkpoint(path)


def test_config_errors_quote_the_value() -> None:
    from progal.config import ConfigError

    with pytest.raises(ConfigError, match="-1"):
        variant_config("progal", d=-1)
    with pytest.raises(ConfigError, match="'words'"):
        variant_config("progal", query_from="words")
    with pytest.raises(ConfigError, match="unknown variant"):
        variant_config("nope")


def _keys_after_moving(batch: dict[str, torch.Tensor], row: int, entity: int) -> torch.Tensor:
    """SACA keys of the full model before and after shifting one entity's centroid."""
    from progal.perception.features import SLICES

    torch.manual_seed(0)
    model = make_policy(variant_config("progal")).model
    before = model.ground(batch)[0][row]
    moved = {k: v.clone() for k, v in batch.items()}
    moved["entity_feats"][row, entity, SLICES["centroid"]] += 0.1
    after = model.ground(moved)[0][row]
    return (after - before).abs().sum(-1)  # per-entity key change


def test_reference_hop_keys_see_the_reference_only_for_relational_templates() -> None:
    """Row 2 is ``grasp_block_left_of_green_mug``: moving an entity (a candidate reference)
    changes the other entities' keys through c_ref. Row 0 (``grasp_red_mug``) has no
    reference: only the moved entity's own key may change."""
    batch = _batch(variant_config("progal"))
    relational = _keys_after_moving(batch, row=2, entity=1)
    assert (relational[[0, 2, 3, 4]] > 0).all()
    plain = _keys_after_moving(batch, row=0, entity=1)
    assert plain[1] > 0 and torch.all(plain[[0, 2]] == 0)  # entities 3, 4 are padding here


def test_reference_hop_is_off_where_saca_does_not_read_entities() -> None:
    assert variant_config("progal").uses_reference_hop
    for name in ("no_gsm", "cond_L", "cond_s"):
        cfg = variant_config(name)
        assert not cfg.uses_reference_hop
        assert not hasattr(make_policy(cfg).model, "reference")


def test_resize_frames_is_the_rounded_area_mean_in_any_block_size() -> None:
    """Training arrays and test frames go through the same resize (vision.resize_frames)."""
    from progal.models.vision import resize_frames

    x = torch.randint(0, 256, (3, 128, 128, 3), dtype=torch.uint8)
    y = resize_frames(x, 64)
    manual = x.view(3, 64, 2, 64, 2, 3).float().mean((2, 4)).round().to(torch.uint8)
    assert y.dtype == torch.uint8 and torch.equal(y, manual)
    assert torch.equal(resize_frames(x, 64, block=1), y)
    assert resize_frames(x, 128) is x


def test_spatial_softmax_finds_a_hot_pixel() -> None:
    """The keypoint layer returns a channel's peak in [-1, 1] image coordinates (x, then y)."""
    from progal.models.vision import SpatialSoftmax

    fmap = torch.zeros(1, 2, 9, 9)
    fmap[0, 0, 0, 8] = 60.0  # top right
    fmap[0, 1, 4, 4] = 60.0  # centre
    kx, ky = SpatialSoftmax()(fmap).view(2, 2)
    assert torch.allclose(kx, torch.tensor([1.0, 0.0]), atol=1e-3)
    assert torch.allclose(ky, torch.tensor([-1.0, 0.0]), atol=1e-3)


@pytest.mark.parametrize("encoder", ["backbone", "scratch"])
@pytest.mark.parametrize("name", ["base_vla_pixels", "base_oft_pixels"])
def test_baselines_read_patch_tokens_and_retrieve_from_patches_only(name: str, encoder) -> None:
    """The pixel stand-ins: the pretrained-backbone tokens, or the from-scratch stem with its
    keypoint token (the checkpoints made before the backbone)."""
    cfg = variant_config(name, encoder=encoder, keypoints=encoder == "scratch")
    policy = make_policy(cfg).eval()
    policy.set_instructions(["pick up the red mug", "put the block on the plate"])
    batch = _batch(cfg)
    _, _, p = policy.backbone(batch)
    grid = policy.backbone.patches.grid
    assert p == grid * grid + (encoder == "scratch")
    if hasattr(policy, "entity_attention"):
        masks = torch.zeros(3, 2, cfg.image_size, cfg.image_size, dtype=torch.bool)
        masks[:, 0] = True  # entity 0 covers the whole image: it gets all the patch mass
        mass = policy.entity_attention(batch, masks)
        assert mass.shape == (3, 2) and torch.all(mass[:, 1] == 0) and torch.all(mass[:, 0] <= 1)


@pytest.mark.parametrize("name", sorted(VARIANTS))
def test_first_action_of_every_policy_for_action_fit(name: str) -> None:
    """``progal action-fit`` compares one (B, 7) action per row, whatever the policy class."""
    from progal.training.commands import predicted_first_actions

    policy = _make(name).eval()
    batch = _batch(policy.config)
    with torch.no_grad():
        first = predicted_first_actions(policy, batch)
    assert first.shape == (3, 7) and torch.isfinite(first).all()
    if isinstance(policy.config, MonolithicConfig) and policy.config.policy == "base_oft":
        assert torch.equal(first, policy.predict(batch)[:, 0])


def test_film_modulates_channels_of_maps_and_of_tokens() -> None:
    """FiLM scales each channel: the channel axis is 1 for a map, the last for tokens (a grid
    of 64 tokens of width 64 would hide the two being swapped)."""
    from progal.models.vision import FiLM

    film = FiLM(3, 4)
    torch.nn.init.normal_(film.proj.weight)
    cond = torch.randn(2, 3)
    gamma, beta = film.proj(cond).chunk(2, dim=-1)
    tokens = torch.randn(2, 5, 4)
    assert torch.allclose(film(tokens, cond), tokens * (1 + gamma[:, None]) + beta[:, None])
    fmap = torch.randn(2, 4, 3, 3)
    assert torch.allclose(
        film(fmap, cond), fmap * (1 + gamma[..., None, None]) + beta[..., None, None]
    )


def test_language_is_standardised_by_training_statistics_and_old_weights_read_raw_l() -> None:
    cfg = variant_config("no_slow")
    policy = make_policy(cfg)
    emb = torch.randn(50, cfg.instruction_dim) * 0.03 + 0.1
    policy.model.set_input_stats(emb)
    std = policy.model.standardised({"instruction_emb": emb})["instruction_emb"]
    assert std.mean(0).abs().max() < 1e-4 and (std.std(0) - 1).abs().max() < 1e-3
    again = policy.model.standardised(policy.model.standardised({"instruction_emb": emb}))
    assert torch.allclose(again["instruction_emb"], std)  # standardised once only
    old = {k: v for k, v in policy.state_dict().items() if "lang_" not in k}
    fresh = make_policy(cfg)
    fresh.load_state_dict(old)  # written before the statistics existed: the identity
    assert fresh.model.lang_mean.abs().sum() == 0 and bool((fresh.model.lang_std == 1).all())


@pytest.mark.parametrize("name", ["base_vla_pixels", "base_oft_pixels"])
def test_baselines_standardise_proprio_with_saved_training_stats(name: str, tmp_path) -> None:
    """q_t enters the baselines' proprio token standardised by the training rows' statistics,
    which travel in the checkpoint, so a rollout (raw q_t from the env) sees what training saw
    (shown on the pixel stand-ins: the object-token ones also read raw q_t in each entity's
    relative geometry, which standardising before the call would move).
    Raw q_t (TCP positions varying by a few cm beside a unit quaternion) left Base OFT's
    translation actions near a constant fit after thousands of steps."""
    policy = _make(name).eval()
    batch = _batch(policy.config)
    g = torch.Generator().manual_seed(1)
    rows = torch.randn(50, policy.config.proprio_dim, generator=g) * 0.05 + 0.3
    policy.set_input_stats(rows)
    bb = policy.backbone
    assert torch.allclose(bb.proprio_mean, rows.mean(0), atol=1e-6)
    assert torch.allclose(bb.proprio_std, rows.std(0), atol=1e-6)
    raw = make_policy(policy.config).eval()  # the same weights, no statistics
    raw.load_state_dict({k: v for k, v in policy.state_dict().items() if "proprio_" not in k})
    raw.set_instructions(["pick up the red mug", "put the block on the blue plate"])
    assert torch.equal(raw.backbone.proprio_std, torch.ones(policy.config.proprio_dim))
    pre = {**batch, "proprio": (batch["proprio"] - rows.mean(0)) / rows.std(0)}
    with torch.no_grad():
        assert torch.allclose(_outputs(policy, batch), _outputs(raw, pre), atol=1e-5)
        assert not torch.allclose(_outputs(policy, batch), _outputs(raw, batch), atol=1e-3)
    save_checkpoint(tmp_path / "p.pt", policy)
    loaded, _ = load_checkpoint(tmp_path / "p.pt")
    assert torch.equal(loaded.backbone.proprio_mean, bb.proprio_mean)
    assert torch.equal(loaded.backbone.proprio_std, bb.proprio_std)
    const = torch.ones(4, policy.config.proprio_dim)  # a constant dimension divides by the floor
    policy.set_input_stats(const)
    assert torch.isfinite(_outputs(policy, batch)).all()


def test_train_variant_sets_proprio_stats_from_the_training_arrays(
    monkeypatch, tmp_path, token_arrays
) -> None:
    """``progal train`` and the sweep standardise q_t by the arrays they train on."""
    import progal.training.data as data_mod
    from progal.config import TrainConfig, load_profile
    from progal.training.runs import train_variant

    arrays = token_arrays(episodes=1)
    monkeypatch.setattr(data_mod, "training_arrays", lambda *a, **k: arrays)
    from progal.training.runs import TRAIN_THREADS

    profile = load_profile("smoke")
    tcfg = TrainConfig(steps=2, batch_size=4, warmup_steps=1)
    torch.set_num_threads(2)  # what OMP_NUM_THREADS=2 gives a job granted two cores
    train_variant(profile, "base_oft", 0, tmp_path, tcfg, dim=32, chunk=8)
    assert torch.get_num_threads() == TRAIN_THREADS  # fixed: the weights' bits depend on it
    policy, _ = load_checkpoint(tmp_path / "policy.pt")
    assert torch.allclose(policy.backbone.proprio_mean, arrays["q"].mean(0), atol=1e-6)
    assert torch.allclose(policy.backbone.proprio_std, arrays["q"].std(0), atol=1e-6)


def test_fused_attention_matches_the_written_out_one() -> None:
    """Training and rollouts take the fused kernel; the retrieval score reads the written-out
    weights: both paths compute the same block, padding included."""
    from progal.models.vision import AttnBlock

    torch.manual_seed(0)
    blk = AttnBlock(32, 4).eval()
    x = torch.randn(3, 11, 32)
    pad = torch.zeros(3, 11, dtype=torch.bool)
    pad[0, 7:] = True
    fused, none = blk(x, pad)
    written, w = blk(x, pad, weights=True)
    assert none is None and w.shape == (3, 11, 11) and torch.all(w[0, :, 7:] == 0)
    assert torch.allclose(fused, written, atol=1e-5)


@pytest.mark.parametrize("name", ["base_vla", "base_oft"])
def test_baselines_drop_only_padding_keys(name: str) -> None:
    """The instruction table pads to MAX_TOKENS; a batch reads only up to its longest
    instruction, and a row's output does not depend on the padding of the others."""
    from progal.models.vision import MAX_TOKENS

    policy = _make(name).eval()
    batch = _batch(policy.config)
    tok, tmask = policy.backbone.instruction(batch["instr_id"])
    longest = int(policy.backbone.instr_mask[batch["instr_id"]].sum(1).max())
    assert tok.shape[1] == tmask.shape[1] == longest < MAX_TOKENS
    with torch.no_grad():
        full, _, _ = policy.backbone(batch)
        one = {k: v[1:2] for k, v in batch.items()}  # row 1 alone: a shorter table width
        alone, _, _ = policy.backbone(one)
    assert torch.allclose(full[1:2], alone, atol=1e-5)


@pytest.mark.parametrize("name", sorted(VARIANTS))
def test_predict_chunk_is_what_each_policy_class_decodes_and_acts_on(name: str) -> None:
    """``Policy.predict_chunk`` replaced a per-class branch in the stages above models/: it
    returns exactly what that branch computed (pi_fast's chunk, Base OFT's regressed chunk,
    Base VLA's greedy bins as a chunk of its ``chunk`` steps), and ``select_action`` acts on the
    same chunk."""
    from progal.models.baselines import from_bins

    policy = _make(name).eval()
    cfg = policy.config
    batch = _batch(cfg)
    with torch.no_grad():
        chunk = policy.predict_chunk(batch)
        if isinstance(cfg, ProgalConfig):
            expected = policy.model(batch)[0]
        elif cfg.policy == "base_vla":
            expected = from_bins(policy.logits(batch).argmax(-1))
        else:
            expected = policy.predict(batch)
    assert torch.equal(chunk, expected) and chunk.shape[0] == 3 and chunk.shape[-1] == 7
    labels = ("actions", "positive", "positive_uv")
    obs = {k: v[0] for k, v in batch.items() if k not in labels}
    assert torch.allclose(policy.select_action(obs)["action_chunk"], chunk[0], atol=1e-6)


@pytest.mark.parametrize("name", sorted(VARIANTS))
def test_prepare_sets_the_table_and_fits_statistics_only_when_asked(name: str) -> None:
    """``Policy.prepare``: the instruction table always (where a policy has one), the input
    statistics only with ``fit_stats`` (training; an evaluation keeps the checkpoint's), the
    same statistics the per-class calls set (q_t for the baselines, L for ProGAL)."""
    policy = make_policy(variant_config(name))
    g = torch.Generator().manual_seed(0)
    n = 10
    arrays = {
        "q": torch.randn(n, 9, generator=g) * 0.1 + 0.5,
        "instruction_emb": torch.randn(n, 384, generator=g) * 0.03,
        "instructions": ["pick up the red mug", "put the block on the blue plate"],
    }
    before = {k: v.clone() for k, v in policy.state_dict().items()}
    policy.prepare(arrays, fit_stats=False)
    assert all(torch.equal(before[k], v) for k, v in policy.state_dict().items())
    policy.prepare(arrays, fit_stats=True)
    reference = make_policy(variant_config(name))
    if isinstance(policy.config, MonolithicConfig):
        assert policy.backbone.instr_tok.shape[0] == 2
        reference.set_input_stats(arrays["q"])
    else:
        reference.model.set_input_stats(arrays["instruction_emb"])
    stats = {k: v for k, v in reference.state_dict().items() if "mean" in k or "std" in k}
    assert stats and all(torch.equal(policy.state_dict()[k], v) for k, v in stats.items())


def test_base_vla_predicts_and_trains_on_its_chunk() -> None:
    """Base VLA's ``chunk`` (a sweep axis) is the number of actions it predicts, trains on and
    returns to execute; its ambiguity score reads the first action's tokens only. Chunk 1
    (OpenVLA's own, the registered value): one query per action, its 7 token distributions read
    off it (the pixel stand-ins keep one query per token)."""
    import dataclasses

    from progal.models.baselines import BaseVLA

    one = variant_config("base_vla")
    eight = dataclasses.replace(one, chunk=8)
    torch.manual_seed(0)
    p1 = BaseVLA(one)
    torch.manual_seed(0)
    p8 = BaseVLA(eight)
    assert p1.backbone.queries.shape[1] == 1 and p8.backbone.queries.shape[1] == 8
    pixels = BaseVLA(variant_config("base_vla_pixels", chunk=8))
    assert pixels.backbone.queries.shape[1] == 56
    for p in (p1, p8):
        p.set_instructions(["pick up the red mug", "put the block on the blue plate"])
        p.eval()  # no entity shuffle: the losses below compare exactly
    batch = _batch(eight)  # eight actions a row
    with torch.no_grad():
        assert p8.predict_chunk(batch).shape == (3, 8, 7)
        assert p1.predict_chunk(batch).shape == (3, 1, 7)
        later = {**batch, "actions": batch["actions"].clone()}
        later["actions"][:, 5] = -later["actions"][:, 5]  # a later step of the chunk
        assert p8(later)[0] != p8(batch)[0] and p1(later)[0] == p1(batch)[0]
        obs = {k: v[0] for k, v in batch.items() if k != "actions"}
        out = p8.select_action(obs)
        assert out["action_chunk"].shape == (8, 7)
        first = p8.logits({k: v[:1] for k, v in batch.items()})[0, 0].log_softmax(-1)
        entropy = -(first.exp() * first).sum(-1).mean()
        assert torch.allclose(out["token_entropy"], entropy)
        assert torch.allclose(p8.ambiguity_score(batch)[:1], entropy[None])


@pytest.mark.parametrize("name", ["base_vla", "base_oft", "base_oft_oracle"])
def test_object_token_baselines_read_every_entity_as_a_set(name: str) -> None:
    """The object-token baselines: one token per valid entity, no positional embedding, so
    permuting the entity slots (valid and padded alike) changes no output; a padded slot gets
    no attention; the query attention over E_t is a distribution whose entropy is returned as
    the ambiguity signal; compaction drops padding without changing the prediction."""
    from progal.models.baselines import compact_entities

    policy = _make(name).eval()
    batch = _batch(policy.config)
    perm = torch.tensor([4, 2, 0, 3, 1])
    moved = batch | {
        "entity_feats": batch["entity_feats"][:, perm],
        "entity_mask": batch["entity_mask"][:, perm],
    }
    with torch.no_grad():
        ref = policy.predict_chunk(batch)
        assert torch.allclose(ref, policy.predict_chunk(moved), atol=1e-5)
        assert torch.allclose(ref, policy.predict_chunk(compact_entities(batch)), atol=1e-5)
        att = policy.query_entity_attention(batch)
        assert torch.all(att[0, 3:] == 0)  # padding
        assert torch.allclose(att.sum(-1), torch.ones(3))
        scores = policy.select_action({k: v[0] for k, v in batch.items()})
    assert torch.isclose(scores["entropy"], attention_entropy(att[:1])[0], atol=1e-5)
    assert policy.entity_scorer() == "entity attention"


def test_the_baselines_loss_skips_the_motion_of_padded_chunk_steps() -> None:
    """``mask_padding``: the motion of a chunk step past ``action_valid`` does not enter the
    loss; its gripper command (what the expert does next) does."""
    policy = _make("base_oft").eval()  # no entity shuffle: exact comparisons
    batch = _batch(policy.config)
    loss, _ = policy(batch)
    changed = batch["actions"].clone()
    changed[1, 1:, :6] = 5.0  # row 1 keeps one valid step: the rest is padding
    assert torch.isclose(loss, policy(batch | {"actions": changed})[0])
    changed[1, 1:, 6] = -changed[1, 1:, 6]  # the padding's gripper command counts
    assert not torch.isclose(loss, policy(batch | {"actions": changed})[0])
    changed = batch["actions"].clone()
    changed[1, 0, :6] = 0.9  # a valid step's motion counts
    assert not torch.isclose(loss, policy(batch | {"actions": changed})[0])


def test_attn_block_keep_is_the_last_rows_of_the_full_block() -> None:
    """The baselines' last block updates only their action queries (``keep``): the same
    function of the inputs as the full block's last rows, and dropout 0 draws no randomness."""
    from progal.models.vision import AttnBlock

    torch.manual_seed(0)
    blk = AttnBlock(32, 4, dropout=0.0).train()
    x = torch.randn(3, 10, 32)
    pad = torch.zeros(3, 10, dtype=torch.bool)
    pad[0, 2:5] = True
    state = torch.get_rng_state()
    full, _ = blk(x, pad)
    assert torch.equal(state, torch.get_rng_state())
    kept, _ = blk(x, pad, keep=4)
    assert kept.shape == (3, 4, 32)
    torch.testing.assert_close(kept, full[:, -4:], rtol=1e-5, atol=1e-6)
    with pytest.raises(ValueError, match="keep"):
        blk(x, pad, weights=True, keep=4)
    drop = AttnBlock(32, 4, dropout=0.5)
    drop.load_state_dict(blk.state_dict())
    assert not torch.equal(drop.train()(x, pad)[0], full)
    torch.testing.assert_close(drop.eval()(x, pad)[0], blk.eval()(x, pad)[0])


def test_length_grouped_batches_see_every_row_once_and_pad_less() -> None:
    """``group_by_length`` (the registered object-token baselines): an epoch of
    :func:`progal.training.trainer.batches` still holds every row exactly once, in an order
    fixed by the seed; its batches share their entity count far more than shuffled ones do, so
    the slots :func:`compact_entities` keeps shrink; the ProGAL variants keep plain batches;
    a pixel config cannot ask for grouping."""
    from progal.errors import ConfigError
    from progal.training.trainer import batches

    policy = _make("base_oft")
    assert policy.config.group_by_length and _make("progal").batch_lengths({}) is None
    policy.set_instructions(["pick up the red mug", "put the small block on the blue plate"])
    g = torch.Generator().manual_seed(0)
    n, slots = 640, 16
    counts = torch.randint(1, slots + 1, (n,), generator=g)
    data = {
        "row": torch.arange(n),
        "entity_mask": torch.arange(slots)[None] < counts[:, None],
        "instr_id": torch.randint(0, 2, (n,), generator=g),
    }
    lengths = policy.batch_lengths(data)
    assert len(lengths) == n

    def epoch(lens):
        it = batches(data, 32, seed=3, lengths=lens)
        return [next(it) for _ in range(n // 32)]

    grouped, plain = epoch(lengths), epoch(None)
    assert sorted(torch.cat([b["row"] for b in grouped]).tolist()) == list(range(n))
    again = epoch(lengths)
    assert all(torch.equal(a["row"], b["row"]) for a, b in zip(grouped, again, strict=True))

    def mean_slots(bs):
        return sum(int(b["entity_mask"].sum(1).max()) for b in bs) / len(bs)

    assert mean_slots(grouped) < 0.75 * mean_slots(plain)
    with pytest.raises(ValueError, match="lengths"):
        next(batches(data, 32, seed=0, lengths=lengths[:-1]))
    with pytest.raises(ConfigError, match="group_by_length"):
        variant_config("base_oft_pixels", group_by_length=True)
