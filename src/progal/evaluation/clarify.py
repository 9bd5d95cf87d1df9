"""The [CLARIFY] gates: when to abstain and ask, from the grounding signals of one frame.

The paper's clarify module is "entropy gated" (tab:cab-setup) and its full model's ambiguity
signal is "well calibrated" (tab:cab-ambiguity, ECE 4.6); the "ProGAL (entropy-only)" row
thresholds H_t alone. Two gates are implemented here; the variant's
``ProgalConfig.clarify_gate`` names which one its evaluation uses (:data:`GATES`):

- :class:`EntropyGate` (``"entropy"``): abstain when H_t >= a threshold chosen on the CAB
  validation split (the one maximising Youden's J = TPR - FPR). Its probability of ambiguity
  for ECE is the normalised entropy H_t / log n (0 <= H_t <= log n), uncalibrated.
- :class:`CalibratedGate` (``"calibrated"``, the ProGAL row): a logistic calibration fitted on
  the validation split over SACA's signals of the frame: the normalised entropy H_t / log n
  and the attention margin (top-1 minus top-2 SACA weight). It abstains when the calibrated
  probability is >= 1/2 (the Bayes decision for 0-1 loss). ``"calibrated_gamma"`` also reads
  the template resolution count log(1 + |Gamma(s_t)|) (the entities matching s_t's
  attributes, supplement "Formal Specification"); since |Gamma| >= 2 is CAB's own ambiguity
  rule, that gate is reported as its own labelled row, never as ProGAL's.
  Departure: the paper names neither the features nor the calibrator; a small L2 penalty
  keeps the fit finite on separable validation data.

Both have ``fit(scores, labels)`` (labels 1 = ambiguous, the positive class of every ambiguity
metric), ``probability(scores)`` and ``decide(scores)``; scores are a :class:`GateScores`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from progal.config import ConfigError

#: The signals a calibrated gate may read; the main ProGAL row reads SACA's only.
FEATURES: tuple[str, ...] = ("entropy", "gamma", "margin")
SACA_FEATURES: tuple[str, ...] = ("entropy", "margin")


@dataclass(frozen=True)
class GateScores:
    """Per-frame grounding signals, arrays of one length.

    ``entropy``: SACA's H_t (nats); ``n_entities``: the valid entities n; ``n_matches``:
    |Gamma(s_t)|; ``margin``: top-1 minus top-2 attention weight (:func:`attention_margin`).
    """

    entropy: np.ndarray
    n_entities: np.ndarray
    n_matches: np.ndarray
    margin: np.ndarray

    def __post_init__(self) -> None:
        lengths = {len(np.atleast_1d(getattr(self, k))) for k in self.__dataclass_fields__}
        if len(lengths) != 1:
            raise ValueError(f"GateScores fields differ in length: {sorted(lengths)}")

    @property
    def normalised_entropy(self) -> np.ndarray:
        n = np.maximum(np.asarray(self.n_entities, float), 2.0)
        return np.clip(np.asarray(self.entropy, float) / np.log(n), 0.0, 1.0)

    def features(self, names: tuple[str, ...] = FEATURES) -> np.ndarray:
        """(N, len(names)) of: normalised H_t (``entropy``), log(1 + |Gamma(s_t)|)
        (``gamma``), attention margin (``margin``)."""
        cols = {
            "entropy": self.normalised_entropy,
            "gamma": np.log1p(np.asarray(self.n_matches, float)),
            "margin": np.asarray(self.margin, float),
        }
        unknown = [n for n in names if n not in cols]
        if unknown:
            raise ConfigError(f"unknown gate features {unknown}: choose from {FEATURES}")
        return np.stack([cols[n] for n in names], axis=1)


def attention_margin(attention: np.ndarray) -> np.ndarray:
    """Top-1 minus top-2 attention weight along the last axis (1 with a single entity)."""
    a = np.sort(np.asarray(attention, float), axis=-1)
    second = a[..., -2] if a.shape[-1] > 1 else np.zeros(a.shape[:-1])
    return a[..., -1] - second


def _labels(scores: GateScores, labels: np.ndarray) -> np.ndarray:
    y = np.asarray(labels).astype(int).ravel()
    if len(y) != len(np.atleast_1d(scores.entropy)) or set(np.unique(y)) != {0, 1}:
        raise ValueError("fit needs one 0/1 label per score, with both classes present")
    return y


class EntropyGate:
    """Threshold H_t alone (the ``entropy_only`` variant); module docstring."""

    def __init__(self) -> None:
        self.threshold: float | None = None

    def fit(self, scores: GateScores, labels: np.ndarray) -> EntropyGate:
        y = _labels(scores, labels)
        h = np.asarray(scores.entropy, float)
        candidates = np.unique(h)
        tpr = np.array([(h[y == 1] >= c).mean() for c in candidates])
        fpr = np.array([(h[y == 0] >= c).mean() for c in candidates])
        self.threshold = float(candidates[int(np.argmax(tpr - fpr))])
        return self

    def probability(self, scores: GateScores) -> np.ndarray:
        return scores.normalised_entropy

    def decide(self, scores: GateScores) -> np.ndarray:
        if self.threshold is None:
            raise RuntimeError("EntropyGate: call fit on the validation split first")
        return np.asarray(scores.entropy, float) >= self.threshold


class CalibratedGate:
    """Logistic calibration of (H_t / log n, log(1 + |Gamma|), margin) on validation."""

    def __init__(
        self, l2: float = 1e-2, iterations: int = 100, features: tuple[str, ...] | None = None
    ) -> None:
        self.l2, self.iterations = l2, iterations
        self.names = tuple(features) if features is not None else SACA_FEATURES
        self.weights: np.ndarray | None = None
        self.mean = self.scale = None

    def _design(self, scores: GateScores) -> np.ndarray:
        x = (scores.features(self.names) - self.mean) / self.scale
        return np.concatenate([np.ones((len(x), 1)), x], axis=1)

    def fit(self, scores: GateScores, labels: np.ndarray) -> CalibratedGate:
        """L2-penalised maximum likelihood by Newton's method (IRLS) on standardised features."""
        y = _labels(scores, labels)
        feats = scores.features(self.names)
        self.mean, self.scale = feats.mean(0), np.maximum(feats.std(0), 1e-6)
        x = self._design(scores)
        w = np.zeros(x.shape[1])
        penalty = self.l2 * np.diag([0.0] + [1.0] * (x.shape[1] - 1))  # no penalty on the bias
        for _ in range(self.iterations):
            p = 1 / (1 + np.exp(-(x @ w)))
            grad = x.T @ (p - y) + penalty @ w
            hess = (x * (p * (1 - p))[:, None]).T @ x + penalty + 1e-9 * np.eye(len(w))
            step = np.linalg.solve(hess, grad)
            w -= step
            if np.abs(step).max() < 1e-8:
                break
        self.weights = w
        return self

    def probability(self, scores: GateScores) -> np.ndarray:
        if self.weights is None:
            raise RuntimeError("CalibratedGate: call fit on the validation split first")
        return 1 / (1 + np.exp(-(self._design(scores) @ self.weights)))

    def decide(self, scores: GateScores) -> np.ndarray:
        return self.probability(scores) >= 0.5


#: ``ProgalConfig.clarify_gate`` -> gate class.
GATES: dict[str, Callable[[], EntropyGate | CalibratedGate]] = {
    "calibrated": CalibratedGate,
    "entropy": EntropyGate,
    "calibrated_gamma": lambda: CalibratedGate(features=FEATURES),
}


def make_gate(name: str) -> EntropyGate | CalibratedGate:
    if name not in GATES:
        raise ConfigError(f"unknown clarify gate {name!r}: choose one of {', '.join(GATES)}")
    return GATES[name]()
