"""Selective prediction with H_t (progal.theory.selective) on synthetic records and files."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest

from progal.evaluation.metrics import aurc, cab_metrics
from progal.theory import selective as S


def ranked(n: int = 40, errors: int = 10) -> tuple[np.ndarray, np.ndarray]:
    """Records whose errors are the last ``errors`` ones, scores rising with the index."""
    error = np.r_[np.zeros(n - errors, int), np.ones(errors, int)]
    return np.arange(n, dtype=float), error


def test_perfect_ranking_reaches_the_oracle_and_holds():
    u, e = ranked()
    res = S.selective(u, e, n_boot=500)
    assert res["aurc"] == res["aurc_oracle"] and res["e_aurc"] == 0
    assert res["gap_closed"] == 1 and res["reaches_oracle"]
    assert res["ci95_hi"] < 0 and res["verdict"] == S.HOLDS


def test_oracle_is_a_strict_order_not_two_tie_groups():
    """n=4, 2 errors: the oracle keeps one record at a time, risk 0, 0, 1/3, 1/2 (AURC 5/24);
    with the errors as one tie group it would be (1/2) * (1/2) = 1/4."""
    e = np.array([0, 1, 0, 1])
    res = S.selective(np.array([0.0, 3.0, 1.0, 2.0]), e, n_boot=50)
    assert res["aurc_oracle"] == pytest.approx(5 / 24, abs=1e-6)
    assert res["aurc"] == res["aurc_oracle"]


def test_uninformative_score_is_random_and_inconclusive():
    e = np.r_[np.zeros(30, int), np.ones(10, int)]
    constant = S.selective(np.zeros(40), e, n_boot=500)
    assert constant["aurc"] == constant["aurc_random"] == 0.25
    assert constant["verdict"] == S.INCONCLUSIVE and not constant["reaches_oracle"]
    noise = S.selective(np.random.default_rng(3).random(40), e, n_boot=500)
    assert noise["ci95_lo"] < 0 < noise["ci95_hi"] and noise["verdict"] == S.INCONCLUSIVE


def test_inverted_score_fails():
    u, e = ranked()
    res = S.selective(-u, e, n_boot=500)
    assert res["aurc"] > res["aurc_random"] and res["ci95_lo"] > 0
    assert res["verdict"] == S.FAILS and res["gap_closed"] < 0


@pytest.mark.parametrize(("errors", "area"), [(0, 0.0), (8, 1.0)])
def test_no_errors_or_only_errors_are_undefined(errors, area):
    e = np.r_[np.zeros(8 - errors, int), np.ones(errors, int)]
    res = S.selective(np.arange(8.0), e, n_boot=50)
    assert res["aurc"] == res["aurc_oracle"] == res["aurc_random"] == area
    assert res["verdict"] == S.UNDEFINED and res["gap_closed"] is None


def test_random_abstention_expects_the_error_rate():
    """Averaged over every strict order of 6 records, the AURC is the error rate exactly;
    a constant score (one tie group) has that AURC too."""
    e = np.array([1, 0, 0, 1, 0, 0])
    areas = [aurc(-np.array(p, float), e) for p in itertools.permutations(range(6))]
    assert np.mean(areas) == pytest.approx(e.mean(), abs=1e-12)
    assert aurc(np.zeros(6), e) == pytest.approx(e.mean())


def test_ties_enter_together_whatever_the_record_order():
    """Errors tied with each other: the step after the tie group spans its width
    (AURC 1/4 > the oracle's 5/24), and reordering the records changes nothing."""
    u, e = np.array([0.0, 0.0, 1.0, 1.0]), np.array([0, 0, 1, 1])
    res = S.selective(u, e, n_boot=50)
    assert res["aurc"] == 0.25 and res["e_aurc"] == pytest.approx(0.25 - 5 / 24, abs=1e-6)
    flipped = S.selective(u[::-1], e[::-1], n_boot=50)
    assert flipped["aurc"] == res["aurc"]
    assert res["curves"]["score"] == {
        "coverage": [0.5, 1.0],
        "risk": [0.0, 0.5],
        "threshold": [0.0, 1.0],
    }


def test_verdict_rule():
    assert S.verdict(-0.3, -0.01, 3, 12) == S.HOLDS
    assert S.verdict(0.01, 0.3, 3, 12) == S.FAILS
    assert S.verdict(-0.3, 0.0, 3, 12) == S.INCONCLUSIVE
    assert S.verdict(-0.3, -0.1, 0, 12) == S.UNDEFINED


def cab_row(i: int, entropy, correct: int, ambiguous=False, refused=False, margin=0.5) -> dict:
    return {
        "id": f"cab-val-00-{i:02d}",
        "ambiguous": ambiguous,
        "planner_refused": refused,
        "score": entropy,
        "entropy": entropy,
        "margin": margin,
        "correct": correct,
    }


def write_cab(root, rows, sub="progal/other/abc123", name="seed0_val.json"):
    path = root / "eval" / "cab" / sub / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"policy": "progal", "rows": rows}))
    return path


def test_cab_errors_refusals_and_the_table_aurc(tmp_path):
    """An ambiguous instruction is an error, a refusal is abstained first, and the AURC is the
    CAB table's (cab_metrics) on the same rows."""
    rows = [
        cab_row(0, 0.1, 1),
        cab_row(1, 0.5, 0),
        cab_row(2, 0.9, 0, ambiguous=True),
        cab_row(3, None, 0, ambiguous=True, refused=True),
        cab_row(4, 0.2, 1),
    ]
    rec = S.cab_records(write_cab(tmp_path, rows))
    assert rec.label == "cab/progal/abc123/seed0/val" and rec.abstained_first == 1
    assert rec.error == [0, 1, 1, 1, 0] and rec.uncertainty[3] == pytest.approx(1.9)
    res = S.selective(rec.uncertainty, rec.error, n_boot=50)
    table = cab_metrics(
        np.array(rec.uncertainty),
        np.array([r["ambiguous"] for r in rows]),
        np.array([r["correct"] for r in rows]),
        threshold=0.5,
    )
    assert res["aurc"] == pytest.approx(table["aurc"], abs=1e-6)
    margin = S.cab_records(write_cab(tmp_path, rows), score="margin")
    assert margin.uncertainty[0] == -0.5  # abstain where the margin is lowest


def test_cli_writes_json_csv_and_provenance(tmp_path, capsys):
    from progal.cli import main
    from progal.utils.io import file_digest

    rows = [cab_row(i, float(i), int(i < 8)) for i in range(12)]
    cab = write_cab(tmp_path, rows)
    episodes = [
        {
            "suite": "object",
            "seed": 2_000_000 + i,
            "success": i % 3 != 0,
            "first_entropy": None if i == 5 else 0.1 * i,
        }
        for i in range(9)
    ]
    ep = tmp_path / "rollouts" / "progal" / "seed0" / "object.json"
    ep.parent.mkdir(parents=True)
    doc = {
        "variant": "progal",
        "seed": 0,
        "split": "validation",
        "checkpoint": "runs/point/policy.pt",
        "episodes": episodes,
    }
    ep.write_text(json.dumps(doc))
    (ep.parent / "object.timing.json").write_text("{}")
    code = main(["theory", "selective", "--results", str(tmp_path), "--boot", "200"])
    doc = json.loads((tmp_path / "theory" / "selective.json").read_text())
    assert code == 0 and doc["check"] == "selective" and doc["git"]["commit"]
    by = {r["records"]: r for r in doc["rows"]}
    assert set(by) == {"cab/progal/abc123/seed0/val", "rollouts/progal/point/seed0/validation"}
    assert by["cab/progal/abc123/seed0/val"]["verdict"] == S.HOLDS
    assert by["rollouts/progal/point/seed0/validation"]["dropped"] == 1
    assert doc["inputs"]["cab/progal/abc123/seed0/val"][0]["sha256"] == file_digest(cab)
    csv = (tmp_path / "theory" / "selective_curves.csv").read_text().splitlines()
    assert csv[0] == "records,curve,coverage,risk,threshold"
    assert len(csv) == 1 + sum(
        len(c["coverage"]) for s in doc["curves"].values() for c in s.values()
    )


def test_lambda_ordering_verdicts_are_the_claims_verdicts() -> None:
    from progal.theory.language import lambda_verdicts

    def row(variant, kind, lam, lo, hi):
        return {"variant": variant, "type": kind, "lambda": lam, "low": lo, "high": hi}

    rows = [
        row("progal", "simple", 0.1, 0.05, 0.15),
        row("base_vla", "simple", 0.5, 0.4, 0.6),
        row("no_gac", "simple", 0.12, 0.08, 0.2),
        row("lang_to_fast", "simple", 0.02, 0.0, 0.04),
        {"variant": "progal", "status": "not evaluated yet"},
    ]
    judged = {
        "li-factor-simple": {"verdict": "not testable: the baseline fails nominally"},
        "li-simple-vs-no-gac": {"verdict": "inconclusive at this n", "value": -0.02},
    }
    got = {r["other"]: r["verdict"] for r in lambda_verdicts(rows, judged)}
    assert got == {
        "base_vla": "not testable: the baseline fails nominally",
        "no_gac": "inconclusive at this n",
        "lang_to_fast": "not testable here",  # the claims gave it no verdict
    }
    assert lambda_verdicts(rows, judged)[1]["effect"] == -0.02
    none = lambda_verdicts(rows[:1], judged, others=("base_vla",))[0]
    assert none["verdict"] == "not evaluated" and none["claim"] == "li-factor-simple"
