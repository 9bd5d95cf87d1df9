"""The paper's reported numbers, their audit and the claims' verdict rule.

The transcription test reads the paper's LaTeX source only when ``PROGAL_PAPER_TEX`` names it
(the repository does not ship or need the paper); everything else runs on the stored numbers
and on small hand-made tables.
"""

from __future__ import annotations

import csv
import json
import math
import os
from pathlib import Path

import pytest

from progal.reporting import audit as A
from progal.reporting import claims as C
from progal.reporting import reported as R

# ------------------------------------------------------------------------------ reported.py


def test_half_unit_is_half_the_last_printed_digit():
    assert R.cell(R.CAB, "OpenVLA", "ECE").half_unit == pytest.approx(0.05)
    assert R.cell(R.CAB, "OpenVLA", "AUROC").half_unit == pytest.approx(0.005)
    assert R.cell(R.CAB_STATS, "Instructions", "total").half_unit == pytest.approx(0.5)
    word = R.cell(R.LIBERO, R.OURS_LIBERO, "columns with the best score", "text")
    assert word.half_unit == 0.0


def test_entries_are_typed_reported_and_complete():
    assert all(r.status == "reported" for r in R.ALL)
    assert all(float(r.printed) == r.value for r in R.ALL if r.printed[0].isdigit())
    assert len(R.rows(R.LIBERO)) == 12 and len(R.cells(R.LIBERO)) == 12 * 8
    assert len(R.cells(R.CAB)) == 4 * 8
    assert len(R.cells(R.CORE)) == 4 * 7
    assert len(R.cells(R.BREAKDOWN)) == 3 * 4 and len(R.cells(R.FAILURE)) == 3 * 4
    with pytest.raises(KeyError):
        R.cell(R.CAB, "nobody", "AUROC")


PAPER = os.environ.get("PROGAL_PAPER_TEX")


@pytest.mark.skipif(
    not PAPER or not Path(PAPER).is_file(), reason="set PROGAL_PAPER_TEX to the paper's source"
)
def test_every_entry_is_on_its_latex_line():
    lines = Path(PAPER).read_text().splitlines()
    for r in R.ALL:
        line = lines[r.line - 1].replace("{,}", "")
        assert r.printed in line, (r, line)
        if r.where == "table" and r.table != R.LATENCY:
            # bold cells are printed \textbf{value}; the others are not
            assert (("\\textbf{" + r.printed) in line) == r.bold, (r, line)
    # spot checks, written out
    assert "93.2" in lines[392 - 1] and "ProGAL-VLA" in lines[392 - 1]
    assert "14.3" in lines[423 - 1] and "OpenVLA" in lines[423 - 1]
    assert "10.31 FPS" in lines[460 - 1]
    assert "107.5" in lines[496 - 1] and "9.31 FPS" in lines[496 - 1]


# -------------------------------------------------------------------------- audit arithmetic


def test_cab_total_reading_a_by_hand():
    # a hand-made row: every term 0.5 after normalisation, so Total = 0.5
    values = {
        "AUROC": 0.5,
        "AUPR": 0.5,
        "ECE": 50.0,
        "Cov@95": 0.5,
        "FPR@95": 0.5,
        "Clar@Ambig": 0.5,
        "Unambig SR": 0.5,
    }
    halves = {c: 0.005 for c in values} | {"ECE": 0.05}
    total, tol = A.cab_total_under(values, halves, A.CAB_READINGS["A (all 7 normalized)"])
    assert total == pytest.approx(0.5)
    assert tol == pytest.approx((6 * 0.005 + 0.0005) / 7)
    # the paper's OpenVLA row, by hand: (.52 + .49 + .857 + .31 + .28 + .09 + .74) / 7
    values = {c: R.value(R.CAB, "OpenVLA", c) for c in R.CAB_COLUMNS}
    total, _ = A.cab_total_under(values, halves, A.CAB_READINGS["A (all 7 normalized)"])
    assert total == pytest.approx(3.287 / 7)


def test_cab_reading_a_is_the_evaluators_total():
    from progal.evaluation.metrics import cab_total

    names = dict(
        zip(
            R.CAB_COLUMNS,
            (
                "auroc",
                "aupr",
                "ece_percent",
                "cov_at_95",
                "fpr_at_95",
                "clar_at_ambig",
                "unambig_sr",
            ),
            strict=True,
        )
    )
    for row in R.rows(R.CAB):
        values = {c: R.value(R.CAB, row, c) for c in R.CAB_COLUMNS}
        ours, _ = A.cab_total_under(
            values, dict.fromkeys(values, 0.0), A.CAB_READINGS["A (all 7 normalized)"]
        )
        assert ours == pytest.approx(cab_total({names[c]: v for c, v in values.items()}))


def test_cab_total_rows_which_agree():
    rows = {r.check: r for r in A.check_cab_total()}
    reading = "A (all 7 normalized)"
    assert rows[f"CAB Total, OpenVLA, reading {reading}"].agrees
    for row in ("ProGAL (w/o L_GAC)", "ProGAL (entropy-only)", "ProGAL-VLA (Ours)"):
        assert not rows[f"CAB Total, {row}, reading {reading}"].agrees
    assert not A.check_cab_total_any_reading().agrees


def test_tolerance_handling():
    assert A._close(0.4696, 0.47, 0.005 + 0.0043)
    assert not A._close(0.656, 0.64, 0.00936)
    assert A._close(1.0, 1.1, 0.1)  # the boundary counts as agreeing
    # a latency table made by hand: 1.0 + 2.0 = 3.1 agrees within 3 x 0.05 = 0.15, 3.2 does not
    parts = [
        R.Reported("t", "mean", c, v, p, "ms", 1)
        for c, v, p in (("a", 1.0, "1.0"), ("b", 2.0, "2.0"))
    ]
    tol = sum(p.half_unit for p in parts) + 0.05
    assert A._close(sum(p.value for p in parts), 3.1, tol)
    assert not A._close(sum(p.value for p in parts), 3.2, tol)


def test_latency_checks():
    by = {
        r.check: r
        for r in A.audit_table(
            [
                lambda: A.check_latency_sum("mean"),
                lambda: A.check_latency_sum("sd"),
                A.check_latency_sd_independent,
                A.check_latency_fps,
            ]
        )
    }
    assert by["latency: sum of component means = Total mean"].agrees
    assert by["latency: sum of component means = Total mean"].expected == pytest.approx(96.4)
    assert by["latency: sum of component sds = Total sd"].agrees
    assert not by["latency: total SD if components were independent (root sum of squares)"].agrees
    fps = by["latency: caption FPS = 1000 / table Total mean"]
    assert fps.expected == pytest.approx(1000 / 96.4, abs=1e-4) and not fps.agrees
    assert by["latency: text FPS = 1000 / text total mean"].agrees
    assert not by["latency: caption FPS = text FPS"].agrees


def test_breakdown_mean_and_bounds():
    by = {r.check: r for r in A.check_breakdown()}
    assert by["breakdown: OpenVLA Robot = mean of Joint Drift and Joint Jitter"].agrees
    assert by["breakdown: ProGAL-VLA (Ours) Robot = mean of Joint Drift and Joint Jitter"].agrees
    assert not by[
        "breakdown: ProGAL-VLA (Ours) Camera within [Viewpoint Shift and FOV Change]"
    ].agrees


def test_libero_total_mean_and_micro():
    rows = A.check_libero_total_mean()
    agreeing = [r.check for r in rows[:-1] if r.agrees]
    assert agreeing == ["LIBERO-Plus Total, ProGAL-VLA (Ours) = mean of the 7 dimensions"]
    assert not A.check_libero_total_micro().agrees


def test_li_factor_and_counts():
    by = {r.check: r for r in A.check_li_factor()}
    assert not by["language ignorance: OpenVLA / ProGAL (LI Simple) within 3x-4x"].agrees
    assert by["language ignorance: OpenVLA / ProGAL (LI Spatial) within 3x-4x"].agrees
    assert by["language ignorance: OpenVLA / ProGAL (LI Relational) within 3x-4x"].agrees
    six = next(r for r in A.check_best_columns() if "six of eight" in r.check)
    assert six.expected.startswith("5 ") and not six.agrees


def test_cab_stats_and_failure_sums():
    assert all(r.agrees for r in A.check_cab_stats())
    assert all(r.agrees for r in A.check_failure_sums())
    assert A.check_text_quotes()[0].agrees


def test_write_audit(tmp_path):
    csv_path, json_path = A.write_audit(tmp_path / "audit")
    rows = list(csv.DictReader(csv_path.open()))
    data = json.loads(json_path.read_text())
    assert len(rows) == data["n_checks"] == len(A.audit_table())
    assert set(rows[0]) == set(A.FIELDS)
    assert data["n_disagree"] == sum(r["agrees"] == "False" for r in rows) > 0
    assert any("pi_fast inputs" in r["check"] and r["agrees"] == "False" for r in rows)


# ------------------------------------------------------------------------------ the verdict


def _claim(value: float | None, kind: C.Kind = "difference", direction: int = 1) -> C.Claim:
    return C.Claim("x", "test", "t", "tab", "m", "ours", "base", value, kind, direction)


@pytest.mark.parametrize(
    ("paper", "ours", "interval", "expected"),
    [
        (10.0, 9.0, (8.0, 11.0), "replicates"),  # interval contains the paper's value
        (10.0, 25.0, (8.0, 40.0), "replicates"),  # ... even with a point beyond twice
        (10.0, 4.0, (-1.0, 12.0), "inconclusive at this n"),  # holds the paper's value and 0
        (10.0, 6.0, (5.0, 7.0), "replicates"),  # >= half, excludes zero
        (10.0, 5.0, (4.0, 6.0), "replicates"),  # exactly half
        (10.0, 20.0, (19.0, 21.0), "replicates"),  # exactly twice
        (10.0, 25.0, (22.0, 28.0), "exceeds"),  # beyond twice, interval above the paper's
        (5.9, 49.9, (45.1, 54.3), "exceeds"),  # total-vs-oft+ as the old rule read it
        (10.0, 3.0, (1.0, 4.0), "direction only"),  # same sign, below half
        (10.0, 3.0, (-1.0, 7.0), "does not replicate"),  # holds zero, not the paper's value
        (10.0, -3.0, (-4.0, -1.0), "does not replicate"),  # opposite sign
        (-0.5, -0.4, (-0.45, -0.3), "replicates"),  # lower is better, >= half
        (-0.5, -0.1, (-0.15, -0.05), "direction only"),
        (-0.5, -1.5, (-1.8, -1.2), "exceeds"),
        (10.0, None, None, "not testable here"),
        (10.0, 9.0, None, "not testable here"),  # no interval
    ],
)
def test_verdict_difference(paper, ours, interval, expected):
    assert C.verdict(_claim(paper), ours, interval) == expected


def _nominal(successes: int, n: int = 120) -> dict:
    return {"variant": "base", "successes": successes, "n": n, "rate": successes / n}


def test_a_comparison_against_a_model_that_fails_nominally_is_not_testable():
    claim = _claim(5.9)
    assert C.verdict(claim, 49.9, (45.1, 54.3), _nominal(0)) == C.BASELINE_FAILS
    assert C.verdict(claim, 5.0, (4.0, 6.0), _nominal(59)) == C.BASELINE_FAILS  # 49.2%
    assert C.verdict(claim, 5.0, (4.0, 6.0), _nominal(60)) == "replicates"  # 50%: judged
    assert C.verdict(claim, 5.0, (4.0, 6.0), None) == "replicates"  # unknown: not gated
    why = C.decide(claim, 49.9, (45.1, 54.3), _nominal(0))[1]
    assert "0/120" in why and "below 50%" in why
    # whatever the interval says: an inconclusive or an opposite one is not testable either
    assert C.verdict(claim, -3.0, (-4.0, -1.0), _nominal(10)) == C.BASELINE_FAILS
    # no value is still "not testable here", and a level has no reference to gate
    assert C.verdict(claim, None, None, _nominal(0)) == "not testable here"
    assert C.verdict(_claim(85.5, "level"), 86.0, (80.0, 90.0), _nominal(0)) == "replicates"


def test_verdict_ratio_is_on_the_log_scale():
    claim = _claim(4.0, "ratio", -1)
    assert C.verdict(claim, 3.0, (2.5, 3.5)) == "replicates"  # log 3 >= log(4) / 2
    assert C.verdict(claim, 2.0, (1.8, 2.2)) == "replicates"  # log 2 = log(4) / 2
    assert C.verdict(claim, 1.5, (1.2, 1.8)) == "direction only"
    assert C.verdict(claim, 10.0, (8.0, 12.0)) == "replicates"  # log 10 < 2 log 4 = log 16
    assert C.verdict(claim, 20.0, (18.0, 22.0)) == "exceeds"  # log 20 > log 16
    assert C.verdict(claim, 1.1, (0.9, 1.3)) == "does not replicate"  # holds 1, not 4
    assert C.verdict(claim, 2.0, (0.9, 5.0)) == "inconclusive at this n"
    assert C.verdict(claim, 0.8, (0.7, 0.9)) == "does not replicate"
    with pytest.raises(ValueError):
        C.verdict(claim, 1.0, (0.0, 2.0))


def test_verdict_non_inferiority_and_direction():
    ni = _claim(0.15, "non_inferiority")
    assert C.verdict(ni, 0.0, (-0.04, 0.04)) == "replicates"
    assert C.verdict(ni, -0.02, (-0.08, 0.04)) == "inconclusive at this n"
    assert C.verdict(ni, -0.1, (-0.15, -0.06)) == "does not replicate"
    up = _claim(None, "direction", 1)
    assert C.verdict(up, 0.1, (0.05, 0.15)) == "replicates"
    assert C.verdict(up, 0.1, (-0.05, 0.25)) == "inconclusive at this n"
    assert C.verdict(up, -0.1, (-0.2, -0.05)) == "does not replicate"
    down = _claim(None, "direction", -1)
    assert C.verdict(down, -0.1, (-0.2, -0.01)) == "replicates"


def test_verdict_of_an_absolute_level():
    total = _claim(85.5, "level", 1)  # higher is better: Total 85.5 points
    assert C.verdict(total, 50.4, (45.1, 54.3)) == "does not replicate"
    assert C.verdict(total, 86.0, (80.0, 90.0)) == "replicates"
    assert C.verdict(total, 95.0, (92.0, 98.0)) == "exceeds"
    lam = _claim(0.08, "level", -1)  # lower is better: Lambda 0.08
    assert C.verdict(lam, 0.14, (0.11, 0.16)) == "does not replicate"
    assert C.verdict(lam, 0.05, (0.03, 0.07)) == "exceeds"
    assert C.BY_ID["level-total"].paper_value == pytest.approx(85.5)
    assert C.BY_ID["level-camera"].paper_value == pytest.approx(93.2)
    groups = {c.id: c.group for c in C.CLAIMS}
    assert groups["level-total"] == groups["latency-total"] == "absolute level"
    assert groups["total-vs-oft+"] == groups["cab-auroc-vs-openvla"] == "against baselines"
    assert groups["li-simple-vs-no-gac"] == groups["cab-aupr-vs-chance"] == "within ProGAL"


def test_verdict_rejects_a_value_outside_its_interval():
    with pytest.raises(ValueError):
        C.verdict(_claim(1.0), 2.0, (0.0, 1.0))


def test_claims_from_the_reported_cells_and_the_table(tmp_path):
    assert C.BY_ID["robot-vs-oft+"].paper_value == pytest.approx(71.5 - 30.3)
    assert C.BY_ID["cab-fpr95-vs-openvla"].paper_value == pytest.approx(0.18 - 0.72)
    assert C.BY_ID["li-factor-simple"].paper_value == pytest.approx(0.36 / 0.08)
    assert C.verdict(C.BY_ID["latency-total"], 90.0, (80.0, 100.0)) == "not testable here"

    rows = C.claims_table({"recall1-n8-vs-no-gac": {"value": 0.1, "interval": [0.05, 0.15]}})
    by = {r.claim: r for r in rows}
    assert by["recall1-n8-vs-no-gac"].verdict == "replicates"  # 0.1 >= 0.14 / 2
    assert by["recall1-n8-vs-no-gac"].group == "within ProGAL"
    failing = {"value": 0.1, "interval": [0.05, 0.15], "reference_nominal": _nominal(37)}
    row = C.claims_table({"recall1-n8-vs-no-gac": failing})[
        [c.id for c in C.CLAIMS].index("recall1-n8-vs-no-gac")
    ]
    assert (row.verdict, row.reference_nominal) == (C.BASELINE_FAILS, pytest.approx(37 / 120))
    assert all(r.verdict == "not testable here" for r in rows if r.claim != "recall1-n8-vs-no-gac")
    with pytest.raises(KeyError):
        C.claims_table({"no-such-claim": (1.0, (0.0, 2.0))})

    ours = tmp_path / "ours.json"
    ours.write_text(json.dumps({"cab-auroc-vs-no-gac": {"value": 0.02, "interval": [-0.01, 0.05]}}))
    loaded = C.load_ours(ours)
    assert loaded["cab-auroc-vs-no-gac"].interval == (-0.01, 0.05)
    assert C.load_ours(tmp_path / "absent.json") == {}
    csv_path, json_path = C.write_claims(tmp_path / "claims", C.claims_table(loaded))
    data = json.loads(json_path.read_text())
    assert data["counts"]["does not replicate"] == 1
    assert (
        sum(data["counts"].values()) == len(C.CLAIMS) == len(list(csv.DictReader(csv_path.open())))
    )
    assert not math.isnan(data["rule"]["replicate_fraction"])
    assert data["rule"]["nominal_floor"] == 0.5 and data["rule"]["exceed_factor"] == 2.0
    by_group = data["counts_by_group"]
    assert by_group["within ProGAL"]["does not replicate"] == 1
    assert sum(sum(by_group[g].values()) for g in C.GROUPS) == len(C.CLAIMS)
