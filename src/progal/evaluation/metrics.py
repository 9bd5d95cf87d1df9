"""The evaluation metrics, each checked by a hand-computed test (tests/test_metrics.py).

Conventions: for ambiguity detection on CAB the positive class is *ambiguous* (the event the
clarify gate must catch) and the score grows with ambiguity (SACA entropy H_t, or the Base
VLA's action-token entropy). Library functions are used where they are right; the traps
avoided here: the trapezoid area of the precision-recall curve is not average precision,
binary ECE functions measure the calibration of p(positive) instead of the top-label ECE,
``roc_curve`` drops the thresholds an exact FPR@95 needs unless ``drop_intermediate=False``,
torchmetrics' ``RetrievalRecall`` ignores positives whose logit is <= 0 and Recall@K needs a tie
rule, and BCa bootstrap intervals are undefined at 20/20 successes.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from functools import lru_cache
from math import comb

import numpy as np
from sklearn.metrics import average_precision_score, roc_auc_score, roc_curve
from statsmodels.stats.proportion import proportion_confint

from progal.utils.tables import Count

ECE_BINS = 15


@dataclass(frozen=True)
class Rate(Count):
    """A success rate with its Wilson 95% interval (one per table cell, a
    :class:`progal.utils.tables.Cell`)."""

    low: float
    high: float

    def __str__(self) -> str:
        return f"{100 * self.rate:.1f} [{100 * self.low:.1f}, {100 * self.high:.1f}]"

    def text(self) -> str:
        """The table cell: ``successes/n rate% [low%, high%]``."""
        return f"{super().text()} {self}"

    def fields(self) -> dict[str, int | float]:
        """The cell in ``--json``: the count's fields, then the bounds as shares in [0, 1]."""
        return {**super().fields(), "lo": self.low, "hi": self.high}


def wilson(successes: int, n: int, alpha: float = 0.05) -> Rate:
    """Wilson score interval; well defined at 0/n and n/n (where BCa bootstrap gives NaN)."""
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


def prevalence(y: np.ndarray) -> float:
    """Share of positive (ambiguous) labels: the chance level of AUPR."""
    y, _ = _check_binary(y, np.zeros(np.size(y)))
    return float(y.mean())


def auroc(y: np.ndarray, score: np.ndarray) -> float:
    y, score = _check_binary(y, score)
    return float(roc_auc_score(y, score))


def aupr(y: np.ndarray, score: np.ndarray) -> float:
    """Average precision (step-wise), not the trapezoid area under the PR curve.

    Its chance level is the prevalence of the positive (ambiguous) class, :func:`prevalence`.
    """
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
    top-label ECE, not the calibration of p(positive) that binary ECE functions in
    torchmetrics/netcal measure (on one test those gave 15.7% where the top-label ECE is 2.8%).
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


def recall_at_k(scores: np.ndarray, positive: np.ndarray, k: int, n: int | None = None) -> float:
    """Recall@K with candidate sets of ``n``: the share of queries whose true candidate ranks
    in the top ``k``, in expectation over the random parts of the protocol.

    ``scores`` is (queries, C), ``positive`` the true column of each row. The other C - 1
    columns are the pool of negatives (drawn from the marginal of test entities, so that
    log N - L_GAC is a valid bound); a candidate set of ``n`` (default C) is the true candidate
    plus ``n - 1`` negatives drawn uniformly without replacement from that pool. Ties with the
    true candidate are broken uniformly at random. Both are averaged exactly (hypergeometric
    counts, no sampling), so the value is deterministic and all-tied scores give k / n.
    """
    scores = np.asarray(scores, dtype=float)
    positive = np.asarray(positive, dtype=int).ravel()
    queries, c = scores.shape
    n = c if n is None else n
    if not (k >= 1 and 2 <= n <= c):
        raise ValueError(f"need k >= 1 and 2 <= n <= {c} candidates, got k={k}, n={n}")
    pos = scores[np.arange(queries), positive][:, None]
    better = (scores > pos).sum(axis=1)
    tied = (scores == pos).sum(axis=1) - 1
    hits = [
        _hit_probability(int(b), int(t), c - 1, n - 1, k) for b, t in zip(better, tied, strict=True)
    ]
    return float(np.mean(hits))


@lru_cache(maxsize=4096)
def _hit_probability(better: int, tied: int, pool: int, draws: int, k: int) -> float:
    """P(rank < k) when ``draws`` of ``pool`` negatives are drawn (``better`` of them score
    above the true candidate, ``tied`` equal) and ties are ordered at random: with b better and
    u tied negatives drawn, the true candidate is in the top k with probability
    min(1, (k - b) / (u + 1)) for b < k."""
    worse, sets = pool - better - tied, comb(pool, draws)
    p = 0.0
    for b in range(min(better, draws, k - 1) + 1):
        for u in range(min(tied, draws - b) + 1):
            ways = comb(better, b) * comb(tied, u) * comb(worse, draws - b - u)  # 0 if too few
            p += ways / sets * min(1.0, (k - b) / (u + 1))
    return p


def clar_at_ambig(y: np.ndarray, clarify: np.ndarray) -> float:
    """Clar@Ambig: the share of ambiguous instructions on which the agent asks ([CLARIFY])."""
    y, clarify = _check_binary(y, clarify)
    return float(clarify[y == 1].mean())


def unambig_sr(y: np.ndarray, correct: np.ndarray, clarify: np.ndarray) -> float:
    """Unambig SR: the share of unambiguous instructions done right without a clarify
    (CAB's unambiguous success: the correct pick and no [CLARIFY])."""
    y, clarify = _check_binary(y, clarify)
    correct = np.asarray(correct, dtype=float).ravel()
    return float(((correct == 1) & (clarify == 0))[y == 0].mean())


#: How each CAB metric enters Total: mapped onto [0, 1] with 1 best.
CAB_TOTAL_TERMS: dict[str, Callable[[float], float]] = {
    "auroc": lambda v: v,
    "aupr": lambda v: v,
    "ece_percent": lambda v: 1 - v / 100,
    "cov_at_95": lambda v: v,
    "fpr_at_95": lambda v: 1 - v,
    "clar_at_ambig": lambda v: v,
    "unambig_sr": lambda v: v,
}


def cab_total(metrics: Mapping[str, float]) -> float:
    """Total: the mean of the seven CAB metrics, each normalised to [0, 1] with 1 best.

    The paper's tab:cab-ambiguity defines Total as "the macro average of all normalized
    ambiguity metrics" without the normalisation; this reading (AUROC, AUPR, 1 - ECE/100,
    Cov@95, 1 - FPR@95, Clar@Ambig, Unambig SR) reproduces the table's OpenVLA row from its
    own columns (0.470 against 0.47) but none of the other three (0.656, 0.726, 0.836 against
    0.64, 0.69, 0.79).
    """
    return float(np.mean([f(float(metrics[name])) for name, f in CAB_TOTAL_TERMS.items()]))


def cab_metrics(
    score: np.ndarray,
    is_ambiguous: np.ndarray,
    correct: np.ndarray,
    threshold: float | None = None,
    max_risk: float = 0.05,
) -> dict[str, float | int | None]:
    """Every CAB metric of one agent from its per-instruction ambiguity scores.

    ``score`` grows with ambiguity; ``is_ambiguous`` is 1 for an ambiguous instruction (the
    positive class); ``correct`` is 1 where acting (not clarifying) would succeed, so it is 0 on
    every ambiguous instruction (acting under ambiguity is a failure).

    - Detection: AUROC, AUPR (chance level ``aupr_chance`` = the prevalence), FPR@95.
    - ECE (15 bins, top-label, in percent) reads ``score`` as p(ambiguous), so it is reported
      only when every score lies in [0, 1] (a calibrated probability, or the normalised entropy
      H_t / log n); otherwise ``None``.
    - Selective prediction: the agent acts on the least ambiguous instructions first
      (confidence = -score, loss = 1 - correct); Cov@95 is the largest coverage whose selective
      risk is <= ``max_risk``, AURC the area under that risk-coverage curve.
    - Clarify: the agent clarifies when ``score >= threshold`` (as the clarify gates decide).
      Without a threshold it is 1/2 when the scores are probabilities (the Bayes decision for
      0-1 loss, as the calibrated gate decides) and undefined otherwise: Clar@Ambig, Unambig SR
      and Total are then ``None``.
    """
    y, score = _check_binary(is_ambiguous, score)
    correct = np.asarray(correct, dtype=int).ravel()
    if set(np.unique(correct)) - {0, 1} or np.any(correct[y == 1] == 1):
        raise ValueError("correct must be 0 or 1, and 0 on every ambiguous instruction")
    probabilities = bool(np.all((score >= 0) & (score <= 1)))
    if threshold is None and probabilities:
        threshold = 0.5
    confidence, loss = -score, 1 - correct
    out: dict[str, float | int | None] = {
        "n": len(y),
        "n_ambiguous": int(y.sum()),
        "prevalence": prevalence(y),
        "auroc": auroc(y, score),
        "aupr": aupr(y, score),
        "aupr_chance": prevalence(y),
        "ece_percent": ece_percent(y, score) if probabilities else None,
        "cov_at_95": coverage_at_risk(confidence, loss, max_risk),
        "fpr_at_95": fpr_at_95(y, score),
        "aurc": aurc(confidence, loss),
        "threshold": None if threshold is None else float(threshold),
        "clar_at_ambig": None,
        "unambig_sr": None,
        "total": None,
    }
    if threshold is not None:
        clarify = (score >= threshold).astype(int)
        out["clar_at_ambig"] = clar_at_ambig(y, clarify)
        out["unambig_sr"] = unambig_sr(y, correct, clarify)
        if out["ece_percent"] is not None:
            out["total"] = cab_total(out)
    return out


MetricFn = Callable[[np.ndarray, np.ndarray], float]

#: The CAB detection metrics by name, so tables and tests iterate over them.
DETECTION_METRICS: dict[str, MetricFn] = {
    "AUROC": auroc,
    "AUPR": aupr,
    "FPR@95": fpr_at_95,
}
