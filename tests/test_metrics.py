"""Each metric against a case computed by hand (SPEC section 6)."""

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
    tied = np.zeros((4000, 8))
    assert M.recall_at_k(tied, np.zeros(4000, int), k=1) == pytest.approx(1 / 8, abs=0.02)


def test_bad_labels_raise() -> None:
    with pytest.raises(ValueError, match="labels must be"):
        M.auroc(np.array([0, 2]), np.array([0.1, 0.2]))
