"""The evaluation-results collector reads the evaluation commands' files, and only them."""

from __future__ import annotations

import json
import math
from dataclasses import asdict

import numpy as np
import pytest
from statsmodels.stats.proportion import proportion_confint

from progal.evaluation.cab_eval import cab_table, gates_for
from progal.evaluation.language_ignorance import SceneProbe, lambda_index
from progal.reporting import reported as R
from progal.reporting.results import (
    CAB_COLUMNS,
    CAB_PAPER_ROWS,
    CORE_PAPER_ROWS,
    EVALUATED,
    LATENCY_PAPER_COLUMNS,
    NOT_YET,
    Expected,
    ablation_table,
    cab_curves,
    cab_per_seed,
    cab_summary,
    core_table,
    expected,
    latency_rows,
    li_files,
    li_per_seed,
    li_pooled,
    nominal_success,
    reported_rows,
    retrieval_rows,
)

ANY = Expected(None, None, (0,))


def _write(path, doc) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc))


def _cab_rows(entropy, ambiguous, correct) -> list[dict]:
    return [
        {
            "entropy": e,
            "margin": 1.0 - e,
            "n_entities": 5,
            "n_matches": 2 if a else 1,
            "ambiguous": a,
            "planner_refused": False,
            "correct": c,
        }
        for e, a, c in zip(entropy, ambiguous, correct, strict=True)
    ]


def _cab_run(root, variant: str, seed: int, shift: float = 0.0) -> None:
    """A cab-eval --final run as the command writes it: val and test rows, the gate table."""
    val = _cab_rows([0.1, 0.2, 0.3, 0.8, 0.9, 1.0], [False] * 3 + [True] * 3, [1, 1, 0, 0, 0, 0])
    ambiguous = [False, False, False, True, True, True, False]
    test = _cab_rows(
        [0.05, 0.25 + shift, 0.7, 0.4, 0.95, 0.6, 0.15], ambiguous, [1, 1, 0, 0, 0, 0, 1]
    )
    folder = root / "eval" / "cab" / variant
    ident = {"policy": variant, "checkpoint_sha256": "ab" * 32, "config_hash": "x"}
    _write(folder / f"seed{seed}_val.json", {**ident, "rows": val})
    _write(folder / f"seed{seed}_test.json", {**ident, "rows": test})
    table = [{**cab_table(g, val, test), "scored_on": "test"} for g in gates_for(variant)]
    _write(folder / f"seed{seed}_metrics.json", {**ident, "table": table})


def test_missing_files_give_not_evaluated_rows_without_numbers(tmp_path) -> None:
    rows = [
        *cab_per_seed(tmp_path, want=ANY),
        *retrieval_rows(tmp_path, want=ANY),
        *li_per_seed(li_files(tmp_path, want=ANY)),
        *latency_rows(tmp_path, want=ANY),
        *li_pooled(li_files(tmp_path, want=ANY)),
        *nominal_success(tmp_path, ["cond_L"], want=ANY),
    ]
    assert rows and all(
        r["status"].startswith("not evaluated yet (no eval/")
        or r["status"].startswith("not evaluated yet (no rollouts/")
        for r in rows
    )
    numbers = {*CAB_COLUMNS, "recall", "lambda", "value", "rate"}
    assert not any(numbers & set(r) for r in rows)
    assert cab_curves(tmp_path, want=ANY) == []
    # every gate the variant would have gets its own row
    assert {r["gate"] for r in cab_per_seed(tmp_path, ["base_vla"], ANY)} == {"token_entropy"}


def test_a_variant_outside_the_profile_says_so(tmp_path) -> None:
    want = Expected("tiny", ("progal",), (0,))
    (row,) = latency_rows(tmp_path, ["base_oft"], want)
    assert row["status"] == "not evaluated: profile tiny has no variant base_oft"


def test_the_profile_of_a_results_directory_gives_its_variants_and_seeds() -> None:
    from progal.config import load_profile

    smoke = load_profile("smoke")
    want = expected(smoke.results_dir)
    assert want.variants == tuple(smoke.variants) and want.seeds == tuple(smoke.seeds)


def test_cab_summary_means_the_seeds_and_pools_the_rates_with_wilson(tmp_path) -> None:
    _cab_run(tmp_path, "progal", 0)
    _cab_run(tmp_path, "progal", 1, shift=0.7)  # seed 1 ranks an unambiguous one high
    per_seed = cab_per_seed(tmp_path, ["progal"], Expected(None, None, (0, 1)))
    assert {r["gate"] for r in per_seed} == set(gates_for("progal"))
    summary = {r["gate"]: r for r in cab_summary(per_seed)}
    row = summary["calibrated"]
    assert row["paper_row"] == CAB_PAPER_ROWS[("progal", "calibrated")] and row["seeds"] == "0, 1"
    seeds = [r for r in per_seed if r["gate"] == "calibrated"]
    assert row["auroc"] == pytest.approx(np.mean([r["auroc"] for r in seeds]))
    assert row["auroc_spread"] == pytest.approx(abs(seeds[0]["auroc"] - seeds[1]["auroc"]))
    k = sum(r["clarified_ambiguous"] for r in seeds)
    assert row["clar_at_ambig_n"] == 6 and row["clar_at_ambig_k"] == k
    low, high = proportion_confint(k, 6, method="wilson")
    assert (row["clar_at_ambig_low"], row["clar_at_ambig_high"]) == pytest.approx((low, high))
    for r in seeds:  # the counts are the file's rates times their n
        assert r["clarified_ambiguous"] == pytest.approx(r["clar_at_ambig"] * r["n_ambiguous"])
        assert r["unambiguous_done"] == pytest.approx(r["unambig_sr"] * r["n_unambiguous"])


def test_cab_summary_with_a_seed_missing_says_which(tmp_path) -> None:
    _cab_run(tmp_path, "progal", 0)
    per_seed = cab_per_seed(tmp_path, ["progal"], Expected(None, None, (0, 2)))
    row = cab_summary(per_seed)[0]
    assert row["status"].startswith("evaluated on seeds 0; not evaluated yet")
    assert "seed2_metrics.json" in row["status"] and row["seeds"] == "0"


def test_risk_coverage_curves_are_the_ones_the_files_aurc_measures(tmp_path) -> None:
    _cab_run(tmp_path, "progal", 0)
    curves = cab_curves(tmp_path, ["progal"], ANY)
    gates = [c["gate"] for c in curves]
    assert gates == [*gates_for("progal"), "oracle"]
    for c in curves:
        assert c["split"] == "test" and c["n"] == 7 and c["coverage"][-1] == 1.0
        assert c["risk"][-1] == pytest.approx(4 / 7)  # acting on all: 3 of 7 are correct
        if c["gate"] != "oracle":
            assert c["aurc"] == pytest.approx(c["aurc_file"])
    oracle = curves[-1]  # the correct ones first: no risk until they are all taken
    assert oracle["risk"][:3] == [0.0] * 3 and oracle["coverage"][2] == pytest.approx(3 / 7)
    assert oracle["aurc"] <= min(c["aurc"] for c in curves)


def test_risk_coverage_without_test_rows_is_labelled_val(tmp_path) -> None:
    _cab_run(tmp_path, "progal", 0)
    (tmp_path / "eval/cab/progal/seed0_test.json").unlink()
    assert {c["split"] for c in cab_curves(tmp_path, ["progal"], ANY)} == {"val"}


def _retrieval_doc(sha: str, recall: float) -> dict:
    rows = [
        {"negatives": "marginal", "n": n, "k": k, "queries": 50, "recall": recall}
        for k, n in ((1, 8), (5, 8), (1, 16), (1, 32))
    ]
    rows.append({"negatives": "hard (in-scene, N=4)", "n": 4, "k": 1, "queries": 9, "recall": 1.0})
    return {
        "policy": "progal",
        "checkpoint_sha256": sha * 32,
        "config_hash": "x",
        "split": "validation",
        "rows": rows,
    }


def test_retrieval_reads_own_and_other_checkpoints_with_wilson_over_queries(tmp_path) -> None:
    folder = tmp_path / "eval" / "retrieval"
    _write(folder / "progal.json", _retrieval_doc("aa", 0.5))
    _write(folder / f"progal_{'bb' * 6}.json", _retrieval_doc("bb", 0.3))
    _write(folder / "progal_notes.json", _retrieval_doc("cc", 0.9))  # not a checkpoint file
    rows = retrieval_rows(tmp_path, ["progal"], ANY)
    assert {r["checkpoint"] for r in rows} == {"own", f"other ({'bb' * 6})"}
    first = rows[0]
    low, high = proportion_confint(25, 50, method="wilson")
    assert (first["low"], first["high"]) == pytest.approx((low, high))
    assert first["split"] == "validation" and first["cell"] == "N=8 R@1"
    table = core_table(rows, [], ["progal", "base_vla", "no_gsm", "base_oft"])
    assert table[0]["N=32 R@1"] == 0.5 and table[0]["paper_row"] == CORE_PAPER_ROWS["progal"]
    assert table[1]["retrieval"] == "not in the retrieval plan (evaluation/plan.py)"
    assert table[1]["N=8 R@1"] is None and table[1]["paper_row"] == "OpenVLA"
    assert table[2]["retrieval"].startswith("not applicable")  # no_gsm: SACA over patches
    assert table[3]["retrieval"].startswith("not applicable: no entity scores")


def _li_file(root, variant: str, seed: int, classes: list[tuple[str, ...]]) -> dict:
    probes = [SceneProbe("simple", 500_000 + i, ("a", "b"), c) for i, c in enumerate(classes)]
    row = lambda_index(probes, 2)
    doc = {
        "policy": variant,
        "split": "evaluation",
        "table": [row],
        "probes": {"simple": [asdict(p) for p in probes]},
    }
    _write(root / "eval/language_ignorance/evaluation" / variant / f"seed{seed}.json", doc)
    return row


def test_li_pooled_over_one_seed_is_that_files_row(tmp_path) -> None:
    row = _li_file(tmp_path, "progal", 0, [("sector0", "sector4"), ("still", "still")] * 3)
    (pooled,) = li_pooled(li_files(tmp_path, ["progal"], want=ANY))
    assert pooled["lambda"] == pytest.approx(row["lambda"]) and pooled["type"] == "simple"
    assert (pooled["low"], pooled["high"]) == pytest.approx((row["low"], row["high"]))
    (seed_row,) = li_per_seed(li_files(tmp_path, ["progal"], want=ANY))
    assert seed_row["lambda"] == row["lambda"] and seed_row["scenes"] == 6


def test_li_pooled_over_seeds_pools_their_scenes(tmp_path) -> None:
    _li_file(tmp_path, "progal", 0, [("sector0", "sector4")] * 4)  # Lambda 0
    _li_file(tmp_path, "progal", 1, [("still", "still")] * 2)  # Lambda 1
    (pooled,) = li_pooled(li_files(tmp_path, ["progal"], want=Expected(None, None, (0, 1))))
    assert pooled["scenes"] == 6 and pooled["lambda"] == pytest.approx(2 / 6)
    assert pooled["seeds"] == "0, 1" and pooled["low"] <= 2 / 6 <= pooled["high"]
    table = core_table([], [pooled], ["progal"])
    assert table[0]["LI Simple"] == pytest.approx(2 / 6) and table[0]["LI Spatial"] is None


def test_nominal_success_pools_suites_and_seeds_and_names_the_split(tmp_path) -> None:
    for seed, (k, n) in enumerate([(1, 4), (3, 4)]):
        _write(
            tmp_path / f"rollouts/cond_L/seed{seed}/object.json",
            {
                "variant": "cond_L",
                "seed": seed,
                "split": "evaluation",
                "successes": k,
                "n": n,
                "rate": k / n,
                "episodes": [{"success": i < k} for i in range(n)],
            },
        )
    (row,) = nominal_success(tmp_path, ["cond_L"], Expected(None, None, (0, 1)))
    assert (row["successes"], row["n"], row["split"], row["seeds"]) == (4, 8, "evaluation", "0, 1")
    assert (row["low"], row["high"]) == pytest.approx(proportion_confint(4, 8, method="wilson"))


def test_ablation_table_orders_variants_says_what_each_changes_and_pools_seeds(tmp_path) -> None:
    """Rows in the ablation order with each variant's config diff; per suite and over the four
    suites the pooled episodes with the Wilson interval; across the two seeds the bootstrap
    and the IQM; a variant without rollouts has its status and no numbers."""
    for seed, k in ((0, 1), (1, 3)):  # 1/4 then 3/4 in each suite
        for suite in ("spatial", "object", "goal", "long"):
            _write(
                tmp_path / f"rollouts/no_gac/seed{seed}/{suite}.json",
                {
                    "seed": seed,
                    "split": "evaluation",
                    "successes": k,
                    "n": 4,
                    "episodes": [{"success": i < k} for i in range(4)],
                },
            )
    want = Expected(None, ("no_gac", "base_oft", "progal"), (0, 1))
    rows = ablation_table(tmp_path, want)
    assert [r["variant"] for r in rows] == ["progal", "no_gac", "base_oft"]
    progal, no_gac, base_oft = rows
    assert progal["config diff"] == "-" and progal["status"].startswith(NOT_YET)
    assert "rate" not in progal
    assert (no_gac["against"], no_gac["config diff"]) == ("progal", "gac_weight: 0.1 -> 0.0")
    assert (no_gac["successes"], no_gac["n"], no_gac["split"]) == (16, 32, "evaluation")
    assert no_gac["spatial rate"] == 0.5 and no_gac["spatial n"] == 8
    assert (no_gac["low"], no_gac["high"]) == pytest.approx(
        proportion_confint(16, 32, method="wilson")
    )
    # the eight (seed, suite) rates are four 0.25 and four 0.75: their IQM is 0.5, and
    # resampling seeds within suites keeps the mean within [0.25, 0.75]
    assert no_gac["iqm"] == pytest.approx(0.5)
    assert 0.25 <= no_gac["seed_low"] < 0.5 < no_gac["seed_high"] <= 0.75
    assert base_oft["against"] == "base_oft" and base_oft["config diff"] == "-"


def test_latency_rows_name_the_machine_and_the_papers_column(tmp_path) -> None:
    table = [
        {"component": "detector", "value": 4.0, "unit": "ms/frame"},
        {"component": "render", "value": 2.0, "unit": "ms/frame"},
        {"component": "fps (render + agent)", "value": 50.0, "unit": "frames/s"},
    ]
    _write(
        tmp_path / "eval/latency/progal.json",
        {"policy": "progal", "machine": "a CPU", "episodes": 3, "table": table},
    )
    rows = latency_rows(tmp_path, ["progal"], ANY)
    assert [(r["component"], r["paper_column"]) for r in rows] == [
        ("detector", "Detector"),
        ("render", ""),
        ("fps (render + agent)", "FPS"),
    ]
    assert {r["machine"] for r in rows} == {"a CPU"} and rows[0]["status"] == EVALUATED


def test_the_paper_rows_named_here_are_rows_of_the_papers_tables() -> None:
    assert set(CAB_PAPER_ROWS.values()) == set(R.rows(R.CAB))
    assert set(CORE_PAPER_ROWS.values()) == set(R.rows(R.CORE))
    assert set(LATENCY_PAPER_COLUMNS.values()) - {"FPS"} <= {c.column for c in R.LATENCY_TABLE}
    (ours,) = [r for r in reported_rows(R.CAB) if r["row"] == "ProGAL-VLA (Ours)"]
    assert ours["AUROC"] == R.value(R.CAB, "ProGAL-VLA (Ours)", "AUROC")
    assert ours["source"] == "reported (paper)" and not math.isnan(ours["Total"])
