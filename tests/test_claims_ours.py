"""Our value of each claim (progal.reporting.ours): the two-level bootstrap, and the numbers it
reads from a small hand-made results tree, checked against values computed by hand and
against the functions the tables use."""

from __future__ import annotations

import json

import numpy as np
import pytest

from progal.reporting import claims as C
from progal.reporting import ours as O


def test_the_effect_is_the_pooled_difference_and_seed_disagreement_widens_its_interval() -> None:
    agree = [np.array([1.0] * 6 + [0.0] * 4) for _ in range(3)]  # 60% at every seed
    disagree = [np.array([1.0] * 10), np.array([1.0] * 8 + [0.0] * 2), np.zeros(10)]  # 60% too
    zero = [np.zeros(10) for _ in range(3)]
    v1, (lo1, hi1) = O.two_level_bootstrap(agree, zero, O._pooled_mean, boot=500)
    v2, (lo2, hi2) = O.two_level_bootstrap(disagree, zero, O._pooled_mean, boot=500)
    assert v1 == pytest.approx(0.6) and v2 == pytest.approx(0.6)
    assert lo1 <= v1 <= hi1 and lo2 <= v2 <= hi2
    assert hi2 - lo2 > hi1 - lo1  # the seed level is in the interval
    again = O.two_level_bootstrap(disagree, zero, O._pooled_mean, boot=500)
    assert again == (v2, (lo2, hi2))  # seeded
    ratio, (rlo, rhi) = O.two_level_bootstrap(
        agree, [g * 0.5 for g in agree], O._pooled_mean, ratio=True, boot=200
    )
    assert ratio == pytest.approx(0.5) and rlo <= 0.5 <= rhi


def _rollouts(root, variant: str, outcomes_by_seed: dict[int, list[str]]) -> None:
    for seed, outcomes in outcomes_by_seed.items():
        folder = root / "rollouts" / variant / f"seed{seed}"
        folder.mkdir(parents=True)
        episodes = [{"success": o == "success", "outcome": o} for o in outcomes]
        successes = sum(e["success"] for e in episodes)
        doc = {"seed": seed, "split": "evaluation", "episodes": episodes}
        doc |= {"successes": successes, "n": len(episodes)}
        (folder / "spatial.json").write_text(json.dumps(doc))


def test_grounding_failures_and_success_come_from_the_nominal_episodes(tmp_path) -> None:
    _rollouts(tmp_path, "progal", {0: ["success"] * 3 + ["grounding_fail"], 1: ["success"] * 4})
    _rollouts(
        tmp_path, "no_gac", {0: ["grounding_fail"] * 2 + ["success"] * 2, 1: ["grasp_fail"] * 4}
    )
    o = O.claim_value(tmp_path, C.BY_ID["grounding-fail-vs-no-gac"], boot=200)
    assert o.value == pytest.approx(100 * (1 / 8 - 2 / 8))  # points, pooled over seeds
    assert o.interval[0] <= o.value <= o.interval[1] and o.source == "rollouts"
    assert O.claim_value(tmp_path, C.BY_ID["success-li-success"], boot=50) is None  # no cond_*
    assert O.claim_value(tmp_path, C.BY_ID["robot-vs-oft+"], boot=50) is None  # no rows
    ours = O.ours_from_results(tmp_path, boot=50)
    assert set(ours) == {"grounding-fail-vs-no-gac"}
    # no_gac succeeds in 2 of its 8 nominal episodes: the comparison is not testable
    nominal = ours["grounding-fail-vs-no-gac"]["reference_nominal"]
    assert nominal == {"variant": "no_gac", "successes": 2, "n": 8, "rate": 0.25}
    by = {r.claim: r for r in C.claims_table(ours)}  # the claims table takes it as it is
    assert by["grounding-fail-vs-no-gac"].verdict == C.BASELINE_FAILS


def _cab_rows(rng, n: int, split: str) -> list[dict]:
    rows = []
    for i in range(n):
        amb = i % 2 == 0
        entropy = float(rng.uniform(0.3, 1.5) if amb else rng.uniform(0.0, 0.8))
        rows.append(
            {
                "ambiguous": amb,
                "correct": 0 if amb else int(rng.random() < 0.8),
                "entropy": entropy,
                "n_entities": 5,
                "n_matches": 2 if amb else 1,
                "margin": float(rng.uniform(0, 1)),
                "planner_refused": False,
                "split": split,
            }
        )
    return rows


@pytest.mark.slow
def test_cab_values_are_the_tables_per_seed_metrics_averaged(tmp_path) -> None:
    """The CAB claim's point estimate is what the CAB table prints: each seed's metric of
    the paper row's gate (:func:`progal.evaluation.cab_eval.cab_table`), averaged."""
    from progal.evaluation.cab_eval import cab_table

    rng = np.random.default_rng(0)
    per_variant = {}
    for variant in ("progal", "no_gac"):
        folder = tmp_path / "eval" / "cab" / variant
        folder.mkdir(parents=True)
        per_variant[variant] = []
        for seed in (0, 1):
            val, test = _cab_rows(rng, 60, "val"), _cab_rows(rng, 60, "test")
            (folder / f"seed{seed}_val.json").write_text(json.dumps({"rows": val}))
            (folder / f"seed{seed}_test.json").write_text(json.dumps({"rows": test}))
            per_variant[variant].append(cab_table("calibrated", val, test))
    ours = O.ours_from_results(tmp_path, boot=100)
    for column, key in (("Total", "total"), ("AUROC", "auroc"), ("Clar@Ambig", "clar_at_ambig")):
        cid = f"cab-{column.lower().replace('@', '')}-vs-no-gac"
        mean = {v: np.mean([t[key] for t in rows]) for v, rows in per_variant.items()}
        assert ours[cid]["value"] == pytest.approx(mean["progal"] - mean["no_gac"])
        lo, hi = ours[cid]["interval"]
        assert lo <= ours[cid]["value"] <= hi
    chance = ours["cab-aupr-vs-chance"]
    aupr = np.mean([t["aupr"] for t in per_variant["progal"]])
    assert chance["value"] == pytest.approx(aupr - 0.5)


def test_a_ratio_with_a_zero_language_ignorance_has_no_value(tmp_path) -> None:
    """li-factor-*: OpenVLA / ProGAL; a Lambda of 0 (nothing ignored) makes it undefined, and
    the claim stays not testable rather than failing the claims table."""
    import math

    for variant in ("progal", "base_vla"):
        folder = tmp_path / "eval" / "language_ignorance" / "evaluation" / variant
        folder.mkdir(parents=True)
        k = 4  # information log k: Lambda 0 in every scene
        probe = {
            "classes": ["a", "b", "c", "d"],
            "instructions": ["w", "x", "y", "z"],
            "kind": "simple",
            "scene_seed": 1,
        }
        doc = {"table": [{"kind": "simple", "k": k}], "probes": {"simple": [probe] * 3}}
        (folder / "seed0.json").write_text(json.dumps(doc))
    units = O.lambda_units(tmp_path, "progal", ["simple"])
    assert len(units) == 1 and np.allclose(units[0], 0.0)
    assert O.claim_value(tmp_path, C.BY_ID["li-factor-simple"], boot=50) is None
    diff = O.claim_value(tmp_path, C.BY_ID["li-simple-vs-no-gac"], boot=50)
    assert diff is None  # no no_gac files
    assert not math.isnan(O.two_level_bootstrap(units, units, O._pooled_mean, boot=20)[0])
