"""Every registered variant on a real demo: build, train, save/load, act; the pi_fast input
contracts of the fig:success_LI variants; the clarify gates; ``progal variants``.

One expert demo (object suite, 64 px) is recorded with helper A's writer and turned into the
real training arrays, so the variants train on what ``progal train`` feeds them.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from progal.config import ConfigError, TrainConfig
from progal.envs.demos import DemoSettings, make_demo_env, write_shard
from progal.evaluation.clarify import GATES, CalibratedGate, EntropyGate, GateScores, make_gate
from progal.evaluation.metrics import auroc
from progal.models.checkpoint import load_checkpoint, save_checkpoint
from progal.models.configuration import (
    VARIANT_INFO,
    VARIANTS,
    MonolithicConfig,
    ProgalConfig,
    variant_config,
)
from progal.models.modeling import make_policy
from progal.perception.dataset import build_training_arrays
from progal.training.data import policy_inputs
from progal.training.trainer import train

SETTINGS = DemoSettings(resolution=64, noise_fraction=0.0)
PROGAL = [n for n in VARIANTS if isinstance(VARIANTS[n](), ProgalConfig)]


#: Fixtures that build SAPIEN scenes: the tests using them are marked render (conftest).
RENDER_FIXTURES = ("demo",)


@pytest.fixture(scope="module")
def demo(tmp_path_factory, tiny_backbone):
    out = tmp_path_factory.mktemp("demos")
    env = make_demo_env("object", SETTINGS)
    rec = write_shard("object", 0, [0], out, SETTINGS, env=env)
    assert len(rec["episodes"]) == 1, rec["skipped_seeds"]
    arrays = build_training_arrays(
        [out / "shard_0000.h5"],
        chunk=8,
        with_images=True,
        detector="oracle",
        backbone=tiny_backbone,
    )
    yield env, arrays
    env.close()


def _policy(cfg, arrays):
    policy = make_policy(cfg)
    if isinstance(cfg, MonolithicConfig):
        policy.set_instructions(arrays["instructions"])
    return policy


def _rows(data: dict[str, torch.Tensor], n: int = 6) -> dict[str, torch.Tensor]:
    """The first ``n`` rows with an alignment pair (so L_GAC is active)."""
    idx = torch.nonzero(data["positive"] >= 0).flatten()[:n] if "positive" in data else None
    idx = torch.arange(n) if idx is None else idx
    return {k: v[idx] for k, v in data.items()}


def _predict(policy, batch):
    with torch.no_grad():
        if isinstance(policy.config, ProgalConfig):
            return policy.model(batch)[0]
        return policy.logits(batch) if hasattr(policy, "logits") else policy.predict(batch)


def test_positive_uv_is_a_projection_of_the_pair(demo) -> None:
    _, arrays = demo
    pos, uv = arrays["positive"], arrays["positive_uv"]
    assert uv.shape == (len(pos), 2)
    assert torch.all(uv[pos < 0] == -1)
    inside = uv[pos >= 0]
    assert len(inside) > 0 and bool(((inside >= 0) & (inside < 1)).all())
    policy = make_policy(variant_config("no_gsm"))
    patch = policy.model.embed_patches.positive_patch(uv)
    assert torch.equal(patch >= 0, pos >= 0) and int(patch.max()) < 64  # the 8 x 8 token grid


@pytest.mark.parametrize("name", list(VARIANTS))
def test_variant_trains_saves_loads_and_acts(name: str, demo, tmp_path) -> None:
    _, arrays = demo
    cfg = variant_config(name)
    data = policy_inputs(arrays, cfg)
    torch.manual_seed(0)
    policy = _policy(cfg, arrays)
    before = {k: v.clone() for k, v in policy.state_dict().items()}
    tcfg = TrainConfig(steps=3, batch_size=8, warmup_steps=1, checkpoint_every=100)
    meta = {"config": cfg.to_dict(), "name": name}
    res = train(policy, data, tcfg, seed=0, ckpt_path=tmp_path / "s.pt", meta=meta, progress=False)
    assert res.steps == 3 and all(np.isfinite(v) for v in res.final_losses.values())
    assert any(not torch.equal(before[k], v) for k, v in policy.state_dict().items())
    path = save_checkpoint(tmp_path / "policy.pt", policy)
    loaded, _ = load_checkpoint(path)
    if isinstance(cfg, MonolithicConfig):
        loaded.set_instructions(arrays["instructions"])
    batch = _rows(data)
    assert torch.equal(_predict(policy.eval(), batch), _predict(loaded, batch))
    labels = ("actions", "positive", "positive_uv")
    out = loaded.select_action({k: v[0] for k, v in batch.items() if k not in labels})
    chunk = cfg.chunk
    assert out["action_chunk"].shape == (chunk, 7) and out["action_chunk"].abs().max() <= 1
    if isinstance(cfg, ProgalConfig):  # H_t exists exactly where SACA does
        assert ("entropy" in out) == cfg.has_saca


@pytest.mark.parametrize("name", ["no_gsm", "cond_L", "progal_oracle", "base_oft_oracle"])
def test_agent_acts_in_the_real_scene(name: str, demo, tiny_backbone) -> None:
    """The agent paths: backbone tokens for no_gsm and the baselines, the oracle's maps for
    base_oft_oracle, no H_t without SACA (cond_L perceives through the learned detector, here
    an untrained backbone: when it perceives nothing the agent holds still and looks again)."""
    from progal.evaluation.agents import make_agent

    env, _ = demo
    agent = make_agent(make_policy(variant_config(name)), name, backbone=tiny_backbone)
    env.reset(seed=0)
    agent.reset(env)
    step = agent.act(env.unwrapped.observe())
    held = step.actions.shape == (1, 7) and not step.actions[0, :6].any()
    assert (step.actions.shape == (8, 7) or (held and name == "cond_L")) and not step.clarify
    if not held:
        # no ambiguity score: cond_L (no SACA) and the pixel Base OFT (no entity attention)
        assert (step.entropy is None) == (
            name in ("cond_L", "base_oft_pixels", "base_oft_pixels_oracle")
        )


@pytest.mark.parametrize("name", ["no_slow", "no_slow_phase"])
def test_planner_free_variants_never_call_the_planner(name, demo, tiny_backbone, monkeypatch):
    """Without pi_slow nothing refuses and nothing is parsed: the agent acts even where the
    planner would fail, and no_slow_phase's phase comes from gripper events alone."""
    from progal.evaluation.agents import make_agent
    from progal.planning.planner import Planner

    def called(*args, **kwargs):
        raise AssertionError("pi_slow was called")

    monkeypatch.setattr(Planner, "plan", called)
    env, _ = demo
    cfg = variant_config(name, detector="oracle")
    agent = make_agent(make_policy(cfg), name, backbone=tiny_backbone)
    env.reset(seed=0)
    agent.reset(env)
    obs = env.unwrapped.observe()
    step = agent.act(obs)
    assert step.actions.shape == (cfg.chunk, 7) and not step.clarify
    agent.observe_step(obs)
    assert agent.scheduler.index == 0


def test_phase_index_counts_sub_goal_changes_within_each_episode(demo) -> None:
    from progal.training.data import phase_index

    ep = torch.tensor([0, 0, 0, 0, 1, 1, 1, 2, 2, 2, 2, 2])
    tok = torch.tensor([[1], [1], [2], [2], [1], [3], [3], [5], [6], [6], [5], [5]])
    expected = [0, 0, 1, 1, 0, 1, 1, 0, 1, 1, 2, 2]
    assert phase_index({"episode": ep, "template_tokens": tok}).tolist() == expected
    _, arrays = demo
    phase = policy_inputs(arrays, variant_config("no_slow_phase"))["phase"]
    assert int(phase.min()) == 0 and int(phase.max()) >= 1


def test_rows_without_a_perceived_entity_are_not_trained_on(demo) -> None:
    _, arrays = demo
    blind = dict(arrays)
    blind["entity_mask"] = arrays["entity_mask"].clone()
    blind["entity_mask"][:3] = False
    data = policy_inputs(blind, variant_config("progal"))
    assert len(data["actions"]) == len(arrays["actions"]) - 3 and data["entity_mask"].any(-1).all()


def _sees(policy, batch, field: str) -> bool:
    """Whether pi_fast's output changes when only ``field`` of the batch is perturbed, with
    g_t held fixed where the variant has SACA (g_t may depend on L only through SACA)."""
    model = policy.model
    inputs, _, _ = model.fast_inputs(batch)
    other = dict(batch)
    if field == "instruction_emb":
        other[field] = torch.randn_like(batch[field])
    else:  # another sub-goal template per row
        other[field] = batch[field].roll(1, 0)
        other[field][:, 0] = batch[field][:, 0] % 3 + 1
    inputs2, _, _ = model.fast_inputs(other)
    if model.cfg.has_saca:
        inputs2["g"] = inputs["g"]
    with torch.no_grad():
        return not torch.allclose(model.pi_fast(**inputs), model.pi_fast(**inputs2))


@pytest.mark.parametrize("name", PROGAL)
def test_pi_fast_reads_exactly_its_named_inputs(name: str, demo) -> None:
    """L reaches pi_fast only in lang_to_fast and cond_L; s_t only in cond_s; O_t only in the
    cond_* variants: checked by perturbing the model's inputs, not by the variant's name."""
    _, arrays = demo
    cfg = variant_config(name)
    torch.manual_seed(0)
    policy = make_policy(cfg).eval()
    batch = _rows(policy_inputs(arrays, cfg))
    assert _sees(policy, batch, "instruction_emb") == (name in ("lang_to_fast", "cond_L"))
    assert _sees(policy, batch, "template_tokens") == (name == "cond_s")
    inputs, out, _ = policy.model.fast_inputs(batch)
    assert (inputs["obs"] is not None) == name.startswith("cond_")
    assert (out is not None) == (name not in ("cond_L", "cond_s"))
    if name == "cond_g":  # g_t is the verified embedding: SACA's output, nothing else
        assert torch.equal(inputs["g"], out.g)
    if name == "cond_L":
        assert torch.equal(inputs["g"], batch["instruction_emb"])


def test_obs_features_are_permutation_invariant(demo) -> None:
    _, arrays = demo
    policy = make_policy(variant_config("cond_g")).eval()
    b = _rows(policy_inputs(arrays, variant_config("cond_g")))
    n = int(b["entity_mask"][0].sum())
    perm = torch.arange(b["entity_mask"].shape[1])
    perm[:n] = torch.arange(n).flip(0)
    enc = policy.model.obs_encoder
    with torch.no_grad():
        a = enc(b["entity_feats"], b["entity_mask"], b["q"])
        c = enc(b["entity_feats"][:, perm], b["entity_mask"][:, perm], b["q"])
    assert torch.allclose(a[0], c[0], atol=1e-5)


def test_variant_info_covers_the_registry_and_the_command_prints_it(capsys) -> None:
    from progal.cli import main

    assert set(VARIANT_INFO) == set(VARIANTS)
    assert main(["variants", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [r["variant"] for r in rows] == list(VARIANTS)
    row = {r["variant"]: r for r in rows}
    assert row["entropy_only"]["paper_row"] == "Table tab:cab-ambiguity: ProGAL (entropy-only)"
    assert row["base_oft"]["policy"] == "BaseOFT" and row["no_gsm"]["policy"] == "ProgalPolicy"


def test_entropy_only_is_the_full_network_with_another_gate() -> None:
    full, ent = variant_config("progal"), variant_config("entropy_only")
    torch.manual_seed(0)
    a = make_policy(full).state_dict()
    torch.manual_seed(0)
    b = make_policy(ent).state_dict()
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    assert (full.clarify_gate, ent.clarify_gate) == ("calibrated", "entropy")
    assert isinstance(make_gate(ent.clarify_gate), EntropyGate)
    assert isinstance(make_gate(full.clarify_gate), CalibratedGate)


def _synthetic(n: int, seed: int) -> tuple[GateScores, np.ndarray]:
    """Separable: ambiguous frames have high entropy, several matches, a small margin."""
    rng = np.random.default_rng(seed)
    y = np.arange(n) % 2
    entropy = np.where(y == 1, rng.uniform(0.9, 1.5, n), rng.uniform(0.0, 0.5, n))
    matches = np.where(y == 1, rng.integers(2, 4, n), 1)
    margin = np.where(y == 1, rng.uniform(0.0, 0.3, n), rng.uniform(0.6, 1.0, n))
    return GateScores(entropy, np.full(n, 5), matches, margin), y


@pytest.mark.parametrize("gate", list(GATES))
def test_clarify_gates_separate_a_separable_case(gate: str) -> None:
    val, y_val = _synthetic(40, 0)
    test, y_test = _synthetic(40, 1)
    g = make_gate(gate).fit(val, y_val)
    p = g.probability(test)
    assert auroc(y_test, p) == 1.0 and ((p >= 0) & (p <= 1)).all()
    assert np.array_equal(g.decide(test), y_test.astype(bool))
    if gate == "entropy":  # the threshold lies in the gap between the classes, on H_t alone
        h = np.asarray(val.entropy)
        assert h[y_val == 0].max() < g.threshold <= h[y_val == 1].min()
    else:  # calibrated: confident on the right side of 1/2
        assert (p[y_test == 1] > 0.9).all() and (p[y_test == 0] < 0.1).all()


def test_gate_errors() -> None:
    with pytest.raises(RuntimeError, match="fit"):
        EntropyGate().decide(_synthetic(4, 0)[0])
    with pytest.raises(ValueError, match="both classes"):
        CalibratedGate().fit(_synthetic(4, 0)[0], np.zeros(4))
    with pytest.raises(ConfigError, match="'vote'"):
        make_gate("vote")


@pytest.mark.parametrize(
    ("overrides", "quoted"),
    [
        ({"key_source": "pixels"}, "'pixels'"),
        ({"fast_condition": "words"}, "'words'"),
        ({"clarify_gate": "vote"}, "'vote'"),
        ({"image_size": 50}, "50"),
        ({"fast_condition": "instruction"}, "gac_weight=0.1"),
        ({"key_source": "patches", "use_obs_features": True, "obs_dim": 8}, "'patches'"),
        (
            {"fast_condition": "instruction", "gac_weight": 0.0, "fast_gets_language": True},
            "fast_gets_language=True",
        ),
    ],
)
def test_bad_config_values_raise_quoting_them(overrides: dict, quoted: str) -> None:
    with pytest.raises(ConfigError, match=quoted.replace("(", r"\(")):
        variant_config("progal", **overrides)


def test_missing_dataset_key_says_how_to_rebuild() -> None:
    with pytest.raises(ConfigError, match=r"positive_uv.*rebuild"):
        policy_inputs({"tokens": torch.zeros(1)}, variant_config("no_gsm"))


def test_existing_checkpoint_layout_is_unchanged(tmp_path: Path) -> None:
    """A config dict without the new fields (an older checkpoint) loads as the same variant."""
    policy = make_policy(variant_config("progal"))
    path = save_checkpoint(tmp_path / "p.pt", policy)
    payload = torch.load(path, weights_only=True)
    for key in ("key_source", "image_size", "fast_condition", "clarify_gate"):
        del payload["config"][key]
    del payload["sha256"], payload["variant"]  # older checkpoints had neither
    torch.save(payload, path)
    loaded, _ = load_checkpoint(path)
    assert loaded.config == variant_config("progal")


@pytest.mark.parametrize("name", list(VARIANTS))
def test_each_variant_changes_exactly_what_its_name_says(name: str) -> None:
    """Field by field against the full model (or, for the image baselines, Base OFT): the
    set of changed fields equals the variant's entry in ALLOWED_DIFFERENCES."""
    from progal.models.configuration import ALLOWED_DIFFERENCES, config_diff

    assert set(config_diff(name)) == ALLOWED_DIFFERENCES[name], config_diff(name)


def test_the_success_li_variants_differ_in_the_conditioning_vector_alone() -> None:
    cfgs = {n: variant_config(n).to_dict() for n in ("cond_L", "cond_s", "cond_g")}
    fields = {k for k in cfgs["cond_g"] if len({str(c[k]) for c in cfgs.values()}) > 1}
    assert fields == {"name", "fast_condition", "gac_weight"}  # no SACA, hence no L_GAC
    assert all(not c["fast_geometry"] for c in cfgs.values())


def test_retrieval_rows_from_saca_logits(demo) -> None:
    """Recall@K from SACA's logits on real arrays (two copies as two episodes, so that the
    marginal pool exists); deterministic, and refused for a variant without entity SACA."""
    from progal.config import ConfigError
    from progal.evaluation.retrieval import retrieval_rows

    _, arrays = demo
    tensors = {k: v for k, v in arrays.items() if torch.is_tensor(v) and len(v) == len(arrays["q"])}
    two = {k: torch.cat([v, v]) for k, v in tensors.items()}
    two["episode"] = torch.cat([arrays["episode"], arrays["episode"] + 1])
    torch.manual_seed(0)
    policy = make_policy(variant_config("progal")).eval()
    rows = retrieval_rows(policy, two, frames=50)
    again = retrieval_rows(policy, two, frames=50)
    assert rows == again and {r["negatives"] for r in rows} >= {"marginal"}
    assert all(0.0 <= r["recall"] <= 1.0 for r in rows)
    with pytest.raises(ConfigError, match="no SACA"):
        retrieval_rows(make_policy(variant_config("cond_L")), two, frames=10)
