"""Each metric against a case computed by hand."""

from __future__ import annotations

import numpy as np
import pytest

from progal.evaluation import metrics as M


def test_wilson_is_defined_at_the_edges() -> None:
    r = M.wilson(20, 20)
    assert r.rate == 1.0 and r.high == pytest.approx(1.0) and 0.8 < r.low < 0.85
    assert M.wilson(0, 10).low == pytest.approx(0.0, abs=1e-12)


def test_auroc_and_aupr_by_hand() -> None:
    y = np.array([0, 0, 1, 1])
    s = np.array([0.1, 0.4, 0.35, 0.8])
    assert M.auroc(y, s) == pytest.approx(0.75)  # 3 of 4 pos-neg pairs ordered right
    # ranks: 0.8(+) 0.4(-) 0.35(+) 0.1(-): AP = (1/1 + 2/3) / 2
    assert M.aupr(y, s) == pytest.approx((1 + 2 / 3) / 2)


def test_fpr_at_95_with_ties() -> None:
    y = np.array([1, 1, 0, 1, 0, 0])
    s = np.array([0.9, 0.5, 0.5, 0.3, 0.2, 0.1])
    # TPR reaches 1 (>= 0.95) only at threshold 0.3, where one negative (0.5) is above
    assert M.fpr_at_95(y, s) == pytest.approx(1 / 3)


def test_ece_top_label_by_hand() -> None:
    y = np.array([1, 0, 1, 0])
    p = np.array([0.9, 0.9, 0.2, 0.2])
    # conf: .9 .9 .8 .8 ; correct: 1 0 0 1 -> bins {.9}: |.5-.9|, {.8}: |.5-.8|
    assert M.ece_percent(y, p) == pytest.approx(100 * (0.5 * 0.4 + 0.5 * 0.3))


def test_risk_coverage_aurc_and_cov95() -> None:
    conf = np.array([0.9, 0.8, 0.7, 0.6])
    loss = np.array([0, 0, 1, 0])
    cov, risk = M.risk_coverage(conf, loss)
    np.testing.assert_allclose(cov, [0.25, 0.5, 0.75, 1.0])
    np.testing.assert_allclose(risk, [0, 0, 1 / 3, 1 / 4])
    assert M.aurc(conf, loss) == pytest.approx(0.25 * (0 + 0 + 1 / 3 + 1 / 4))
    assert M.coverage_at_risk(conf, loss) == pytest.approx(0.5)


def test_risk_coverage_ties_enter_together() -> None:
    cov, risk = M.risk_coverage(np.array([1.0, 1.0, 0.0]), np.array([0, 1, 0]))
    np.testing.assert_allclose(cov, [2 / 3, 1.0])
    np.testing.assert_allclose(risk, [0.5, 1 / 3])


def test_recall_at_k_by_hand_and_ties_at_chance() -> None:
    scores = np.array([[3.0, 1.0, 2.0], [0.0, 5.0, 1.0]])
    assert M.recall_at_k(scores, np.array([0, 2]), k=1) == pytest.approx(0.5)
    assert M.recall_at_k(scores, np.array([0, 2]), k=2) == pytest.approx(1.0)
    tied = np.zeros((5, 8))
    assert M.recall_at_k(tied, np.zeros(5, int), k=1) == pytest.approx(1 / 8)  # exactly k / N
    assert M.recall_at_k(tied, np.zeros(5, int), k=5) == pytest.approx(5 / 8)


def test_recall_at_k_over_candidate_subsets_with_a_tie() -> None:
    # true candidate 2.0 (column 0); its pool: one better (3.0), one tied (2.0), one worse (1.0)
    scores = np.array([[2.0, 3.0, 2.0, 1.0]])
    target = np.array([0])
    # N = 2, one negative drawn (1/3 each): better -> 0, tied -> 1/2 (coin), worse -> 1
    assert M.recall_at_k(scores, target, k=1, n=2) == pytest.approx((0 + 1 / 2 + 1) / 3)
    # N = 3, pairs {better, tied}, {better, worse}, {tied, worse} (1/3 each)
    assert M.recall_at_k(scores, target, k=1, n=3) == pytest.approx((0 + 0 + 1 / 2) / 3)
    assert M.recall_at_k(scores, target, k=2, n=3) == pytest.approx((1 / 2 + 1 + 1) / 3)
    # N = 4, the whole pool: one better, then a coin with the tied one
    assert M.recall_at_k(scores, target, k=1) == pytest.approx(0.0)
    assert M.recall_at_k(scores, target, k=2) == pytest.approx(0.5)
    assert M.recall_at_k(scores, target, k=3) == pytest.approx(1.0)
    # 16 candidates, one better negative: out of 7 drawn from 15 with probability 8/15
    row = np.r_[1.0, 2.0, np.zeros(14)][None]
    assert M.recall_at_k(row, np.array([0]), k=1, n=8) == pytest.approx(8 / 15)
    with pytest.raises(ValueError, match="candidates"):
        M.recall_at_k(scores, target, k=1, n=5)


# Six CAB instructions, one tie across the classes (0.65), sorted by score:
#   score        0.95  0.65  0.65  0.35  0.25  0.05
#   is_ambiguous    1     1     0     1     0     0
#   correct         0     0     1     0     0     1   (acting on an ambiguous one never is)
CAB_SCORE = np.array([0.95, 0.65, 0.65, 0.35, 0.25, 0.05])
CAB_Y = np.array([1, 1, 0, 1, 0, 0])
CAB_CORRECT = np.array([0, 0, 1, 0, 0, 1])


def test_clarify_rates_and_total_by_hand() -> None:
    clarify = (CAB_SCORE >= 0.5).astype(int)  # the first three
    assert M.clar_at_ambig(CAB_Y, clarify) == pytest.approx(2 / 3)  # 0.95, 0.65 of 3 ambiguous
    # unambiguous: 0.65 clarified (fail), 0.25 acts wrongly (fail), 0.05 acts rightly
    assert M.unambig_sr(CAB_Y, CAB_CORRECT, clarify) == pytest.approx(1 / 3)
    perfect = dict.fromkeys(M.CAB_TOTAL_TERMS, 1.0) | {"ece_percent": 0.0, "fpr_at_95": 0.0}
    assert M.cab_total(perfect) == pytest.approx(1.0)
    # the paper's OpenVLA row: (.52 + .49 + .857 + .31 + .28 + .09 + .74) / 7 = 0.47
    openvla = dict(
        auroc=0.52,
        aupr=0.49,
        ece_percent=14.3,
        cov_at_95=0.31,
        fpr_at_95=0.72,
        clar_at_ambig=0.09,
        unambig_sr=0.74,
    )
    assert M.cab_total(openvla) == pytest.approx(3.287 / 7)


def test_cab_metrics_by_hand() -> None:
    m = M.cab_metrics(CAB_SCORE, CAB_Y, CAB_CORRECT)
    assert (m["n"], m["n_ambiguous"]) == (6, 3)
    assert m["prevalence"] == m["aupr_chance"] == pytest.approx(0.5)
    # AUROC: 9 pairs; 0.95 beats 3, 0.65 beats 2 and ties 1 (1/2), 0.35 beats 2: 7.5 / 9
    assert m["auroc"] == pytest.approx(7.5 / 9)
    # AP: thresholds 0.95 (P 1, R 1/3), 0.65 (P 2/3, R 2/3), 0.35 (P 3/4, R 1)
    assert m["aupr"] == pytest.approx((1 + 2 / 3 + 3 / 4) / 3)
    # TPR reaches 1 at 0.35, above which one negative of three (0.65)
    assert m["fpr_at_95"] == pytest.approx(1 / 3)
    # top-label ECE: pred = p >= .5 -> 1 1 1 0 0 0, right 1 1 0 0 1 1, conf .95 .65 .65 .65 .75
    # .95; bins {.95 x2}: |1 - .95|, {.65 x3}: |1/3 - .65|, {.75}: |1 - .75|
    assert m["ece_percent"] == pytest.approx(100 * (2 * 0.05 + 3 * (0.65 - 1 / 3) + 0.25) / 6)
    # acting on the least ambiguous first, loss = 1 - correct: 0.05 (0), 0.25 (1), 0.35 (1),
    # the 0.65 tie together (1, 0), 0.95 (1): coverage 1/6 2/6 3/6 5/6 1, risk 0 1/2 2/3 3/5 2/3
    assert m["cov_at_95"] == pytest.approx(1 / 6)
    assert m["aurc"] == pytest.approx((0 + 1 / 2 + 2 / 3 + 2 * 3 / 5 + 2 / 3) / 6)
    # probabilities, so the clarify threshold is 1/2 (test above)
    assert m["threshold"] == 0.5
    assert (m["clar_at_ambig"], m["unambig_sr"]) == pytest.approx((2 / 3, 1 / 3))
    terms = [7.5 / 9, 29 / 36, 1 - 13 / 60, 1 / 6, 2 / 3, 2 / 3, 1 / 3]
    assert m["total"] == pytest.approx(np.mean(terms))


def test_cab_metrics_on_raw_scores_leave_calibration_and_clarify_undefined() -> None:
    m = M.cab_metrics(2 * CAB_SCORE, CAB_Y, CAB_CORRECT)  # 1.9 > 1: not a probability
    assert m["auroc"] == pytest.approx(7.5 / 9)  # rank metrics do not change
    assert m["ece_percent"] is m["threshold"] is m["clar_at_ambig"] is m["total"] is None
    m = M.cab_metrics(2 * CAB_SCORE, CAB_Y, CAB_CORRECT, threshold=0.6)  # clarify 1.9 .. 0.7
    assert (m["clar_at_ambig"], m["unambig_sr"], m["total"]) == (1.0, pytest.approx(1 / 3), None)


def test_cab_metrics_reject_a_correct_ambiguous_row() -> None:
    with pytest.raises(ValueError, match="0 on every ambiguous"):
        M.cab_metrics(CAB_SCORE, CAB_Y, np.ones(6))


def test_bad_labels_raise() -> None:
    with pytest.raises(ValueError, match="labels must be"):
        M.auroc(np.array([0, 2]), np.array([0.1, 0.2]))
