"""Mutual-information estimators and conditional-independence tests for the theory checks.

Every estimate is in **nats** (natural logarithms), the unit of the paper's section 4
(``log N`` in Thm. 1 and ``log |L|`` in the language-ignorance index are natural logs).

Which estimator for which check:

* Prop. 1 (Eq. ``language-influence-decomposition``) decomposes ``I(L; a | C)`` by the chain
  rule under Assumption 1, ``a ⊥ L | (g, C)``. On plug-in estimates of discretised rollouts
  the decomposition is an algebraic identity that holds for *any* data (the plug-in
  estimator obeys the chain rule exactly), so it tests nothing. The informative check is the
  assumption itself, ``I(L; a | g, C) = 0``: :func:`g_test` when ``a`` is discrete,
  :func:`permutation_test` when ``a`` is continuous.
* Thm. 1 (Eq. ``info-bound-gac``) needs the true ``I(S; E)``: on synthetic data it is known
  in closed form (see :mod:`progal.theory.infonce`); on model embeddings it is estimated
  with :func:`ksg_mi` / :func:`mixed_mi`.

Estimators:

* :func:`plugin_mi`, :func:`plugin_cmi`: the plug-in ("maximum likelihood") estimator on
  discrete data, with the Miller-Madow correction by default. Plug-in entropy is biased
  *down* by about ``(m - 1) / 2n`` for ``m`` occupied cells, so plug-in MI
  ``H(X) + H(Y) - H(X, Y)`` is biased *up* by about ``(m_xy - m_x - m_y + 1) / 2n``; for
  independent variables with ``K`` levels each this is ``(K - 1)^2 / 2n``, i.e. the mean of
  ``chi^2_{(K-1)^2} / 2n``. Miller-Madow adds ``(m - 1) / 2n`` to every entropy, which
  removes this first-order term; it does not remove the higher-order bias when cells are
  sparse (``n`` not much larger than the number of cells), so keep the alphabet small.
* :func:`ksg_mi`, :func:`ksg_cmi`: the Kraskov-Stögbauer-Grassberger k-nearest-neighbour
  estimator (KSG 2004, algorithm 1; conditional form by Frenzel and Pompe 2007) via
  ``ennemi.estimate_mi``. ennemi returns nats (unless ``normalize=True``, which maps MI to
  the correlation scale ``sqrt(1 - exp(-2 I))``; we never set it), as a 2-D array indexed
  ``[lag, x column]``; every column of a 2-D ``x`` is a *separate* variable (not a joint
  one), while a 2-D ``cond`` is conditioned on jointly. ``preprocess=True`` (its default)
  scales each variable to unit variance and adds low-amplitude noise with a fixed seed, so
  results are deterministic and ties are broken. KSG is nearly unbiased at small MI but
  biased *down* at large MI (it needs ``k``-neighbour balls that resolve the dependence),
  and it degrades quickly as the conditioning dimension grows. Its estimates can be
  slightly negative; they are reported as they are (clipping at 0 would bias the negative
  control upward).
* :func:`mixed_mi`: discrete ``Y`` against continuous ``X`` (Ross 2014), ennemi's
  ``discrete_y=True``, optionally conditional (``cond=``).

Intervals:

* :func:`bootstrap_interval`: percentile bootstrap, valid for the plug-in estimators (a
  resample only changes the cell counts).
* :func:`subsample_interval`: half-sampling without replacement, for the kNN estimators. A
  bootstrap resample of a kNN estimator contains duplicated rows at distance zero, which
  the estimator reads as strong dependence; the bootstrap distribution is then shifted
  upward and its interval invalid.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

ArrayFn = Callable[..., float]


# --------------------------------------------------------------------------- discrete


def codes(*columns: np.ndarray) -> np.ndarray:
    """Integer codes ``0..m-1`` of the joint value of ``columns`` (rows are observations)."""
    stacked = np.column_stack([np.asarray(c).reshape(len(c), -1) for c in columns])
    _, inverse = np.unique(stacked, axis=0, return_inverse=True)
    return inverse.reshape(-1)


def plugin_entropy(x: np.ndarray, *, miller_madow: bool = True) -> float:
    """Plug-in entropy ``-sum p log p`` of a discrete sample (nats).

    With ``miller_madow`` adds ``(m - 1) / 2n`` (``m`` occupied cells), the first-order
    correction of the plug-in estimator's downward bias ``-(m - 1) / 2n + O(n^-2)``.
    """
    counts = np.bincount(codes(x))
    counts = counts[counts > 0]
    n = int(counts.sum())
    p = counts / n
    h = float(-(p * np.log(p)).sum())
    if miller_madow:
        h += (len(counts) - 1) / (2 * n)
    return h


def plugin_mi(x: np.ndarray, y: np.ndarray, *, miller_madow: bool = True) -> float:
    """Plug-in ``I(X; Y) = H(X) + H(Y) - H(X, Y)`` of discrete data (nats).

    Uncorrected, equals ``sklearn.metrics.mutual_info_score`` and ``G / 2n`` of the G-test;
    its upward bias is about ``(K_x - 1)(K_y - 1) / 2n`` near independence. The
    Miller-Madow corrected entropies (default) remove that first-order term.
    """
    return (
        plugin_entropy(x, miller_madow=miller_madow)
        + plugin_entropy(y, miller_madow=miller_madow)
        - plugin_entropy(codes(x, y), miller_madow=miller_madow)
    )


def plugin_cmi(x: np.ndarray, y: np.ndarray, z: np.ndarray, *, miller_madow: bool = True) -> float:
    """Plug-in ``I(X; Y | Z) = H(X,Z) + H(Y,Z) - H(X,Y,Z) - H(Z)`` (nats), discrete data.

    The bias grows with the number of strata of ``Z`` (about
    ``sum_z (K_x - 1)(K_y - 1) / 2n`` uncorrected), which is why the Prop. 1 check tests
    ``I(L; a | g, C) = 0`` with :func:`g_test` rather than comparing a point estimate with 0.
    """

    def h(*cols: np.ndarray) -> float:
        return plugin_entropy(codes(*cols), miller_madow=miller_madow)

    return h(x, z) + h(y, z) - h(x, y, z) - h(z)


@dataclass(frozen=True)
class IndependenceTest:
    """A hypothesis test of ``I(X; Y | Z) = 0``: statistic, degrees of freedom, p-value."""

    statistic: float
    dof: int
    p_value: float
    n: int
    strata: int
    method: str


def g_test(x: np.ndarray, y: np.ndarray, cond: np.ndarray | None = None) -> IndependenceTest:
    """G-test (likelihood-ratio test) of ``X ⊥ Y | Z`` for discrete data.

    ``G = 2 n I_plugin(X; Y | Z)`` (uncorrected plug-in, nats) is asymptotically
    ``chi^2`` with ``sum_z (r_z - 1)(c_z - 1)`` degrees of freedom under the null, where
    ``r_z, c_z`` are the levels of ``X`` and ``Y`` seen in stratum ``z`` (strata with a
    single level of either contribute nothing). Each stratum's G comes from
    ``scipy.stats.chi2_contingency(..., lambda_="log-likelihood", correction=False)``.
    This is the test of Assumption 1 (``I(L; a | g, C) = 0``) behind Prop. 1.
    """
    from scipy.stats import chi2, chi2_contingency
    from scipy.stats.contingency import crosstab

    x = np.asarray(x)
    y = np.asarray(y)
    strata = np.zeros(len(x), dtype=int) if cond is None else codes(cond)
    g_total, dof, used = 0.0, 0, 0
    for s in np.unique(strata):
        sel = strata == s
        table = crosstab(x[sel], y[sel]).count
        if min(table.shape) < 2:
            continue
        res = chi2_contingency(table, correction=False, lambda_="log-likelihood")
        g_total += float(res.statistic)
        dof += int(res.dof)
        used += 1
    p = float(chi2.sf(g_total, dof)) if dof > 0 else 1.0
    return IndependenceTest(g_total, dof, p, len(x), used, "G-test")


# ------------------------------------------------------------------------- continuous


def _ennemi(y: np.ndarray, x: np.ndarray, **kw) -> float:
    from ennemi import estimate_mi

    out = estimate_mi(y, x, normalize=False, preprocess=True, max_threads=1, **kw)
    return float(np.asarray(out)[0, 0])


def ksg_mi(x: np.ndarray, y: np.ndarray, *, k: int = 3) -> float:
    """KSG estimate of ``I(X; Y)`` for scalar continuous ``x``, ``y`` (nats), via ennemi."""
    return _ennemi(np.asarray(y, float), np.asarray(x, float), k=k)


def ksg_cmi(x: np.ndarray, y: np.ndarray, z: np.ndarray, *, k: int = 3) -> float:
    """KSG (Frenzel-Pompe) estimate of ``I(X; Y | Z)``, continuous data (nats).

    ``z`` may be 2-D (conditioned on jointly); accuracy falls fast with its dimension.
    """
    return _ennemi(np.asarray(y, float), np.asarray(x, float), k=k, cond=np.asarray(z, float))


def mixed_mi(
    discrete: np.ndarray,
    continuous: np.ndarray,
    cond: np.ndarray | None = None,
    *,
    k: int = 3,
) -> float:
    """``I(D; X)`` or ``I(D; X | Z)`` for discrete ``D`` and continuous scalar ``X`` (nats).

    ennemi's ``discrete_y=True`` (the estimator of Ross 2014, a kNN count within each
    class of ``D``); with ``cond`` the conditional form. Used for ``I(L; a | C)`` with a
    discrete instruction ``L`` and continuous actions.
    """
    kw = {} if cond is None else {"cond": np.asarray(cond, float)}
    return _ennemi(np.asarray(discrete), np.asarray(continuous, float), k=k, discrete_y=True, **kw)


def stratified_mixed_mi(
    discrete: np.ndarray, continuous: np.ndarray, strata: np.ndarray, *, k: int = 3
) -> float:
    """``sum_z p(z) I(D; X | Z = z)`` with a discrete ``Z`` (nats): exact conditioning.

    Strata with fewer than ``2 (k + 1)`` rows or a single class of ``D`` are skipped (their
    weight is dropped, which can only lower the estimate).
    """
    discrete = np.asarray(discrete)
    continuous = np.asarray(continuous, float)
    strata = codes(strata)
    total, n = 0.0, len(strata)
    for s in np.unique(strata):
        sel = strata == s
        if sel.sum() < 2 * (k + 1) or len(np.unique(discrete[sel])) < 2:
            continue
        total += sel.sum() / n * mixed_mi(discrete[sel], continuous[sel], k=k)
    return total


def discretise(z: np.ndarray, n_bins: int = 5) -> np.ndarray:
    """Stratum codes of ``z``: itself if it has at most ``n_bins`` values per column,
    otherwise quantile bins per column, joined.

    Binning a continuous conditioner leaves dependence *within* bins (``L`` still moves
    ``z`` inside its bin), so a within-stratum permutation test on a binned continuous
    conditioner is anti-conservative; prefer a discrete conditioner (an entity index).
    """
    z = np.asarray(z).reshape(len(z), -1)
    cols = []
    for j in range(z.shape[1]):
        col = z[:, j]
        if len(np.unique(col)) <= n_bins:
            cols.append(col)
        else:
            edges = np.quantile(col, np.linspace(0, 1, n_bins + 1)[1:-1])
            cols.append(np.searchsorted(edges, col, side="right"))
    return codes(*cols)


def permutation_test(
    x: np.ndarray,
    y: np.ndarray,
    cond: np.ndarray | None = None,
    *,
    statistic: Callable[[np.ndarray, np.ndarray, np.ndarray], float] | None = None,
    n_perm: int = 199,
    n_bins: int = 5,
    seed: int = 0,
) -> IndependenceTest:
    """Permutation test of ``X ⊥ Y | Z``: permute ``x`` within strata of discretised ``z``.

    Under the null, ``x`` is exchangeable within each stratum of ``z``, so permuting it
    there keeps ``p(x, z)`` and ``p(y, z)`` and breaks only the ``x``-``y`` link given
    ``z``. The default statistic is :func:`stratified_mixed_mi` (discrete ``x`` such as the
    instruction ``L``, continuous ``y`` such as an action coordinate). The p-value is
    ``(1 + #{T_perm >= T_obs}) / (1 + n_perm)``, exact for a discrete conditioner.
    """
    x = np.asarray(x)
    y = np.asarray(y)
    strata = np.zeros(len(x), dtype=int) if cond is None else discretise(cond, n_bins)
    stat = statistic or stratified_mixed_mi
    observed = stat(x, y, strata)
    rng = np.random.default_rng(seed)
    groups = [np.flatnonzero(strata == s) for s in np.unique(strata)]
    exceed = 0
    for _ in range(n_perm):
        xp = x.copy()
        for idx in groups:
            xp[idx] = x[rng.permutation(idx)]
        exceed += stat(xp, y, strata) >= observed
    p = (1 + exceed) / (1 + n_perm)
    return IndependenceTest(float(observed), 0, float(p), len(x), len(groups), "permutation")


# -------------------------------------------------------------------------- intervals


def _rows(arrays: Sequence[np.ndarray], idx: np.ndarray) -> list[np.ndarray]:
    return [np.asarray(a)[idx] for a in arrays]


def bootstrap_interval(
    estimator: ArrayFn,
    arrays: Sequence[np.ndarray],
    *,
    n_boot: int = 200,
    level: float = 0.95,
    seed: int = 0,
) -> tuple[float, float]:
    """Percentile bootstrap interval of ``estimator(*arrays)`` (rows resampled jointly).

    Use with the plug-in estimators only; see :func:`subsample_interval` for kNN ones.
    """
    n = len(arrays[0])
    rng = np.random.default_rng(seed)
    stats = [estimator(*_rows(arrays, rng.integers(0, n, n))) for _ in range(n_boot)]
    a = (1 - level) / 2
    lo, hi = np.quantile(stats, [a, 1 - a])
    return float(lo), float(hi)


def subsample_interval(
    estimator: ArrayFn,
    arrays: Sequence[np.ndarray],
    *,
    n_sub: int = 50,
    level: float = 0.95,
    seed: int = 0,
) -> tuple[float, float]:
    """Half-sampling interval of ``estimator(*arrays)``, for kNN estimators.

    Draws ``m = n / 2`` rows without replacement (no duplicated rows, so no spurious
    zero distances). For a statistic with variance ``s^2 / n``, the difference between a
    half-sample's estimate and the full one has variance ``s^2 (1/m - 1/n) = s^2 / n``, so
    the centred half-sample spread ``theta_m - mean(theta_m)`` stands in for the error
    ``theta_n - theta``; centring on the half-sample mean also removes the part of the kNN
    bias that depends on the sample size. Returns
    ``[theta_n - q_hi, theta_n - q_lo]``.
    """
    n = len(arrays[0])
    m = n // 2
    rng = np.random.default_rng(seed)
    full = estimator(*arrays)
    stats = np.array(
        [estimator(*_rows(arrays, rng.choice(n, m, replace=False))) for _ in range(n_sub)]
    )
    scale = math.sqrt(m / (n - m))
    a = (1 - level) / 2
    q_lo, q_hi = scale * (np.quantile(stats, [a, 1 - a]) - stats.mean())
    return float(full - q_hi), float(full - q_lo)
