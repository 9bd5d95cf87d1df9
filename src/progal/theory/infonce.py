"""Thm. 1 (Eq. ``info-bound-gac``) on synthetic data with a known ``I(S; E)``.

Thm. 1 states ``I(S; E) >= log N - E[L_GAC]`` when, for each sub-goal ``s``, the positive
entity is drawn from ``p(e | s)`` and the ``N - 1`` negatives independently from the
**marginal** ``p(e)``. The proof (supplement, Eq. ``info_joint``) builds the joint
``(1/N) p(s) p(e_i | s) prod_{j != i} p(e_j)`` over the candidates and the index ``I`` of the
positive; the Bayes posterior of ``I`` is then the softmax of the density ratio
``log p(e | s) / p(e)``, and that critic minimises the loss. Here the optimal critic is
known in closed form, so ``log N - L`` can be computed without training:

* ``gaussian I=x``: ``(S, E)`` bivariate normal with correlation ``rho``,
  ``I = -0.5 log(1 - rho^2)``; ``f*(s, e) = log N(e; rho s, 1 - rho^2) - log N(e; 0, 1)``.
* ``ksc K=8 eps=0.2``: ``S`` uniform on ``K`` entities, ``E = S`` with probability
  ``1 - eps``, else another entity uniformly: ``f*(s, e) = log K(1 - eps)`` if ``e = s``,
  ``log K eps / (K - 1)`` otherwise.

What the rows show:

* With marginal negatives and ``f*`` the bound holds for every ``N`` and it is capped:
  ``L >= 0`` gives ``log N - L <= log N``, so when ``I(S; E) > log N`` the bound saturates
  near ``log N`` and says nothing more about ``I`` (the supplement writes
  ``E[-log p(I | S, E_{1:N})] = log N - I(S; E)``; it is an inequality, ``>=``, with
  equality only as ``N -> infinity``, which is exactly the cap).
* With **hard negatives** the assumption behind the proof fails. ``hard`` draws the
  negatives from ``q(e | s) = N(rho s, c (1 - rho^2))``, ``c = 0.1``: concentrated where the
  positive is expected, i.e. the candidates most similar to the query. The joint is then
  ``(1/N) p(s) p(e_i | s) prod q(e_j | s)``, the Bayes posterior of the index uses
  ``log p(e | s) / q(e | s)``, and the same argument bounds ``log N - L`` by
  ``E_s KL(p(. | s) || q(. | s))`` instead of ``I(S; E) = E_s KL(p(. | s) || p(.))``. The
  critic that training on that sampler converges to (``sampler-optimal``) then gives a
  "bound" above the true MI, even at ``I = 0`` (here the limit as ``N`` grows is
  ``0.5 (1/c - 1 + log c) = 3.35`` nats for every ``rho``). A break can only show where
  ``I(S; E) < log N``, since ``log N - L <= log N`` for any sampler; at ``I = 2`` and
  ``N <= 32`` the hard-negative value stays below the truth though it no longer bounds it
  (it does not grow with ``I``). With ``f*`` kept, hard negatives instead make the loss
  large and the bound collapse below 0 (it holds, loosely).
* ``in-scene`` (discrete): the negatives are the *other* entities of a scene, never the
  query's own (``q(e | s)`` uniform on ``e != s``, sampled independently). The
  sampler-optimal critic identifies the positive whenever ``e+ = s`` and the "bound"
  becomes ``(1 - eps) log N``, growing with ``N`` past ``I(S; E)``: it measures ``N``, not
  the MI. A GAC loss over the entities of one scene is of this kind, so its value can be
  read as Thm. 1's bound only with marginal negatives.

``marginal_negatives`` says whether the row meets Thm. 1's assumption; where it does not,
a ``holds`` verdict only means the number happens to lie below ``I(S; E)``, not that it
bounds it. ``saturated``: ``log N - L >= 0.9 log N``.

Verdict per row, from the 95% interval ``[lo, hi]`` of ``log N - L`` over ``trials``
independent queries (normal approximation, ``1.96`` standard errors): ``holds`` if
``hi <= I(S; E)``, ``fails`` if ``lo > I(S; E)``, ``inconclusive`` otherwise.
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass

import numpy as np

from progal.theory.validation import gaussian_mi, symmetric_channel_mi

NS = (2, 4, 8, 16, 32)
HARD_C = 0.1  # variance ratio of the hard-negative sampler to the positive's conditional
_INF_SCORE = 50.0  # finite stand-in for log(p / 0): exp(50) dwarfs any other candidate


@dataclass(frozen=True)
class InfoNCERow:
    """``log N - L`` with its interval against the known ``I(S; E)``, and the verdict."""

    dataset: str
    sampler: str
    critic: str
    N: int
    truth: float
    log_n: float
    loss: float
    bound: float
    lo: float
    hi: float
    trials: int
    marginal_negatives: bool
    saturated: bool
    verdict: str

    def to_json(self) -> dict:
        return asdict(self)


def _log_normal(x: np.ndarray, mean: np.ndarray | float, var: float) -> np.ndarray:
    return -0.5 * (np.log(2 * math.pi * var) + (x - mean) ** 2 / var)


def _rho_for(mi: float) -> float:
    return math.sqrt(-math.expm1(-2 * mi))


# Each case draws (queries s, candidates e with the positive in column 0) and scores them.
Case = Callable[[np.random.Generator, int, int], tuple[np.ndarray, np.ndarray]]


def _gaussian_case(rho: float, sampler: str, critic: str) -> Case:
    cvar = 1 - rho**2

    def run(rng: np.random.Generator, trials: int, n: int) -> tuple[np.ndarray, np.ndarray]:
        s = rng.standard_normal((trials, 1))
        pos = rho * s + math.sqrt(cvar) * rng.standard_normal((trials, 1))
        if sampler == "marginal":
            neg = rng.standard_normal((trials, n - 1))
        else:  # hard: concentrated around the query's expected match
            neg = rho * s + math.sqrt(HARD_C * cvar) * rng.standard_normal((trials, n - 1))
        e = np.concatenate([pos, neg], axis=1)
        ref = (
            _log_normal(e, 0.0, 1.0)
            if critic == "optimal"
            else _log_normal(e, rho * s, HARD_C * cvar)
        )
        return s, _log_normal(e, rho * s, cvar) - ref

    return run


def _channel_case(k: int, eps: float, sampler: str, critic: str) -> Case:
    same, other = math.log(k * (1 - eps)), math.log(k * eps / (k - 1))

    def run(rng: np.random.Generator, trials: int, n: int) -> tuple[np.ndarray, np.ndarray]:
        s = rng.integers(0, k, (trials, 1))
        flip = (s + rng.integers(1, k, (trials, 1))) % k
        pos = np.where(rng.random((trials, 1)) < eps, flip, s)
        if sampler == "marginal":
            neg = rng.integers(0, k, (trials, n - 1))
        else:  # in-scene: any entity but the query's own
            neg = (s + rng.integers(1, k, (trials, n - 1))) % k
        e = np.concatenate([pos, neg], axis=1)
        if critic == "optimal":  # log p(e|s) / p(e), p(e) = 1/K
            scores = np.where(e == s, same, other)
        else:  # log p(e|s) / q(e|s), q = 1/(K-1) off the query's entity, 0 on it
            scores = np.where(e == s, _INF_SCORE, math.log(eps))
        return s, scores.astype(float)

    return run


def _cases() -> list[tuple[str, float, str, str, Case]]:
    out = []
    for mi in (0.0, 0.5, 2.0, 5.0):
        rho = _rho_for(mi)
        name = f"gaussian I={mi:g}"
        out.append(
            (
                name,
                gaussian_mi(rho),
                "marginal",
                "optimal",
                _gaussian_case(rho, "marginal", "optimal"),
            )
        )
        out.append(
            (name, gaussian_mi(rho), "hard", "optimal", _gaussian_case(rho, "hard", "optimal"))
        )
        out.append(
            (
                name,
                gaussian_mi(rho),
                "hard",
                "sampler-optimal",
                _gaussian_case(rho, "hard", "sampler"),
            )
        )
    k, eps = 8, 0.2
    name, mi = f"ksc K={k} eps={eps:g}", symmetric_channel_mi(k, eps)
    out.append((name, mi, "marginal", "optimal", _channel_case(k, eps, "marginal", "optimal")))
    out.append(
        (name, mi, "in-scene", "sampler-optimal", _channel_case(k, eps, "in-scene", "sampler"))
    )
    return out


def infonce_loss(scores: np.ndarray) -> np.ndarray:
    """Per-query GAC/InfoNCE loss ``-log softmax(scores)[0]`` (positive in column 0), Eq.
    ``gac-tight`` with ``f = sim / tau``."""
    top = scores.max(axis=1, keepdims=True)
    lse = top[:, 0] + np.log(np.exp(scores - top).sum(axis=1))
    return lse - scores[:, 0]


def verdict(lo: float, hi: float, truth: float, *, atol: float = 1e-9) -> str:
    """``holds`` if the interval lies at or below ``I(S; E)``, ``fails`` if above it.

    ``atol`` absorbs floating-point rounding where the loss is exactly ``log N`` (``I = 0``
    with the optimal critic, a constant score).
    """
    if hi <= truth + atol:
        return "holds"
    if lo > truth + atol:
        return "fails"
    return "inconclusive"


def _r(x: float) -> float:
    return round(x, 6) + 0.0  # + 0.0 turns -0.0 into 0.0


def check_bound(ns: Sequence[int] = NS, trials: int = 20000, seed: int = 0) -> list[InfoNCERow]:
    """``log N - L`` against ``I(S; E)`` for every case and ``N``; deterministic per seed."""
    rows = []
    for name, mi, sampler, critic, case in _cases():
        for n in ns:
            key = zlib.crc32(f"{name}|{sampler}|{critic}".encode())
            rng = np.random.default_rng([seed, key, n])
            _, scores = case(rng, trials, n)
            loss = infonce_loss(scores)
            bound = math.log(n) - float(loss.mean())
            half = 1.96 * float(loss.std(ddof=1)) / math.sqrt(trials)
            lo, hi = bound - half, bound + half
            rows.append(
                InfoNCERow(
                    dataset=name,
                    sampler=sampler,
                    critic=critic,
                    N=n,
                    truth=_r(mi),
                    log_n=_r(math.log(n)),
                    loss=_r(float(loss.mean())),
                    bound=_r(bound),
                    lo=_r(lo),
                    hi=_r(hi),
                    trials=trials,
                    marginal_negatives=sampler == "marginal",
                    saturated=bool(bound >= 0.9 * math.log(n)),
                    verdict=verdict(lo, hi, mi),
                )
            )
    return rows
