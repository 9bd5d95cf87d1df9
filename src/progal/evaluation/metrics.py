"""Metrics with the definitions fixed in SPEC section 6, each checked by a hand-computed test.

Conventions (SPEC section 6): for ambiguity detection the positive class is *ambiguous* and
the score grows with ambiguity (SACA entropy H_t, or the Base VLA's action-token entropy).
Library functions are used where they are right; FACTS.md lists the traps avoided here
(trapezoid AUPR, binary ECE, FPR@95 with ``drop_intermediate``, Recall@K ties, BCa on 20/20).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from sklearn.metrics import average_precision_score, roc_auc_score, roc_curve
from statsmodels.stats.proportion import proportion_confint

ECE_BINS = 15


@dataclass(frozen=True)
class Rate:
    """A success rate with its Wilson 95% interval (per cell; SPEC section 6)."""

    successes: int
    n: int
    low: float
    high: float

    @property
    def rate(self) -> float:
        return self.successes / self.n if self.n else float("nan")

    def __str__(self) -> str:
        return f"{100 * self.rate:.1f} [{100 * self.low:.1f}, {100 * self.high:.1f}]"


def wilson(successes: int, n: int, alpha: float = 0.05) -> Rate:
    """Wilson score interval; well defined at 0/n and n/n (unlike BCa, FACTS.md)."""
    if n == 0:
        return Rate(0, 0, float("nan"), float("nan"))
    low, high = proportion_confint(successes, n, alpha=alpha, method="wilson")
    return Rate(int(successes), int(n), float(low), float(high))


def _check_binary(y: np.ndarray, score: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    y = np.asarray(y).astype(int).ravel()
    score = np.asarray(score, dtype=float).ravel()
    if y.shape != score.shape:
        raise ValueError(f"labels {y.shape} and scores {score.shape} differ in shape")
    if set(np.unique(y)) - {0, 1}:
        raise ValueError("labels must be 0 (unambiguous) or 1 (ambiguous)")
    return y, score


def auroc(y: np.ndarray, score: np.ndarray) -> float:
    y, score = _check_binary(y, score)
    return float(roc_auc_score(y, score))


def aupr(y: np.ndarray, score: np.ndarray) -> float:
    """Average precision (step-wise), not the trapezoid area (FACTS.md)."""
    y, score = _check_binary(y, score)
    return float(average_precision_score(y, score))


def fpr_at_95(y: np.ndarray, score: np.ndarray, tpr_level: float = 0.95) -> float:
    """FPR at the first threshold whose TPR >= 0.95 (all thresholds kept, ties exact)."""
    y, score = _check_binary(y, score)
    fpr, tpr, _ = roc_curve(y, score, drop_intermediate=False)
    return float(fpr[np.argmax(tpr >= tpr_level)])


def ece_percent(y: np.ndarray, p_ambiguous: np.ndarray, n_bins: int = ECE_BINS) -> float:
    """Top-label ECE of a two-class prediction, in percent, over ``n_bins`` equal-width bins.

    The prediction is "ambiguous" when p >= 0.5; its confidence is max(p, 1 - p). This is the
    top-label ECE of SPEC section 6, not the calibration of p(positive) that binary ECE
    functions in torchmetrics/netcal measure (FACTS.md: 15.7% against 2.8% on one test).
    """
    y, p = _check_binary(y, p_ambiguous)
    if np.any((p < 0) | (p > 1)):
        raise ValueError("probabilities must lie in [0, 1]")
    pred = (p >= 0.5).astype(int)
    conf = np.maximum(p, 1 - p)
    correct = (pred == y).astype(float)
    bins = np.minimum((conf * n_bins).astype(int), n_bins - 1)
    ece = 0.0
    for b in np.unique(bins):
        m = bins == b
        ece += m.mean() * abs(correct[m].mean() - conf[m].mean())
    return float(100 * ece)


def risk_coverage(confidence: np.ndarray, loss: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Selective risk against coverage when acting on the most confident inputs first.

    Returns (coverage, risk) at every distinct confidence threshold (ties enter together).
    ``loss`` is 1 for a failed decision, 0 for a correct one.
    """
    conf = np.asarray(confidence, dtype=float).ravel()
    loss = np.asarray(loss, dtype=float).ravel()
    order = np.argsort(-conf, kind="stable")
    conf, loss = conf[order], loss[order]
    cum = np.cumsum(loss)
    ends = np.r_[np.nonzero(np.diff(conf))[0], len(conf) - 1]  # last index of each tie group
    k = ends + 1
    return k / len(conf), cum[ends] / k


def aurc(confidence: np.ndarray, loss: np.ndarray) -> float:
    """Area under the risk-coverage curve (step-wise over the tie-group thresholds)."""
    cov, risk = risk_coverage(confidence, loss)
    widths = np.diff(np.r_[0.0, cov])
    return float(np.sum(widths * risk))


def coverage_at_risk(confidence: np.ndarray, loss: np.ndarray, max_risk: float = 0.05) -> float:
    """Cov@95: the largest coverage whose selective risk is <= ``max_risk`` (0 if none)."""
    cov, risk = risk_coverage(confidence, loss)
    ok = risk <= max_risk + 1e-12
    return float(cov[ok].max()) if ok.any() else 0.0


def recall_at_k(scores: np.ndarray, positive: np.ndarray, k: int, seed: int = 0) -> float:
    """Recall@K over candidate sets: ``scores`` is (queries, N), ``positive`` the true column.

    Ties are broken at random (seeded) so that all-tied scores score at chance, k/N
    (FACTS.md: torchmetrics' RetrievalRecall drops non-positive logits; ties need a rule).
    """
    scores = np.asarray(scores, dtype=float)
    positive = np.asarray(positive, dtype=int)
    rng = np.random.default_rng(seed)
    jitter = rng.random(scores.shape)
    # rank = number of candidates strictly better, plus tied ones that win the coin flip
    pos_score = scores[np.arange(len(scores)), positive][:, None]
    pos_jit = jitter[np.arange(len(scores)), positive][:, None]
    better = (scores > pos_score) | ((scores == pos_score) & (jitter > pos_jit))
    rank = better.sum(axis=1)
    return float(np.mean(rank < k))


MetricFn = Callable[[np.ndarray, np.ndarray], float]

#: The CAB detection metrics by name (SPEC section 6), so tables and tests iterate over them.
DETECTION_METRICS: dict[str, MetricFn] = {
    "AUROC": auroc,
    "AUPR": aupr,
    "FPR@95": fpr_at_95,
}
