"""Every estimator of :mod:`progal.theory.estimators` on synthetic data with a known answer.

Each (estimator, dataset, n) is run on ``replicates`` independent draws of size ``n``:
``estimate`` is the mean over draws, ``[lo, hi]`` the 2.5-97.5 percentile range of the
single-draw estimates (the spread one run at that ``n`` has), ``bias = estimate - truth``.
The sample sizes default to those of the real checks (500 and 2000 rollout steps).

Datasets and their truth (nats):

* ``gaussian``: ``(X, Y)`` bivariate normal with correlation ``rho``:
  ``I = -0.5 log(1 - rho^2)``; ``rho = 0`` is the negative control (``I = 0``).
* ``gaussian-cond``: ``X = U + Z``, ``Y = V + Z`` with ``(U, V)`` as above and ``Z``
  independent standard normal: ``I(X; Y | Z) = I(U; V)``.
* ``bsc``/``ksc``: ``X`` uniform on ``K`` symbols, ``Y = X`` with probability ``1 - eps``,
  otherwise one of the other ``K - 1`` symbols uniformly (the K-ary symmetric channel):
  ``I = log K - H_b(eps) - eps log(K - 1)``.
* ``independent-discrete``: two independent uniform 4-ary variables (``I = 0``).
* ``mixed``: ``X`` uniform on ``{0, 1}``, ``Y | X ~ N(+-mu, 1)``:
  ``I = h(Y) - 0.5 log(2 pi e)`` with ``h`` of the two-component mixture by quadrature;
  ``mu = 0`` is the negative control.
* ``mixed-cond``: ``L`` uniform on ``{0, 1}``, ``C ~ N(0, 1)``, ``a = C + mu (2L - 1) + e``:
  ``I(L; a | C) = I(L; a - C)``, the ``mixed`` value. ``mixed-cond-null``: ``C`` depends on
  ``L`` and ``a = C + e``, so ``I(L; a | C) = 0`` although ``I(L; a) > 0``.
* ``ci-discrete-null``/``-alt``: a discrete Markov chain ``L -> g -> a`` (Assumption 1
  holds, ``I(L; a | g) = 0``) and the same with ``a`` also copying ``L`` (it fails);
  ``ci-mixed-null``/``-alt``: the same with a continuous ``a = g + e`` (``+ L``).

For the tests (G-test, permutation test) ``estimate`` is the rejection rate at
``alpha = 0.05`` over the replicates, ``[lo, hi]`` its Wilson 95% interval; under the null
the target ``truth`` is ``alpha`` (the test's size), under the alternative it is 1 (power).
The ``*-ci`` rows (:func:`interval_coverage`) check the single-sample intervals the real
checks report: their coverage rate against the nominal 0.95.

Each estimator's tolerance and the verdict rule are in :class:`EstimatorSpec` and
:func:`estimators`.
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass

import numpy as np

from progal.theory import estimators as est

ALPHA = 0.05
Sampler = Callable[[np.random.Generator, int], tuple[np.ndarray, ...]]


# ------------------------------------------------------------------------- known truths


def gaussian_mi(rho: float) -> float:
    """``I(X; Y) = -0.5 log(1 - rho^2)`` nats for a bivariate normal with correlation rho."""
    return -0.5 * math.log1p(-(rho**2))


def symmetric_channel_mi(k: int, eps: float) -> float:
    """MI of the K-ary symmetric channel with uniform input and error probability ``eps``."""
    hb = 0.0 if eps in (0.0, 1.0) else -(eps * math.log(eps) + (1 - eps) * math.log(1 - eps))
    return math.log(k) - hb - eps * math.log(k - 1)


def binary_gaussian_mixture_mi(mu: float) -> float:
    """``I(X; Y)`` for ``X`` uniform on {0, 1} and ``Y | X ~ N(+-mu, 1)``, by quadrature.

    ``I = h(Y) - h(Y | X)`` with ``h(Y | X) = 0.5 log(2 pi e)`` and ``h(Y)`` the
    differential entropy of ``0.5 N(-mu, 1) + 0.5 N(mu, 1)``.
    """
    from scipy.integrate import quad
    from scipy.stats import norm

    def integrand(y: float) -> float:
        p = 0.5 * (norm.pdf(y - mu) + norm.pdf(y + mu))
        return -p * math.log(p) if p > 0 else 0.0

    lim = abs(mu) + 12.0
    h_y, _ = quad(integrand, -lim, lim, limit=200, points=[-mu, 0.0, mu])
    return max(h_y - 0.5 * math.log(2 * math.pi * math.e), 0.0)


# ----------------------------------------------------------------------------- datasets


@dataclass(frozen=True)
class Dataset:
    """A synthetic sampler with a known answer; ``kind`` picks the estimators run on it."""

    name: str
    kind: str
    truth: float
    sample: Sampler
    rho: float | None = None


def _gaussian(rho: float) -> Sampler:
    def sample(rng: np.random.Generator, n: int) -> tuple[np.ndarray, ...]:
        x = rng.standard_normal(n)
        y = rho * x + math.sqrt(1 - rho**2) * rng.standard_normal(n)
        return x, y

    return sample


def _gaussian_cond(rho: float) -> Sampler:
    def sample(rng: np.random.Generator, n: int) -> tuple[np.ndarray, ...]:
        u, v = _gaussian(rho)(rng, n)
        z = rng.standard_normal(n)
        return u + z, v + z, z

    return sample


def _channel(k: int, eps: float) -> Sampler:
    def sample(rng: np.random.Generator, n: int) -> tuple[np.ndarray, ...]:
        x = rng.integers(0, k, n)
        other = (x + rng.integers(1, k, n)) % k  # uniform over the k - 1 other symbols
        y = np.where(rng.random(n) < eps, other, x)
        return x, y

    return sample


def _independent_discrete(rng: np.random.Generator, n: int) -> tuple[np.ndarray, ...]:
    return rng.integers(0, 4, n), rng.integers(0, 4, n)


def _mixed(mu: float) -> Sampler:
    def sample(rng: np.random.Generator, n: int) -> tuple[np.ndarray, ...]:
        x = rng.integers(0, 2, n)
        return x, mu * (2 * x - 1) + rng.standard_normal(n)

    return sample


def _mixed_cond(mu: float) -> Sampler:
    def sample(rng: np.random.Generator, n: int) -> tuple[np.ndarray, ...]:
        lang = rng.integers(0, 2, n)
        c = rng.standard_normal(n)
        return lang, c + mu * (2 * lang - 1) + rng.standard_normal(n), c

    return sample


def _mixed_cond_null(mu: float) -> Sampler:
    def sample(rng: np.random.Generator, n: int) -> tuple[np.ndarray, ...]:
        lang = rng.integers(0, 2, n)
        c = mu * (2 * lang - 1) + rng.standard_normal(n)
        return lang, c + rng.standard_normal(n), c

    return sample


def _noisy_copy(rng: np.random.Generator, src: np.ndarray, k: int, keep: float) -> np.ndarray:
    return np.where(rng.random(len(src)) < keep, src, rng.integers(0, k, len(src)))


def _ci_discrete(direct: bool) -> Sampler:
    """``L -> g -> a`` on 3 symbols; with ``direct``, ``a`` copies ``L`` 30% of the time."""

    def sample(rng: np.random.Generator, n: int) -> tuple[np.ndarray, ...]:
        lang = rng.integers(0, 3, n)
        g = _noisy_copy(rng, lang, 3, 0.7)
        a = _noisy_copy(rng, g, 3, 0.7)
        if direct:
            a = np.where(rng.random(n) < 0.3, lang, a)
        return lang, a, g

    return sample


def _ci_mixed(effect: float) -> Sampler:
    """Binary ``L``, ``g`` a noisy 3-ary function of ``L``, ``a = g + effect L + N(0, 1)``."""

    def sample(rng: np.random.Generator, n: int) -> tuple[np.ndarray, ...]:
        lang = rng.integers(0, 2, n)
        g = _noisy_copy(rng, lang, 3, 0.6)
        return lang, g + effect * lang + rng.standard_normal(n), g

    return sample


def datasets(rhos: Sequence[float] = (0.0, 0.3, 0.6, 0.9)) -> list[Dataset]:
    """The synthetic datasets with their known truth (see the module docstring)."""
    out = [
        Dataset(f"gaussian rho={r:g}", "continuous", gaussian_mi(r), _gaussian(r), r) for r in rhos
    ]
    out += [
        Dataset(
            "gaussian-cond rho=0.6", "continuous-cond", gaussian_mi(0.6), _gaussian_cond(0.6), 0.6
        ),
        Dataset("bsc eps=0.1", "discrete", symmetric_channel_mi(2, 0.1), _channel(2, 0.1)),
        Dataset("ksc K=4 eps=0.2", "discrete", symmetric_channel_mi(4, 0.2), _channel(4, 0.2)),
        Dataset("independent-discrete K=4", "discrete", 0.0, _independent_discrete),
    ]
    for mu in (0.0, 0.5, 1.0):
        out.append(Dataset(f"mixed mu={mu:g}", "mixed", binary_gaussian_mixture_mi(mu), _mixed(mu)))
    out += [
        Dataset("mixed-cond mu=1", "mixed-cond", binary_gaussian_mixture_mi(1.0), _mixed_cond(1.0)),
        Dataset("mixed-cond-null mu=1", "mixed-cond", 0.0, _mixed_cond_null(1.0)),
        Dataset("ci-discrete-null", "ci-discrete", ALPHA, _ci_discrete(False)),
        Dataset("ci-discrete-alt", "ci-discrete", 1.0, _ci_discrete(True)),
        Dataset("ci-mixed-null", "ci-mixed", ALPHA, _ci_mixed(0.0)),
        Dataset("ci-mixed-alt", "ci-mixed", 1.0, _ci_mixed(1.0)),
    ]
    return out


# --------------------------------------------------------------------------- estimators


@dataclass(frozen=True)
class EstimatorSpec:
    """An estimator, the dataset kind it applies to, and its tolerance.

    For MI estimators a run passes when ``|bias| <= abs_tol + rel_tol * truth``. For tests
    (``is_test``) under the null (``truth = alpha``) it passes when the rejection rate
    exceeds ``alpha`` by at most ``abs_tol`` (a conservative test passes), under the
    alternative (``truth = 1``) when the power is at least ``1 - power_tol``.
    """

    name: str
    kind: str
    fn: Callable[..., float]
    abs_tol: float
    rel_tol: float = 0.0
    is_test: bool = False
    power_tol: float = 0.2

    def tolerance(self, truth: float) -> float:
        if self.is_test and truth >= 1.0:
            return self.power_tol
        return self.abs_tol + self.rel_tol * abs(truth)

    def passes(self, truth: float, estimate: float) -> bool:
        tol = self.tolerance(truth)
        if not self.is_test:
            return abs(estimate - truth) <= tol
        if truth < 1.0:  # size under the null
            return estimate - truth <= tol
        return truth - estimate <= tol  # power under the alternative


def _g_reject(lang: np.ndarray, a: np.ndarray, g: np.ndarray) -> float:
    return float(est.g_test(lang, a, g).p_value < ALPHA)


def _perm_reject(n_perm: int) -> Callable[..., float]:
    def fn(lang: np.ndarray, a: np.ndarray, g: np.ndarray, *, seed: int = 0) -> float:
        return float(est.permutation_test(lang, a, g, n_perm=n_perm, seed=seed).p_value < ALPHA)

    return fn


def estimators(n_perm: int = 49) -> list[EstimatorSpec]:
    """The estimators with their stated tolerances (nats, or rejection rate for tests).

    Plug-in on small alphabets is accurate (bias ``O(K^2 / n)``): 0.02 nats + 5%. kNN
    estimators: 0.05 nats + 10% (KSG is biased down at large MI). The uncorrected plug-in
    is listed as a reference, to show the bias Miller-Madow removes. Tests: size at most
    ``alpha + 0.10`` and power at least 0.8 (with 20-50 replicates the binomial error of a
    rejection rate is about 0.05-0.07).
    """
    return [
        EstimatorSpec("plugin-mm", "discrete", est.plugin_mi, 0.02, 0.05),
        EstimatorSpec(
            "plugin-raw",
            "discrete",
            lambda x, y: est.plugin_mi(x, y, miller_madow=False),
            0.02,
            0.05,
        ),
        EstimatorSpec("ksg", "continuous", est.ksg_mi, 0.05, 0.10),
        EstimatorSpec("ksg-cmi", "continuous-cond", est.ksg_cmi, 0.05, 0.10),
        EstimatorSpec("mixed-ennemi", "mixed", est.mixed_mi, 0.05, 0.10),
        EstimatorSpec("mixed-cmi-ennemi", "mixed-cond", est.mixed_mi, 0.05, 0.10),
        EstimatorSpec("g-test", "ci-discrete", _g_reject, 0.10, 0.0, is_test=True),
        EstimatorSpec("permutation", "ci-mixed", _perm_reject(n_perm), 0.10, 0.0, is_test=True),
    ]


# ------------------------------------------------------------------------------ running


@dataclass(frozen=True)
class ValidationRow:
    """One (estimator, dataset, n): the replicate mean against the truth, and the verdict."""

    estimator: str
    dataset: str
    quantity: str
    truth: float
    estimate: float
    lo: float
    hi: float
    n: int
    rho: float | None
    replicates: int
    bias: float
    tolerance: float
    passes: bool

    def to_json(self) -> dict:
        return asdict(self)


def _seed(seed: int, *parts: object) -> np.random.SeedSequence:
    """A seed from ``seed`` and stable hashes of ``parts`` (``hash()`` is salted per run)."""
    return np.random.SeedSequence([seed, *(zlib.crc32(str(p).encode()) for p in parts)])


def _wilson(successes: int, total: int) -> tuple[float, float]:
    from statsmodels.stats.proportion import proportion_confint

    lo, hi = proportion_confint(successes, total, alpha=0.05, method="wilson")
    return float(lo), float(hi)


def run_one(
    spec: EstimatorSpec, data: Dataset, n: int, replicates: int, seed: int
) -> ValidationRow:
    """Run ``spec`` on ``replicates`` fresh draws of ``data`` of size ``n``."""
    root = _seed(seed, spec.name, data.name, n)
    values = []
    for child in root.spawn(replicates):
        rng = np.random.default_rng(child)
        arrays = data.sample(rng, n)
        if spec.name == "permutation":
            values.append(spec.fn(*arrays, seed=int(child.generate_state(1)[0])))
        else:
            values.append(spec.fn(*arrays))
    vals = np.asarray(values, float)
    estimate = float(vals.mean())
    if spec.is_test:
        lo, hi = _wilson(int(vals.sum()), replicates)
        quantity = f"rejection rate (alpha={ALPHA:g})"
    else:
        lo, hi = (float(q) for q in np.quantile(vals, [0.025, 0.975]))
        quantity = "MI (nats)"
    return ValidationRow(
        estimator=spec.name,
        dataset=data.name,
        quantity=quantity,
        truth=round(data.truth, 6),
        estimate=round(estimate, 6),
        lo=round(lo, 6),
        hi=round(hi, 6),
        n=n,
        rho=data.rho,
        replicates=replicates,
        bias=round(estimate - data.truth, 6),
        tolerance=round(spec.tolerance(data.truth), 6),
        passes=spec.passes(data.truth, estimate),
    )


def validate(
    ns: Sequence[int] = (500, 2000),
    replicates: int = 30,
    seed: int = 0,
    *,
    n_perm: int = 49,
    perm_replicates: int = 20,
    coverage_replicates: int = 20,
    only: Sequence[str] | None = None,
) -> list[ValidationRow]:
    """Every estimator on every dataset of its kind, at every ``n``, then the coverage of
    the single-sample intervals (:func:`interval_coverage`); ``only`` filters by estimator
    name. Deterministic for a fixed ``seed``.

    The permutation test costs ``n_perm + 1`` kNN estimates per replicate, so it runs
    ``perm_replicates`` replicates with ``n_perm`` permutations (p-values resolve down to
    ``1 / (n_perm + 1) = 0.02 < alpha`` at the default).
    """
    rows = []
    all_data = datasets()
    for spec in estimators(n_perm):
        if only and spec.name not in only:
            continue
        for data in all_data:
            if data.kind != spec.kind:
                continue
            for n in ns:
                reps = perm_replicates if spec.name == "permutation" else replicates
                rows.append(run_one(spec, data, n, reps, seed))
    rows += interval_coverage(ns, coverage_replicates, seed, only=only)
    return rows


# Single-sample intervals of the real checks: (row name, estimator, interval, dataset).
COVERAGE_LEVEL = 0.95
COVERAGE_TOL = 0.15
INTERVALS: tuple[tuple[str, Callable[..., float], str, str], ...] = (
    ("plugin-mm bootstrap-ci", est.plugin_mi, "bootstrap", "ksc K=4 eps=0.2"),
    ("ksg half-sample-ci", est.ksg_mi, "half-sample", "gaussian rho=0.6"),
    ("mixed-ennemi half-sample-ci", est.mixed_mi, "half-sample", "mixed mu=1"),
)


def interval_coverage(
    ns: Sequence[int] = (500, 2000),
    replicates: int = 20,
    seed: int = 0,
    *,
    only: Sequence[str] | None = None,
) -> list[ValidationRow]:
    """How often the 95% interval from *one* sample covers the truth.

    The real checks have one set of rollouts, so their intervals come from
    :func:`~progal.theory.estimators.bootstrap_interval` (plug-in) or
    :func:`~progal.theory.estimators.subsample_interval` (kNN). Each row draws
    ``replicates`` samples, builds the interval on each, and reports the coverage rate
    (``truth`` = 0.95, ``[lo, hi]`` its Wilson interval). Verdict: coverage at least
    ``0.95 - 0.15``; with 20 replicates a calibrated interval falls below 0.80 with
    probability 0.016. Over-coverage passes (a conservative interval).
    """
    by_name = {d.name: d for d in datasets()}
    rows = []
    for name, fn, kind, dataset in INTERVALS:
        if only and name not in only:
            continue
        data = by_name[dataset]
        for n in ns:
            covered = 0
            for child in _seed(seed, name, dataset, n).spawn(replicates):
                arrays = data.sample(np.random.default_rng(child), n)
                sub_seed = int(child.generate_state(1)[0])
                if kind == "bootstrap":
                    lo, hi = est.bootstrap_interval(fn, arrays, n_boot=100, seed=sub_seed)
                else:
                    lo, hi = est.subsample_interval(fn, arrays, n_sub=30, seed=sub_seed)
                covered += lo <= data.truth <= hi
            rate = covered / replicates
            w_lo, w_hi = _wilson(covered, replicates)
            rows.append(
                ValidationRow(
                    estimator=name,
                    dataset=dataset,
                    quantity=f"coverage of the {COVERAGE_LEVEL:.0%} interval",
                    truth=COVERAGE_LEVEL,
                    estimate=round(rate, 6),
                    lo=round(w_lo, 6),
                    hi=round(w_hi, 6),
                    n=n,
                    rho=data.rho,
                    replicates=replicates,
                    bias=round(rate - COVERAGE_LEVEL, 6),
                    tolerance=COVERAGE_TOL,
                    passes=rate >= COVERAGE_LEVEL - COVERAGE_TOL,
                )
            )
    return rows
