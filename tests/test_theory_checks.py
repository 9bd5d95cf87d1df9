"""The checks of section 4 on trained checkpoints, on tiny synthetic inputs (fast)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch

from progal.envs.vocabulary import parse_template
from progal.models.configuration import variant_config
from progal.models.modeling import make_policy, template_tokens
from progal.perception.features import ENTITY_FEATURE_DIM
from progal.theory import bottleneck, bound, lipschitz

TEMPLATES = ["grasp_red_mug", "place_on_blue_plate", "grasp_block_left_of_green_mug"]


def tiny_policy(name: str = "progal"):
    torch.manual_seed(0)
    return make_policy(variant_config(name, d=16, hidden=32)).eval()


def tiny_data(episodes: int = 6, frames: int = 5, n: int = 4, seed: int = 0) -> dict:
    g = torch.Generator().manual_seed(seed)
    b = episodes * frames
    tokens = torch.stack([template_tokens(parse_template(t)) for t in TEMPLATES])
    return {
        "entity_feats": torch.rand(b, n, ENTITY_FEATURE_DIM, generator=g),
        "entity_mask": torch.ones(b, n, dtype=torch.bool),
        "template_tokens": tokens[torch.arange(b) % len(TEMPLATES)],
        "instruction_emb": torch.randn(b, 384, generator=g),
        "q": torch.randn(b, 9, generator=g),
        "positive": torch.randint(0, n, (b,), generator=g),
        "episode": torch.arange(b) // frames,
        "step": torch.arange(b) % frames,
        "instr_id": torch.arange(b) // frames,
        "instructions": [f"instruction {i}" for i in range(episodes)],
    }


# ------------------------------------------------------------------------------ Thm. 1


def test_bound_verdict_rule():
    assert bound.verdict(0.1, 0.5, 0.6, 0.9) == "holds"
    assert bound.verdict(1.0, 1.2, 0.6, 0.9) == "fails"
    assert bound.verdict(0.5, 0.7, 0.6, 0.9) == "inconclusive"


def test_marginal_negatives_come_from_other_episodes():
    """A critic that scores only the query's own episode's keys high: with negatives from
    other episodes the loss is ~0 (the positive always wins)."""
    episode = np.repeat(np.arange(4), 3)
    q = np.eye(4)[episode]
    emb = {
        "q": q,
        "k": q[:, None, :],
        "mask": np.ones((12, 1), bool),
        "positive": np.zeros(12, int),
        "scale": 50.0,
    }
    loss = bound.marginal_losses(emb, episode, 4, 5, np.random.default_rng(0))
    assert loss.max() < 1e-6


def test_check_bound_rows_on_untrained_policy():
    rows = bound.check_bound("progal", tiny_policy(), tiny_data(), ns=(2, 4), trials=2, n_boot=20)
    samplers = {(r.sampler, r.N) for r in rows}
    assert {("marginal", 2), ("marginal", 4), ("in-scene", 2), ("in-scene", 4)} <= samplers
    assert ("in-scene", "scene") in samplers
    for r in rows:
        assert r.verdict in ("holds", "fails", "inconclusive")
        assert r.lo <= r.bound <= r.hi
        assert r.bound <= r.log_n + 1e-9  # L >= 0
        assert r.mi_lo <= r.mi_hi


def test_bound_cli_writes_provenance(tmp_path, capsys):
    from progal.cli import main
    from progal.models.checkpoint import save_checkpoint

    arrays = tmp_path / "arrays.pt"
    torch.save(tiny_data(), arrays)
    ckpt = save_checkpoint(tmp_path / "policy.pt", tiny_policy())
    out = tmp_path / "bound.json"
    code = main(
        [
            "theory",
            "bound",
            "--checkpoint",
            f"progal={ckpt}",
            f"no_gac={tmp_path / 'absent.pt'}",
            "--arrays",
            str(arrays),
            "--n",
            "2",
            "--trials",
            "2",
            "--out",
            str(out),
        ]
    )
    doc = json.loads(out.read_text())
    assert code in (0, 1)
    assert doc["check"] == "bound" and doc["checkpoints"]["progal"]["sha256"]
    assert doc["missing_checkpoints"][0]["variant"] == "no_gac"
    assert doc["git"]["commit"] and doc["n"] == 30 and doc["seed"] == 0
    assert {r["verdict"] for r in doc["rows"]} <= {"holds", "fails", "inconclusive"}


# ------------------------------------------------------------------------------ Prop. 1


def test_g_statistic_matches_g_test():
    from progal.theory.estimators import g_test

    rng = np.random.default_rng(0)
    lang, y, s = rng.integers(0, 3, 400), rng.integers(0, 3, 400), rng.integers(0, 5, 400)
    assert bottleneck.g_statistic(lang, y, s, 3, 3) == pytest.approx(g_test(lang, y, s).statistic)


def test_randomisation_test_size_and_power():
    rng = np.random.default_rng(1)
    n, k = 600, 3
    strata = rng.integers(0, 10, n)
    proj = rng.standard_normal(n) + strata
    episode = strata
    rows = bottleneck.power(proj, episode, strata, k=k, deltas=(0.0, 1.0), replicates=20, n_rand=49)
    size, strong = rows
    assert size["rejection_rate"] <= 0.2
    assert strong["rejection_rate"] >= 0.8


def test_bottleneck_verdict_rule():
    pw = [
        {"delta": 0.0, "rejection_rate": 0.04, "lo": 0.01},
        {"delta": 0.1, "rejection_rate": 0.9, "lo": 0.8},
    ]
    assert bottleneck.verdict(0.3, pw) == ("holds", 0.1)
    assert bottleneck.verdict(0.01, pw)[0] == "fails"
    weak = [pw[0], {"delta": 0.1, "rejection_rate": 0.3, "lo": 0.2}]
    assert bottleneck.verdict(0.3, weak) == ("inconclusive", None)


@pytest.mark.parametrize("name,changes", [("progal", False), ("lang_to_fast", True)])
def test_bottleneck_exact_row(monkeypatch, name, changes):
    """pi_fast of the full model has no path from L: its first action does not move when L
    does; lang_to_fast's does (the instruction design stubbed: no planner, no encoder)."""
    data = tiny_data()
    n = len(data["q"])

    def fake_design(data, k, seed):
        g = torch.Generator().manual_seed(seed)
        return np.full(6, k), torch.randn(n, k, 384, generator=g)

    monkeypatch.setattr(bottleneck, "design", fake_design)
    rows = bottleneck.check_bottleneck(name, tiny_policy(name), data, replicates=5, n_rand=19)
    exact = next(r for r in rows if r["row"] == "exact")
    assert (exact["max_action_change"] > 0) == changes
    assert exact["pi_fast_reads_L"] == changes
    test = next(r for r in rows if r["row"] == "G-test")
    assert 0 < test["p_value"] <= 1 and test["verdict"] in ("holds", "fails", "inconclusive")


# ------------------------------------------------------------------------------ Prop. 2


def test_camera_distance_is_the_rotation_angle():
    import sapien

    from progal.envs.perturbations.camera import rotation_matrix

    nominal = sapien.Pose([0.3, 0.0, 0.5], [1, 0, 0, 0])
    m = nominal.to_transformation_matrix()
    m[:3, :3] = rotation_matrix(np.array([0.0, 0.0, 1.0]), 0.3) @ m[:3, :3]
    assert lipschitz.camera_distance("viewpoint", nominal, sapien.Pose(m)) == pytest.approx(0.3)
    m2 = nominal.to_transformation_matrix()
    m2[:3, 3] += [0.0, 0.1, 0.0]
    assert lipschitz.camera_distance("distance", nominal, sapien.Pose(m2)) == pytest.approx(0.1)
    assert lipschitz.camera_distance("fov", nominal, nominal, 1.5) == pytest.approx(math.log(1.5))


def test_lipschitz_fit_recovers_a_linear_constant():
    rng = np.random.default_rng(0)
    d = np.tile(np.linspace(0.1, 0.5, 5), (10, 1))
    dg = 2.0 * d * (1 + 0.05 * rng.standard_normal(d.shape))
    summary, rows = lipschitz.fit(d, dg, np.full(10, 0.6), n_boot=100)
    assert summary["slope_lo"] <= 2.0 <= summary["slope_hi"] + 0.05
    assert [r["vacuous"] for r in rows] == [False, False, True, True, True]
    assert all(r["verdict"] in ("holds", "inconclusive") for r in rows)
    # a jump at the smallest level: g moves far at once, then saturates (not Lipschitz-like)
    jump = np.where(d > 0.15, 1.0, 0.9)
    _, rows = lipschitz.fit(d, jump, np.full(10, 0.6), n_boot=100)
    assert rows[0]["verdict"] == "fails"
