"""CAB evaluation: rows from the real scenes, gates fitted on val, the labelled gate rows."""

from __future__ import annotations

import numpy as np
import pytest

from progal.config import ConfigError
from progal.evaluation.cab_eval import cab_items, cab_table, gated_scores


def _rows(entropy, ambiguous, refused=None, correct=None) -> list[dict]:
    n = len(entropy)
    refused = refused or [False] * n
    correct = correct or [int(not a) for a in ambiguous]
    return [
        {
            "entropy": e,
            "margin": 1.0 - e,
            "n_entities": 5,
            "n_matches": 2 if a else 1,
            "ambiguous": a,
            "planner_refused": r,
            "correct": c,
        }
        for e, a, r, c in zip(entropy, ambiguous, refused, correct, strict=True)
    ]


def test_gates_fit_on_val_and_refusals_score_most_ambiguous() -> None:
    val = _rows([0.1, 0.2, 0.9, 1.0], [False, False, True, True])
    test = _rows([0.15, 0.95, 0.0], [False, True, True], refused=[False, False, True])
    score, thr = gated_scores("entropy", val, test)
    assert 0.2 < thr <= 0.9 and score[2] > score[1] > score[0]
    prob, half = gated_scores("calibrated", val, test)
    assert half == 0.5 and prob[2] == 1.0 and prob[0] < 0.5 < prob[1]
    table = cab_table("entropy", val, test)
    assert table["auroc"] == 1.0 and table["clar_at_ambig"] == 1.0 and table["unambig_sr"] == 1.0
    assert table["planner_refusals"] == 1 and table["planner_refusals_ambiguous"] == 1
    with pytest.raises(ConfigError, match="one class"):
        gated_scores("entropy", val[:2], test)


def test_cab_splits_and_the_test_split_needs_final() -> None:
    from progal.evaluation.cab_eval import evaluate_cab

    val = cab_items("val")
    assert len(val) == 8 * 50 and {i["ambiguous"] for _, i in val} == {True, False}
    with pytest.raises(ConfigError, match="read once"):
        evaluate_cab(object(), "test")


@pytest.mark.render
def test_a_real_cab_row(tiny_backbone) -> None:
    """The real scene and agent path (untrained oracle-perception policy, no rollout)."""
    from progal.evaluation.agents import make_agent
    from progal.evaluation.cab_eval import cab_row
    from progal.evaluation.rollout import make_eval_env
    from progal.models.configuration import variant_config
    from progal.models.modeling import make_policy

    agent = make_agent(
        make_policy(variant_config("progal_oracle")), "progal_oracle", backbone=tiny_backbone
    )
    scene, item = next((s, i) for s, i in cab_items("val") if i["ambiguous"])
    env = make_eval_env("object", 64)
    try:
        row = cab_row(env, agent, scene, item, rollout=False, seed=0)
    finally:
        env.close()
    assert row["ambiguous"] and row["correct"] == 0 and row["pick"] is None
    assert (row["n_entities"] >= 3 and np.isfinite(row["entropy"])) or row["planner_refused"]


def test_a_limited_split_keeps_both_classes() -> None:
    """A few CAB instructions (the smoke profile's) still give the gate both classes."""
    from progal.evaluation.cab_eval import cab_items, limited

    items = cab_items("val")
    for n in (2, 3, 7):
        picked = limited(items, n)
        assert len(picked) == n
        assert {bool(i["ambiguous"]) for _, i in picked} == {False, True}
        assert [items.index(p) for p in picked] == sorted(items.index(p) for p in picked)
    assert len(limited(items, 10_000)) == len(items)
